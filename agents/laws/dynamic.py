"""The paper's dynamic law, eqs. (9)-(10) (Pan, Shao, Li, Li and Xi; docs/design.md): the default.

Agent i broadcasts at the first instant where ``theta_i (varpi_i ||e_i||^2 - g_i) > psi_i``, with
``g_i = rho_i u_hat_i . sat_D(u_hat_i)`` and the auxiliary variable
``dpsi_i/dt = -beta_i psi_i + delta_i (g_i - varpi_i ||e_i||^2)``, ``psi_i(0) = psi0 > 0``, continuous
and never reset (except by a late firing on the real-time clock, rule 6 of the seam). The closed
form on an interval and its exact crossing are :mod:`etswarm.agents.law`; this module holds psi
across intervals. Bit for bit the law etswarm ran before the seam.
"""

from __future__ import annotations

import math
from typing import Final

from etswarm.agents.law import Interval, trigger_time
from etswarm.agents.laws.base import TriggerLaw
from etswarm.agents.lookahead import Reach, dynamic_bound
from etswarm.topology.protocol import Protocol

_INF: Final = math.inf
_nextafter: Final = math.nextafter


class DynamicLaw(TriggerLaw):
    """psi and the trigger function of eq. (9) on the current interval (``interval``)."""

    def __init__(self, protocol: Protocol, gain: float) -> None:
        self.psi0 = float(protocol.psi0)
        self.psi = self.psi0
        self._gain = float(gain)
        self._theta, self._beta = float(protocol.theta), float(protocol.beta)
        self._delta = float(protocol.delta)
        self.t_ref = 0.0
        self.interval = self._interval(0.0, 0.0, 0.0, 0.0)

    def _interval(self, a: float, b: float, c: float, g: float) -> Interval:
        return Interval(a, b, c, g, self.psi, self._gain, self._theta, self._beta, self._delta)

    def start_interval(self, t_ref: float, a: float, b: float, c: float, g: float) -> None:
        self.t_ref = t_ref
        self.interval = self._interval(a, b, c, g)

    def advance(self, tau: float) -> None:
        self.psi = self.interval.psi(tau)

    def next_trigger(self, t_end: float) -> float:
        planned = trigger_time(self.interval, self.t_ref, t_end)
        return _INF if planned is None else planned

    def earliest_fire(self, t: float, reach: Reach | None = None) -> float:
        """The lookahead of eqs. (9)-(10) (:func:`etswarm.agents.lookahead.dynamic_bound`, whose
        docstring is the proof): psi cannot fall faster than ``(beta + delta/theta) psi`` before a
        firing, the error grows at most at D per component, and g stays above the floor the
        neighbours' reachable inputs leave it."""
        if reach is None:
            return t
        psi = self.psi if t == self.t_ref else self.interval.psi(t - self.t_ref)
        tau = dynamic_bound(reach, psi, self._gain, self._theta, self._beta, self._delta)
        if tau == _INF:
            return _INF
        return max(t, _nextafter(t + tau, -_INF))  # the sum rounded down, never past t + tau

    def restart_due(self) -> bool:
        return self.psi <= 0.0

    def restart(self) -> None:
        self.psi = self.psi0

    def internal(self) -> float | None:
        return self.psi
