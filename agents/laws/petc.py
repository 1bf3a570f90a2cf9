"""Periodic event-triggered control: at ``t = k h`` agent i broadcasts only if the static
condition ``varpi_i ||e_i||^2 > g_i`` holds at that instant; every agent broadcasts at t = 0.

Heemels, Donkers and Teel, "Periodic event-triggered control for linear systems", IEEE TAC 2013:
the event condition is checked only on a sampling grid, so inter-event times are at least h by
construction. The grid, its synchronous decisions and its lookahead are
:mod:`etswarm.agents.laws.periodic`'s rules (each instant decided on the interval in force just
before it); the condition is :mod:`etswarm.agents.laws.static`'s, evaluated at the grid instant
``tau = k h - t_ref`` in floats.

On an interval the condition ``F(tau) = varpi ||e(tau)||^2 - g`` is a convex quadratic, so the
set where it holds is ``[0, r1) u (r2, inf)`` (or all, or none): the first grid instant at which
it holds is the first one if F is positive there, else the first after the larger root ``r2``,
found from the root and then checked on its neighbours in floats (a few evaluations, not a scan
of the grid).
"""

from __future__ import annotations

import math
from typing import Final

from etswarm.agents.laws.periodic import PeriodicLaw
from etswarm.agents.laws.static import StaticCondition

_ceil: Final = math.ceil
_sqrt: Final = math.sqrt
_FAR: Final = 2**62  # a grid index no horizon reaches (the topology allows 10^12 instants)


class PetcLaw(PeriodicLaw):
    """The grid of :class:`PeriodicLaw`, firing where the static condition holds."""

    def __init__(self, h: float, gain: float) -> None:
        super().__init__(h)
        self._gain = float(gain)
        self.condition = StaticCondition(0.0, 0.0, 0.0, 0.0, self._gain)

    def set_condition(self, a: float, b: float, c: float, g: float) -> None:
        self.condition = StaticCondition(a, b, c, g, self._gain)

    def _holds(self, k: int) -> bool:
        return self.condition.trigger(k * self.h - self.t_ref) > 0.0

    def holds_from(self, k: int) -> int:
        """The first grid instant from ``k`` on where the condition holds, or -1 (see the module)."""
        if self._holds(k):
            return k
        cond = self.condition
        w = cond.gain
        qa, qb, qc = w * cond.a, w * cond.b, w * cond.c - cond.g  # F = qa tau^2 + qb tau + qc
        if not qa > 0.0:
            return -1  # F linear with a = 0 means s = 0, so b = 0: F constant, and not positive
        disc = qb * qb - 4.0 * qa * qc
        if not disc >= 0.0:
            return -1  # F positive nowhere (F(k h) <= 0 and convex: rounding at a tangency)
        root = _sqrt(disc)
        r2 = (-qb + root) / (2.0 * qa) if qb <= 0.0 else (2.0 * qc) / (-qb - root)
        at = (self.t_ref + r2) / self.h
        if not at < _FAR:
            return -1  # beyond any horizon the grid can reach
        j = max(k + 1, int(_ceil(at)))
        lo, step = k, 1
        while not self._holds(j):  # the root is within a few ulps: rarely more than one step
            lo, j, step = j, j + step, 2 * step
            if j > _FAR:
                return -1
        # not at lo, holds at j: the first in (lo, j], usually j itself (one evaluation below it)
        if j - 1 == lo or not self._holds(j - 1):
            return j
        hi = j - 1
        while hi - lo > 1:
            mid = (lo + hi) // 2
            if self._holds(mid):
                hi = mid
            else:
                lo = mid
        return hi
