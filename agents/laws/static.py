"""The static law: the theta -> infinity limit of the paper's eq. (9), with no auxiliary variable.

Agent i broadcasts at the first instant where ``varpi_i ||e_i||^2 > g_i``, with
``g_i = rho_i u_hat_i . sat_D(u_hat_i)`` and the same gain varpi_i (omega_i) as the dynamic law:
dividing eq. (9), ``theta (varpi ||e||^2 - g) > psi``, by theta and letting theta grow leaves this
condition on the last broadcast information alone (the static, state-dependent trigger of
Nowzari and Cortes, "Distributed event-triggered coordination for average consensus on
weight-balanced digraphs", Automatica 2016, and of Dimarogonas, Frazzoli and Johansson,
"Distributed event-triggered control for multi-agent systems", IEEE TAC 2012; the paper cites
them as what its psi improves on).

On an interval ``F(tau) = varpi (a tau^2 + b tau + c) - g`` is a convex quadratic (``F'' = 2 varpi a
>= 0``), searched exactly as the dynamic law's (:func:`etswarm.agents.law.trigger_time`). After the
agent's own broadcast ``e = 0``, so ``F(0) = -g <= 0``: no agent fires twice at one instant.
Without saturation ``g = rho a`` and the next firing after an own broadcast with no neighbour
changing is at ``tau = sqrt(rho / varpi)``; a neighbour's copy can make F positive at once.
"""

from __future__ import annotations

import math
from typing import Final

from etswarm.agents.law import TriggerFunction, trigger_time
from etswarm.agents.laws.base import TriggerLaw

_INF: Final = math.inf


class StaticCondition(TriggerFunction):
    """``F(tau) = gain ||e(tau)||^2 - g`` with ``||e(tau)||^2 = a tau^2 + b tau + c``."""

    __slots__ = ("a", "b", "c", "g", "gain")

    def __init__(self, a: float, b: float, c: float, g: float, gain: float) -> None:
        self.a, self.b, self.c, self.g, self.gain = a, b, c, g, gain

    def trigger(self, tau: float) -> float:
        return self.gain * ((self.a * tau + self.b) * tau + self.c) - self.g

    def trigger_derivatives(self, tau: float) -> tuple[float, float, float]:
        w = self.gain
        return (w * ((self.a * tau + self.b) * tau + self.c) - self.g, w * (2.0 * self.a * tau + self.b),
                2.0 * w * self.a)  # fmt: skip

    def at_zero(self) -> tuple[float, float, float]:
        w = self.gain
        return w * self.c - self.g, w * self.b, 2.0 * w * self.a

    def trigger_slope(self, tau: float) -> tuple[float, float]:
        w = self.gain
        return w * ((self.a * tau + self.b) * tau + self.c) - self.g, w * (2.0 * self.a * tau + self.b)

    def inflection(self, f2_0: float | None = None) -> float | None:
        return None  # F'' is constant


class StaticLaw(TriggerLaw):
    """The static condition on the current interval (``condition``); no internal variable."""

    def __init__(self, gain: float) -> None:
        self._gain = float(gain)
        self.t_ref = 0.0
        self.condition = StaticCondition(0.0, 0.0, 0.0, 0.0, self._gain)

    def start_interval(self, t_ref: float, a: float, b: float, c: float, g: float) -> None:
        self.t_ref = t_ref
        self.condition = StaticCondition(a, b, c, g, self._gain)

    def next_trigger(self, t_end: float) -> float:
        planned = trigger_time(self.condition, self.t_ref, t_end)
        return _INF if planned is None else planned
