"""Lookahead: how far an agent's error and input can move whatever its neighbours broadcast, and
the dynamic law's earliest firing from there (issue 28; docs/design.md, Safe batches).

From sim time ``t`` on, until the agent's own next broadcast, for ``t + tau``:

* each component of ``x`` moves at most ``D`` per unit time (``|sat_D(u)| <= D`` whatever ``u``),
  and ``x_hat`` is constant, so ``|e_k(t + tau)| <= |e_k(t)| + D tau``;
* neighbour j's next broadcasts are states it reaches from its last one the agent applied
  (stamped ``s_j``), so each component of such an ``x_hat_j`` is within ``D (t + tau - s_j)`` of
  the applied copy, and component k of ``u_hat = drive + sum_j A_ij x_hat_j - (...) x_hat_i``
  within ``r_k(tau) = sum_j ||row k of A_ij||_1 D (t + tau - s_j)`` of today's;
* so ``g = rho sum_k |u_k| min(|u_k|, D)`` (increasing in each ``|u_k|``) is at least
  ``g_min(tau) = rho sum_k phi(max(|u_k| - r_k(tau), 0))`` with ``phi(y) = y min(y, D)``.

:class:`Reach` holds these envelopes; :func:`dynamic_bound` is the paper's law's bound from
them (the issue's formula, with the floor on g that makes it bite under saturation):
while the agent has not fired, eq. (9) gives ``theta (varpi ||e||^2 - g) <= psi``, so eq. (10)
gives ``dpsi/dt >= -(beta + delta/theta) psi`` and ``psi(t + tau) >= psi(t) e^(-c tau)``; a firing
needs ``theta (varpi ||e||^2 - g) > psi``, hence
``H(tau) = theta varpi E2(tau) - psi(t) e^(-c tau) - theta g_min(tau) > 0`` with ``E2(tau) =
sum_k (|e_k| + D tau)^2``. H is increasing, so no firing comes before its root.

Rounding. The bound is taken with margins in the safe direction (every upper bound widened and
every lower bound lowered by 2^-30 relatively, and the error and the drift widened by 2^-40 of
the values' magnitude absolutely), far above what the floats of the state (a few ulps per
step) and of the law's own trigger function can move: the agent's float trigger instant is
never before the bound (tests/test_lookahead.py draws adversarial neighbours to try). Without
the floor on g (``rho = 0``) the bound is the issue's formula exactly; under saturation (g of
tens, psi of one) that formula gives no lookahead at all (bench/lookahead.py).
"""

from __future__ import annotations

import math
from typing import TYPE_CHECKING, Final

if TYPE_CHECKING:
    from etswarm.agents.core import AgentCore

_WIDE: Final = 1.0 + 2.0**-30  # an upper bound, widened
_LOW: Final = 1.0 - 2.0**-30  # a lower bound, lowered
_ABS: Final = 2.0**-40  # absolute slack, relative to the magnitudes involved
_INF: Final = math.inf
_exp: Final = math.exp
_nextafter: Final = math.nextafter


class Reach:
    """How far an agent's error and input can move from now on, whatever its neighbours broadcast.

    Parameters
    ----------
    e_abs : list of float, length d
        ``|e_k|`` now, already widened for rounding.
    level : float
        D, the saturation level: each component of x moves at most D per unit time.
    u_abs : list of float, length d
        ``|u_hat_k|`` now.
    drift0, drift_rate : list of float, length d
        ``|u_k(t + tau) - u_k(t)| <= drift0[k] + drift_rate[k] tau`` (widened for rounding).
    rho : float
        rho of ``g = rho u_hat . sat_D(u_hat)``.
    remaining : float
        The horizon less t: no bound need reach past it.
    """

    __slots__ = ("drift0", "drift_rate", "e_abs", "level", "remaining", "rho", "u_abs")

    def __init__(
        self, e_abs: list[float], level: float, u_abs: list[float], drift0: list[float],
        drift_rate: list[float], rho: float, remaining: float,
    ) -> None:  # fmt: skip
        self.e_abs, self.level, self.u_abs = e_abs, level, u_abs
        self.drift0, self.drift_rate, self.rho = drift0, drift_rate, rho
        self.remaining = remaining

    def error_sq_max(self, tau: float) -> float:
        """An upper bound on ``||e(t + tau)||^2``."""
        total = 0.0
        step = self.level * tau * _WIDE
        e = self.e_abs
        for k in range(len(e)):
            v = e[k] + step
            total += v * v
        return total * _WIDE

    def g_min(self, tau: float) -> float:
        """A lower bound on ``g`` at ``t + tau`` (at least 0)."""
        total = 0.0
        level = self.level
        u, r0, rate = self.u_abs, self.drift0, self.drift_rate
        for k in range(len(u)):
            y = u[k] - (r0[k] + rate[k] * tau) * _WIDE
            if y > 0.0:
                total += y * (y if y < level else level)
        return self.rho * total * _LOW


def earliest_firing(core: AgentCore) -> float:
    """A lower bound on the agent's next firing, whatever its neighbours broadcast from now
    (``t_ref``) on: its law's (:mod:`etswarm.agents.laws.base`, rule 5) given the agent's
    :class:`Reach` (none before it begins, or while a neighbour is not heard from yet: that
    term would jump), or the keepalive if that comes first; ``math.inf`` once it has finished."""
    if core._finished:
        return _INF
    if core._running and core._missing == 0:
        reach = reach_of(core.x, core.x_hat, core.u_hat, core._level, core._rho, core.t_ref, core._t_end,
                         core._stamps, core._row_sums, core._stack)  # fmt: skip
        bound = core.law.earliest_fire(core.t_ref, reach)
    else:
        bound = core.law.earliest_fire(core.t_ref)
    if core.max_silence is not None and core.trigger_times:
        keepalive = core.trigger_times[-1] + core.max_silence
        if keepalive < bound:
            return keepalive
    return bound


def row_sums(weights: tuple[tuple[tuple[float, ...], ...], ...]) -> list[list[float]]:
    """The 1-norm of each row of each neighbour's weight, in the neighbours' order."""
    return [[sum([abs(v) for v in row]) for row in w] for w in weights]


def reach_of(
    x: tuple[float, ...], x_hat: tuple[float, ...], u_hat: tuple[float, ...], level: float, rho: float,
    t: float, t_end: float, stamps: list[float], row_sums: list[list[float]], stack: list[float],
) -> Reach:  # fmt: skip
    """The envelopes of an agent at sim time ``t`` (:class:`Reach`): its state, its input, the stamps
    of the last copies it applied (one per neighbour, in its neighbours' order), ``row_sums[j][k]``
    the 1-norm of row k of ``A_ij``, and ``stack`` its input's stack ``[x_hat_i; x_hat_j ...]``
    (the copies' magnitudes, for the absolute slack)."""
    d = len(x)
    e_abs = [0.0] * d
    for k in range(d):
        e_abs[k] = abs(x_hat[k] - x[k]) * _WIDE + _ABS * (1.0 + abs(x[k]) + abs(x_hat[k]))
    drift0 = [0.0] * d
    rate = [0.0] * d
    for j in range(len(stamps)):
        since = t - stamps[j]
        if since < 0.0:
            since = 0.0
        rows = row_sums[j]
        size = 0.0
        for k in range((j + 1) * d, (j + 2) * d):
            size = max(size, abs(stack[k]))
        slack = _ABS * (1.0 + size)
        for k in range(d):
            w = rows[k] * level
            rate[k] += w
            drift0[k] += w * since + rows[k] * slack
    return Reach(e_abs, level, [abs(v) for v in u_hat], drift0, rate, rho, t_end - t)


def dynamic_bound(reach: Reach, psi: float, gain: float, theta: float, beta: float, delta: float) -> float:
    """The largest float ``tau`` in ``[0, reach.remaining]`` with ``H(tau) <= 0`` (module
    docstring), or ``math.inf`` when H stays at or below 0 up to the horizon: no firing of the
    dynamic law can come before ``t + tau``, whatever the neighbours broadcast."""
    horizon = reach.remaining
    c = beta + delta / theta
    p = psi * _LOW
    w = theta * gain
    if not horizon > 0.0 or _excess(reach, 0.0, w, p, c, theta) > 0.0:
        return 0.0
    if _excess(reach, horizon, w, p, c, theta) <= 0.0:
        return _INF
    # H(lo) <= 0 < H(hi): regula falsi with the Illinois halving (a few evaluations where bisection
    # took fifty), then bisection over the floats down to adjacent ones.
    lo, hi = 0.0, horizon
    h_lo, h_hi = _excess(reach, lo, w, p, c, theta), _excess(reach, hi, w, p, c, theta)
    side = 0
    for _ in range(60):
        if hi - lo <= 1e-12 * hi:
            break
        mid = (lo * h_hi - hi * h_lo) / (h_hi - h_lo)
        if not lo < mid < hi:
            mid = lo + 0.5 * (hi - lo)
        h_mid = _excess(reach, mid, w, p, c, theta)
        if h_mid > 0.0:
            hi, h_hi = mid, h_mid
            h_lo = 0.5 * h_lo if side == -1 else h_lo
            side = -1
        else:
            lo, h_lo = mid, h_mid
            h_hi = 0.5 * h_hi if side == 1 else h_hi
            side = 1
    while _nextafter(lo, _INF) < hi:
        mid = lo + 0.5 * (hi - lo)
        if mid <= lo or mid >= hi:
            mid = _nextafter(lo, _INF)
        if _excess(reach, mid, w, p, c, theta) > 0.0:
            hi = mid
        else:
            lo = mid
    return lo


def _excess(reach: Reach, tau: float, w: float, p: float, c: float, theta: float) -> float:
    """``H(tau)`` (module docstring): positive where a firing may have come."""
    return w * reach.error_sq_max(tau) - p * _exp(-c * tau) - theta * reach.g_min(tau)
