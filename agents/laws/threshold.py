"""The time-dependent threshold law: fire when ``||e_i|| > c0 + c1 exp(-alpha t)``, t the sim time.

Seyboth, Dimarogonas and Johansson, "Event-based broadcasting for multi-agent average consensus",
Automatica 2013 (the threshold ``c0 + c1 e^(-alpha t)``); with input saturation, Yi, Yang, Wu and
Johansson, "Distributed event-triggered control for multi-agent systems with input saturation"
(2019). Parameters ``c0, c1 >= 0`` with ``c0 + c1 > 0`` and ``alpha > 0``
(:mod:`etswarm.topology.laws`). With ``c0 = 0`` the threshold shrinks to zero: if it shrinks
faster than the network converges the inter-event times collapse (Zeno; the event budget stops
the run, docs/design.md).

On an interval from ``t_ref``, with ``y(tau) = q e^(-alpha tau)`` and ``q = c1 e^(-alpha t_ref)``:
``F(tau) = ||e(tau)||^2 - (c0 + y)^2``, a quadratic minus exponentials. ``(c0 + y)^2`` has a third
derivative ``-2 alpha^3 y (c0 + 4 y) <= 0``, so ``F'' = 2 a - 2 alpha^2 y (c0 + 2 y)`` never
decreases: concave, then convex, searched exactly as the dynamic law's
(:func:`etswarm.agents.law.trigger_time`). After the agent's own broadcast ``F(0) = -(c0 + q)^2 <= 0``:
no agent fires twice at one instant (``F(0) = 0`` once the threshold underflows to 0 with ``c0 = 0``,
and F > 0 is strict).
"""

from __future__ import annotations

import math
from typing import Final

from etswarm.agents.law import TriggerFunction, trigger_time
from etswarm.agents.laws.base import TriggerLaw

_INF: Final = math.inf
_exp: Final = math.exp
_sqrt: Final = math.sqrt
_log: Final = math.log


class ThresholdCondition(TriggerFunction):
    """``F(tau) = (a tau^2 + b tau + c) - (c0 + q e^(-alpha tau))^2``."""

    __slots__ = ("a", "alpha", "b", "c", "c0", "q")

    def __init__(self, a: float, b: float, c: float, c0: float, q: float, alpha: float) -> None:
        self.a, self.b, self.c, self.c0, self.q, self.alpha = a, b, c, c0, q, alpha

    def threshold(self, tau: float) -> float:
        """``c0 + c1 e^(-alpha (t_ref + tau))``, as ``c0 + q e^(-alpha tau)``."""
        return self.c0 + self.q * _exp(-self.alpha * tau)

    def trigger(self, tau: float) -> float:
        thr = self.c0 + self.q * _exp(-self.alpha * tau)
        return (self.a * tau + self.b) * tau + self.c - thr * thr

    def trigger_derivatives(self, tau: float) -> tuple[float, float, float]:
        alpha, c0 = self.alpha, self.c0
        y = self.q * _exp(-alpha * tau)
        thr = c0 + y
        f = (self.a * tau + self.b) * tau + self.c - thr * thr
        df = 2.0 * self.a * tau + self.b + 2.0 * alpha * y * thr
        return f, df, 2.0 * self.a - 2.0 * alpha * alpha * y * (c0 + 2.0 * y)

    def at_zero(self) -> tuple[float, float, float]:
        alpha, c0, y = self.alpha, self.c0, self.q
        thr = c0 + y
        return (self.c - thr * thr, self.b + 2.0 * alpha * y * thr,
                2.0 * self.a - 2.0 * alpha * alpha * y * (c0 + 2.0 * y))  # fmt: skip

    def trigger_slope(self, tau: float) -> tuple[float, float]:
        y = self.q * _exp(-self.alpha * tau)
        thr = self.c0 + y
        f = (self.a * tau + self.b) * tau + self.c - thr * thr
        return f, 2.0 * self.a * tau + self.b + 2.0 * self.alpha * y * thr

    def inflection(self, f2_0: float | None = None) -> float | None:
        """The zero of F'': where ``y = q e^(-alpha tau)`` solves ``2 y^2 + c0 y = a / alpha^2``, i.e.
        ``y* = (2 a / alpha^2) / (c0 + sqrt(c0^2 + 8 a / alpha^2))`` (no cancellation); only when
        ``F''(0) < 0 < a`` (then ``y* < q``)."""
        if f2_0 is None:
            f2_0 = self.at_zero()[2]
        if not (f2_0 < 0.0 < self.a):
            return None
        r = self.a / (self.alpha * self.alpha)
        y_star = 2.0 * r / (self.c0 + _sqrt(self.c0 * self.c0 + 8.0 * r))
        if not 0.0 < y_star < self.q:
            return None  # rounding at F''(0) ~ 0: convex from the start
        return (_log(self.q) - _log(y_star)) / self.alpha  # q / y* can overflow: a subnormal y*


class ThresholdLaw(TriggerLaw):
    """The threshold condition on the current interval (``condition``); no internal variable."""

    def __init__(self, c0: float, c1: float, alpha: float) -> None:
        self.c0, self.c1, self.alpha = float(c0), float(c1), float(alpha)
        self.t_ref = 0.0
        self.condition = ThresholdCondition(0.0, 0.0, 0.0, self.c0, self.c1, self.alpha)

    def start_interval(self, t_ref: float, a: float, b: float, c: float, g: float) -> None:
        self.t_ref = t_ref
        q = self.c1 * _exp(-self.alpha * t_ref)
        self.condition = ThresholdCondition(a, b, c, self.c0, q, self.alpha)

    def next_trigger(self, t_end: float) -> float:
        planned = trigger_time(self.condition, self.t_ref, t_end)
        return _INF if planned is None else planned
