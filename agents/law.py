"""The event-triggered law in closed form (paper, sections 4.2 and 5.2; DESIGN section 1).

Between two events that touch agent i the hat input is constant, so with ``s = sat_D(u_hat)``
and ``tau`` the time since the last such event everything is explicit:

* ``x(tau) = x0 + s tau`` and ``e(tau) = e0 - s tau``, so ``||e||^2 = a tau^2 + b tau + c``
  with ``a = s.s``, ``b = -2 e0.s``, ``c = e0.e0``;
* ``g = rho u_hat.s`` is constant, and eq. (10) integrates exactly with the exponential
  integrator functions ``phi_k(z) = sum_m z^m / (m + k)!`` at ``z = -beta tau``::

      psi(tau) = psi0 e^z + delta [(g - varpi c) tau phi_1 - varpi b tau^2 phi_2
                                   - 2 varpi a tau^3 phi_3]

  This is the DESIGN's ``p2 tau^2 + p1 tau + p0 + (psi0 - p0) e^(-beta tau)`` rewritten so that
  no two large terms cancel (p0 and p1 grow with varpi; the phi form stays accurate to a few
  ulps for any gain);
* the trigger function of eq. (9), ``F(tau) = theta (varpi ||e||^2 - g) - psi(tau)``, is a
  quadratic minus a multiple of ``e^(-beta tau)``, so ``F''`` is monotone: F has at most three
  roots. :func:`first_crossing` splits at the zero of F'' and the zeros of F', giving pieces on
  which F is monotone and convex or concave, where Newton's method from the right end converges
  monotonically; it never steps in time.

The event time returned is a float ``t`` with ``F(t - t_ref) > 0`` and ``F`` not positive at
the float just below ``t``: exact to floating point.
"""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import NDArray

FloatArray = NDArray[np.float64]

_INV_FACT = [1.0 / math.factorial(k) for k in range(3, 24)]  # 1/3!, 1/4!, ...
_SERIES_SMALL = _INV_FACT[:12][::-1]  # enough terms for |z| < 0.1
_SERIES_LARGE = _INV_FACT[:19][::-1]  # enough terms for |z| < 1


def sat(u: FloatArray, level: float) -> FloatArray:
    """``sat_D(u)``: clip each component of ``u`` to ``[-level, level]`` (paper, eq. 1)."""
    return np.clip(u, -level, level)


def phi123(z: float) -> tuple[float, float, float, float]:
    """``(e^z, phi_1(z), phi_2(z), phi_3(z))`` accurate to a few ulps for ``z <= 0``."""
    az = -z if z < 0 else z
    if az < 1.0:
        coeffs = _SERIES_SMALL if az < 0.1 else _SERIES_LARGE
        p3 = 0.0
        for c in coeffs:
            p3 = p3 * z + c
        p2 = 0.5 + z * p3
        p1 = 1.0 + z * p2
        return math.exp(z), p1, p2, p3
    p1 = math.expm1(z) / z
    p2 = (p1 - 1.0) / z
    p3 = (p2 - 0.5) / z
    return math.exp(z), p1, p2, p3


class Interval:
    """The trigger function of one agent over one inter-event interval.

    Parameters
    ----------
    a, b, c : float
        ``||e(tau)||^2 = a tau^2 + b tau + c``.
    g : float
        ``rho u_hat.sat(u_hat)``, constant on the interval.
    psi0 : float
        psi at the start of the interval (tau = 0).
    gain, theta, beta, delta : float
        varpi_i (or omega_i) and the trigger parameters of eqs. (9)-(10).
    """

    __slots__ = ("a", "b", "beta", "c", "delta", "g", "gain", "psi0", "theta")

    def __init__(
        self,
        a: float,
        b: float,
        c: float,
        g: float,
        psi0: float,
        gain: float,
        theta: float,
        beta: float,
        delta: float,
    ) -> None:
        self.a, self.b, self.c, self.g, self.psi0 = a, b, c, g, psi0
        self.gain, self.theta, self.beta, self.delta = gain, theta, beta, delta

    def error_sq(self, tau: float) -> float:
        """``||e(tau)||^2``."""
        return (self.a * tau + self.b) * tau + self.c

    def psi(self, tau: float) -> float:
        """psi(tau), the closed-form solution of eq. (10)."""
        ez, p1, p2, p3 = phi123(-self.beta * tau)
        w = self.gain
        forced = (self.g - w * self.c) * p1 - w * self.b * tau * p2 - 2.0 * w * self.a * tau * tau * p3
        return self.psi0 * ez + self.delta * tau * forced

    def trigger(self, tau: float) -> float:
        """``F(tau) = theta (varpi ||e||^2 - g) - psi(tau)``; the agent fires once F > 0."""
        return self.theta * (self.gain * self.error_sq(tau) - self.g) - self.psi(tau)

    def trigger_derivatives(self, tau: float) -> tuple[float, float, float]:
        """``(F, F', F'')`` at ``tau``."""
        w, beta, delta, theta = self.gain, self.beta, self.delta, self.theta
        esq = self.error_sq(tau)
        desq = 2.0 * self.a * tau + self.b
        psi = self.psi(tau)
        dpsi = -beta * psi + delta * (self.g - w * esq)
        ddpsi = -beta * dpsi - delta * w * desq
        return (
            theta * (w * esq - self.g) - psi,
            theta * w * desq - dpsi,
            2.0 * theta * w * self.a - ddpsi,
        )

    def inflection(self) -> float | None:
        """The zero of F'' (where F changes from concave to convex), or None if it has none.

        ``F''(tau) = 2 q2 - K beta^2 e^(-beta tau)`` with ``q2 = varpi a (theta + delta/beta) >= 0``
        is monotone, so it changes sign at most once, and only when ``F''(0) < 0 < q2``.
        """
        q2 = self.gain * self.a * (self.theta + self.delta / self.beta)
        f2_0 = self.trigger_derivatives(0.0)[2]
        if f2_0 < 0.0 < q2:
            return math.log1p(-f2_0 / (2.0 * q2)) / self.beta
        return None


def _quadratic_step(f: float, d: float, dd: float) -> float | None:
    """Smallest positive root of ``f + d h + dd h^2 / 2`` (f <= 0), or None."""
    if dd == 0.0:
        return -f / d if d > 0.0 else None
    disc = d * d - 2.0 * dd * f
    if disc < 0.0:
        return None
    root = math.sqrt(disc)
    # The two roots in a cancellation-free form; keep the smallest positive one.
    q = -(d + math.copysign(root, d)) if d != 0.0 else root
    cands = [h for h in (q / dd, (2.0 * f / q) if q != 0.0 else -1.0) if h > 0.0]
    return min(cands) if cands else None


def _solve(iv: Interval, lo: float, hi: float, guess: float | None, which: int) -> float:
    """Safeguarded Newton for a sign change of F (which=0) or F' (which=1) in [lo, hi].

    On entry the function is not positive at lo and positive at hi (for F') or the other
    way round (F' decreasing); every iterate stays inside the shrinking bracket.
    """
    f_lo_sign = iv.trigger_derivatives(lo)[which] > 0.0
    x = guess if guess is not None and lo < guess < hi else 0.5 * (lo + hi)
    for _ in range(200):
        vals = iv.trigger_derivatives(x)
        fx, dx = vals[which], vals[which + 1]
        if (fx > 0.0) == f_lo_sign:
            lo = x
        else:
            hi = x
        if hi - lo <= 4e-16 * hi:
            break
        nxt = x - fx / dx if dx != 0.0 else lo
        if not lo < nxt < hi:
            nxt = 0.5 * (lo + hi)
        if nxt == x:
            # Newton has converged: close the bracket on whichever side x is not.
            nxt = math.nextafter(x, hi if (fx > 0.0) == f_lo_sign else lo)
            if not lo < nxt < hi:
                break
        x = nxt
    return hi if which == 0 else x


def first_crossing(iv: Interval, horizon: float) -> float | None:
    """The first tau in ``[0, horizon]`` at which F becomes positive, or None.

    Returns 0.0 when ``F(0) > 0`` (a neighbour's broadcast can cause this). A tangency
    (F touching zero from below) is not a crossing.
    """
    f_lo, d_lo, dd_lo = iv.trigger_derivatives(0.0)
    if f_lo > 0.0:
        return 0.0
    if horizon <= 0.0:
        return None
    ends = [horizon]
    tc = iv.inflection()
    if tc is not None and tc < horizon:
        ends.insert(0, tc)
    lo = 0.0
    for hi in ends:
        f_hi, d_hi, dd_hi = iv.trigger_derivatives(hi)
        if dd_lo + dd_hi >= 0.0:
            # Convex piece with F(lo) <= 0: at most one upward crossing, iff F(hi) > 0.
            if f_hi > 0.0:
                step = _quadratic_step(f_lo, d_lo, dd_lo)
                return _solve(iv, lo, hi, None if step is None else lo + step, 0)
        elif d_lo > 0.0:
            # Concave piece, F' decreasing: F rises to a maximum (where F' = 0), then falls.
            top = hi
            if d_hi < 0.0:
                top = _solve(iv, lo, hi, None, 1)
            if iv.trigger(top) > 0.0:
                step = _quadratic_step(f_lo, d_lo, dd_lo)
                return _solve(iv, lo, top, None if step is None else lo + step, 0)
        lo, f_lo, d_lo, dd_lo = hi, f_hi, d_hi, dd_hi
    return None


def trigger_time(iv: Interval, t_ref: float, t_end: float) -> float | None:
    """The absolute event time: the first float t > t_ref with F(t - t_ref) > 0, or None.

    Exact to floating point: F is positive at the returned t and not positive at the float
    just below it (unless that is t_ref itself, the start of the interval).
    """
    tau = first_crossing(iv, t_end - t_ref)
    if tau is None:
        return None
    if tau == 0.0:
        return t_ref
    t = t_ref + tau
    for _ in range(64):
        if iv.trigger(t - t_ref) > 0.0:
            break
        t = math.nextafter(t, math.inf)
    for _ in range(64):
        below = math.nextafter(t, -math.inf)
        if below <= t_ref or iv.trigger(below - t_ref) <= 0.0:
            break
        t = below
    return t if t <= t_end else None
