"""The event-triggered law in closed form (paper, sections 4.2 and 5.2; docs/design.md).

Between two events that touch agent i the hat input is constant, so with ``s = sat_D(u_hat)``
and ``tau`` the time since the last such event everything is explicit:

* ``x(tau) = x0 + s tau`` and ``e(tau) = e0 - s tau``, so ``||e||^2 = a tau^2 + b tau + c``
  with ``a = s.s``, ``b = -2 e0.s``, ``c = e0.e0``;
* ``g = rho u_hat.s`` is constant, and eq. (10) integrates exactly with the exponential
  integrator functions ``phi_k(z) = sum_m z^m / (m + k)!`` at ``z = -beta tau``::

      psi(tau) = psi0 e^z + delta [(g - varpi c) tau phi_1 - varpi b tau^2 phi_2
                                   - 2 varpi a tau^3 phi_3]

  This is docs/design.md's ``p2 tau^2 + p1 tau + p0 + (psi0 - p0) e^(-beta tau)`` rewritten so that
  no two large terms cancel (p0 and p1 grow with varpi; the phi form stays accurate to a few
  ulps for any gain);
* the trigger function of eq. (9), ``F(tau) = theta (varpi ||e||^2 - g) - psi(tau)``, is a
  quadratic minus a multiple of ``e^(-beta tau)``, so ``F''`` is monotone: F has at most three
  roots. :func:`first_crossing` splits at the zero of F'' and the zeros of F', giving pieces on
  which F is monotone and convex or concave; Halley's method, kept inside the bracket, finds the
  root and :func:`trigger_time` settles the last ulps. It never steps in time.

The event time returned is a float ``t`` with ``F(t - t_ref) > 0`` and ``F`` not positive at
the float just below ``t``: exact to floating point.

The search serves every law whose trigger function has this shape (``F''`` never decreasing, so
concave then convex: the static law's quadratic, the time-dependent threshold's quadratic minus
exponentials): it asks only for :class:`TriggerFunction`'s five methods.
"""

from __future__ import annotations

import math
from typing import TYPE_CHECKING, Final

if TYPE_CHECKING:
    import numpy as np
    from numpy.typing import NDArray

    FloatArray = NDArray[np.float64]

_F = [1.0 / math.factorial(k) for k in range(24)]


# fmt: off
def _phi3_series(z: float) -> float:
    """phi_3(z) = sum_m z^m / (m + 3)! by Horner, unrolled, with as many terms as |z| needs."""
    f = _F
    az = -z if z < 0 else z
    if az < 0.01:  # 7 terms: the next is below 1e-21 relative
        return f[3] + z * (f[4] + z * (f[5] + z * (f[6] + z * (f[7] + z * (f[8] + z * f[9])))))
    tail = f[14]  # 12 terms for |z| < 0.1
    if az >= 0.1:  # 19 terms for |z| < 1
        tail = f[21]
        for k in range(20, 13, -1):
            tail = f[k] + z * tail
    return f[3] + z * (f[4] + z * (f[5] + z * (f[6] + z * (f[7] + z * (f[8] + z * (
        f[9] + z * (f[10] + z * (f[11] + z * (f[12] + z * (f[13] + z * tail))))))))))
# fmt: on


def sat(u: FloatArray, level: float) -> FloatArray:
    """``sat_D(u)``: clip each component of ``u`` to ``[-level, level]`` (paper, eq. 1)."""
    import numpy as np  # only callers holding arrays use this; agents do not import numpy

    return np.clip(u, -level, level)


class TriggerFunction:
    """A law's trigger function F on one interval, as :func:`trigger_time` searches it.

    ``F'' `` must never decrease (F concave, then convex): F then has at most three roots, and the
    pieces between the zero of F'' and the zeros of F' are monotone and convex or concave.
    """

    __slots__ = ()

    def trigger(self, tau: float) -> float:
        """``F(tau)``; the agent fires once F > 0."""
        raise NotImplementedError

    def trigger_derivatives(self, tau: float) -> tuple[float, float, float]:
        """``(F, F', F'')`` at ``tau``."""
        raise NotImplementedError

    def at_zero(self) -> tuple[float, float, float]:
        """``(F, F', F'')`` at ``tau = 0``, F exactly ``trigger(0.0)``."""
        raise NotImplementedError

    def trigger_slope(self, tau: float) -> tuple[float, float]:
        """``(F, F')`` at ``tau``."""
        raise NotImplementedError

    def inflection(self, f2_0: float | None = None) -> float | None:
        """The zero of F'' (``f2_0`` is F''(0) when the caller has it), or None if it has none."""
        raise NotImplementedError


class Interval(TriggerFunction):
    """The trigger function of one agent over one inter-event interval (eqs. 9-10).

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
        """psi(tau), the closed-form solution of eq. (10) (the phi_k computed inline: the hottest line)."""
        z = -self.beta * tau
        if -1.0 < z < 1.0:
            p3 = _phi3_series(z)
            p2 = 0.5 + z * p3
            p1 = 1.0 + z * p2
        else:
            p1 = math.expm1(z) / z
            p2 = (p1 - 1.0) / z
            p3 = (p2 - 0.5) / z
        w = self.gain
        forced = (self.g - w * self.c) * p1 - w * tau * (self.b * p2 + 2.0 * self.a * tau * p3)
        return self.psi0 * math.exp(z) + self.delta * tau * forced

    def trigger(self, tau: float) -> float:
        """``F(tau) = theta (varpi ||e||^2 - g) - psi(tau)``; the agent fires once F > 0."""
        esq = (self.a * tau + self.b) * tau + self.c
        return self.theta * (self.gain * esq - self.g) - self.psi(tau)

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

    def at_zero(self) -> tuple[float, float, float]:
        """``(F, F', F'')`` at ``tau = 0``, where psi = psi0 needs no exponential."""
        w, beta, delta, theta = self.gain, self.beta, self.delta, self.theta
        dpsi = -beta * self.psi0 + delta * (self.g - w * self.c)
        return (
            theta * (w * self.c - self.g) - self.psi0,
            theta * w * self.b - dpsi,
            2.0 * theta * w * self.a + beta * dpsi + delta * w * self.b,
        )

    def trigger_slope(self, tau: float) -> tuple[float, float]:
        """``(F, F')`` at ``tau`` (for the zero of F' on a concave piece)."""
        w, delta, theta = self.gain, self.delta, self.theta
        esq = (self.a * tau + self.b) * tau + self.c
        psi = self.psi(tau)
        dpsi = -self.beta * psi + delta * (self.g - w * esq)
        return theta * (w * esq - self.g) - psi, theta * w * (2.0 * self.a * tau + self.b) - dpsi

    def inflection(self, f2_0: float | None = None) -> float | None:
        """The zero of F'' (where F changes from concave to convex), or None if it has none.

        ``F''(tau) = 2 q2 - K beta^2 e^(-beta tau)`` with ``q2 = varpi a (theta + delta/beta) >= 0``
        is monotone, so it changes sign at most once, and only when ``F''(0) < 0 < q2``.
        """
        q2 = self.gain * self.a * (self.theta + self.delta / self.beta)
        if f2_0 is None:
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
    h1 = q / dd
    h2 = (2.0 * f / q) if q != 0.0 else -1.0
    if h1 > 0.0:
        return min(h1, h2) if h2 > 0.0 else h1
    return h2 if h2 > 0.0 else None


def _halley(
    iv: TriggerFunction, lo: float, hi: float, x: float, known: tuple[float, float, float] | None = None
) -> float:
    """A zero of F in [lo, hi] (F(lo) <= 0 < F(hi)) by Halley's method kept inside the bracket.

    ``known`` is ``(F(x), F'(x), F''(x))`` when the caller has it. Halley's error cubes each step, so
    once a step is below 1e-6 of x the next iterate is within a few ulps: it is returned
    without being evaluated, and :func:`trigger_time` settles the last ulps exactly.
    """
    for _ in range(100):
        fx, dx, ddx = iv.trigger_derivatives(x) if known is None else known
        known = None
        if fx > 0.0:
            hi = x
        else:
            lo = x
        denom = 2.0 * dx * dx - fx * ddx
        nxt = x - 2.0 * fx * dx / denom if dx > 0.0 and denom > 0.0 else 0.5 * (lo + hi)
        if not lo <= nxt <= hi:
            nxt = 0.5 * (lo + hi)
        if abs(nxt - x) <= 1e-6 * abs(x) or hi - lo <= 4e-16 * hi:
            return nxt
        x = nxt
    return hi


def _slope_zero(iv: TriggerFunction, lo: float, hi: float) -> float:
    """The zero of F' in (lo, hi) on a concave piece: F'(lo) > 0 > F'(hi), F' decreasing."""
    for _ in range(200):
        mid = 0.5 * (lo + hi)
        if iv.trigger_slope(mid)[1] > 0.0:
            lo = mid
        else:
            hi = mid
        if hi - lo <= 1e-13 * hi:
            break
    return 0.5 * (lo + hi)


def _crossing(iv: TriggerFunction, horizon: float) -> float | None:
    """tau within a few ulps of the first upward crossing of F in [0, horizon], or None."""
    f_lo, d_lo, dd_lo = iv.at_zero()
    if f_lo > 0.0:
        return 0.0
    if horizon <= 0.0:
        return None
    tc = iv.inflection(dd_lo)
    ends = [tc, horizon] if tc is not None and tc < horizon else [horizon]
    lo = 0.0
    for hi in ends:
        f_hi: float | None = None
        if dd_lo >= 0.0:
            # Convex piece with F(lo) <= 0: at most one upward crossing. The Taylor parabola at
            # lo usually overshoots the root a little, which brackets it without touching hi.
            step = _quadratic_step(f_lo, d_lo, dd_lo)
            if step is not None and lo + step < hi:
                guess = lo + step
                at_guess = iv.trigger_derivatives(guess)
                if at_guess[0] > 0.0:
                    return _halley(iv, lo, guess, guess, at_guess)
            f_hi = iv.trigger(hi)
            if f_hi > 0.0:
                return _halley(iv, lo, hi, hi)
        elif d_lo > 0.0:
            # Concave piece, F' decreasing: F rises to a maximum (where F' = 0), then falls.
            top = hi if iv.trigger_slope(hi)[1] >= 0.0 else _slope_zero(iv, lo, hi)
            if iv.trigger(top) > 0.0:
                return _halley(iv, lo, top, lo)
        if hi == horizon:
            break
        lo = hi
        f_lo, d_lo, dd_lo = iv.trigger_derivatives(lo)
        dd_lo = max(dd_lo, 0.0)  # past the inflection F'' >= 0; rounding must not say otherwise
    return None


def first_crossing(iv: TriggerFunction, horizon: float) -> float | None:
    """The first tau in ``[0, horizon]`` at which F becomes positive, or None.

    Returns 0.0 when ``F(0) > 0`` (a neighbour's broadcast can cause this). A tangency
    (F touching zero from below) is not a crossing. ``F(tau) > 0`` at the returned tau.
    """
    tau = _crossing(iv, horizon)
    if tau is None or (tau == 0.0 and iv.at_zero()[0] > 0.0):
        return tau
    tau = _settle(iv, 0.0, tau, horizon)
    return tau if tau <= horizon else None


def trigger_time(iv: TriggerFunction, t_ref: float, t_end: float) -> float | None:
    """The absolute event time: the first float t > t_ref with F(t - t_ref) > 0, or None.

    Exact to floating point: F is positive at the returned t and not positive at the float
    just below it (unless that is t_ref itself, the start of the interval).
    """
    tau = _crossing(iv, t_end - t_ref)
    if tau is None:
        return None
    if tau == 0.0 and iv.at_zero()[0] > 0.0:
        return t_ref
    # tau 0.0 with F(0) = 0 exactly (a concave start): the event is the first float after t_ref
    t = _settle(iv, t_ref, t_ref + tau, t_end)
    return t if t <= t_end else None


# bound once: the kernel would look each up in the math module per call
_ulp: Final = math.ulp
_nextafter: Final = math.nextafter
_INF: Final = math.inf


def _positive(iv: TriggerFunction, t_ref: float, u: float) -> bool:
    """Whether F is positive at absolute time ``u`` (a function, not a closure: called natively)."""
    return iv.trigger(u - t_ref) > 0.0


def _settle(iv: TriggerFunction, t_ref: float, t: float, t_end: float) -> float:
    """The float boundary near ``t``: F > 0 at the result, not at the float below it.

    Usually one or two evaluations (the estimate is within an ulp or two); otherwise the
    bracket is widened by doubling steps and closed by bisection over the floats.
    """
    if _positive(iv, t_ref, t):
        hi, step = t, _ulp(t)
        lo = _nextafter(t, -_INF)
        while lo > t_ref and _positive(iv, t_ref, lo):
            hi, lo, step = lo, lo - step, 2.0 * step
        lo = max(lo, t_ref)
    else:
        lo, step = t, _ulp(t)
        hi = _nextafter(t, _INF)
        while not _positive(iv, t_ref, hi):
            if hi > t_end:  # no crossing after all (rounding at a tangency): past the horizon
                return hi
            lo, hi, step = hi, hi + step, 2.0 * step
    while _nextafter(lo, _INF) < hi:
        mid = lo + 0.5 * (hi - lo)
        if mid <= lo or mid >= hi:
            mid = _nextafter(lo, _INF)
        if _positive(iv, t_ref, mid):
            hi = mid
        else:
            lo = mid
    return hi
