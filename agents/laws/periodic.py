"""Periodic sampling: every agent broadcasts at ``t = k h`` (k = 0, 1, ...), whatever its error.

Sampled-data consensus (the time-triggered baseline every event-triggered paper compares with;
the paper's introduction cites it through Dimarogonas et al. 2012 and Yi et al. 2018). Also the
grid that :mod:`etswarm.agents.laws.petc` decides on. Rules (the grid's; petc adds a condition):

1. The grid instants are ``t_k = k * h``, each computed as ``k * h`` (never accumulated).
2. Every grid instant is decided once, on the interval in force just before it (the left limit):
   what the agent receives at ``t_k`` itself (a neighbour's broadcast of the same instant, or a
   delayed copy landing on it) does not enter the decision at ``t_k``. So the order in which the
   clock serves the agents of one instant cannot change the outcome: each decides on what it
   had received before ``t_k``, and the broadcasts of ``t_k`` reach the others after that
   (synchronous sampling, with no change to the sequencer or the drivers).
3. At t = 0 every agent broadcasts (the start): instant 0 is decided.
4. When an interval opens at ``t_ref`` the instants up to ``t_ref`` not yet decided are decided
   on the interval that is closing; the first that holds is the agent's pending firing (at
   ``t_ref`` on the exact and virtual clocks; in the past on a clock that woke late: it fires at
   once). After a firing at ``t`` every instant up to ``t`` is decided.
5. Lookahead: the agent fires only at grid instants, so whatever its neighbours broadcast from
   ``t`` on it fires no earlier than the next undecided instant (or its pending one):
   ``earliest_fire(t)`` is that instant (at least ``t``).
"""

from __future__ import annotations

import math
from typing import Final

from etswarm.agents.laws.base import TriggerLaw
from etswarm.agents.lookahead import Reach

_INF: Final = math.inf
_floor: Final = math.floor


class PeriodicLaw(TriggerLaw):
    """The grid ``k h`` (rules at the top of this module); a condition of its own in subclasses."""

    def __init__(self, h: float) -> None:
        self.h = float(h)
        self.next_k = 0  # the first grid instant not yet decided
        self.pending = _INF  # a decided instant that holds, not yet fired
        self.t_ref = 0.0
        self.opened = False  # an interval is in force (the core opens one before its start)

    def instant(self, k: int) -> float:
        """``t_k = k h`` (rule 1)."""
        return k * self.h

    def first_after(self, t: float) -> int:
        """The first k with ``k h > t``."""
        k = int(_floor(t / self.h)) + 1
        while k * self.h <= t:
            k += 1
        while k > 0 and (k - 1) * self.h > t:
            k -= 1
        return k

    def holds_from(self, k: int) -> int:
        """The first grid instant from ``k`` on (``k h >= t_ref``) at which the condition holds on
        the current interval: every one, here; -1 for none."""
        return k

    def start_interval(self, t_ref: float, a: float, b: float, c: float, g: float) -> None:
        """Rule 4, then the new interval."""
        if self.opened and self.pending == _INF and self.next_k * self.h <= t_ref:
            k = self.holds_from(self.next_k)
            if k >= 0 and k * self.h <= t_ref:
                self.pending = k * self.h
                self.next_k = k + 1
            else:
                self.next_k = self.first_after(t_ref)
        self.t_ref = t_ref
        self.opened = True
        self.set_condition(a, b, c, g)

    def set_condition(self, a: float, b: float, c: float, g: float) -> None:
        """The interval's condition (none: periodic fires whatever its error)."""

    def fired(self, t: float) -> None:
        """Rule 4: every instant up to ``t`` is decided."""
        self.pending = _INF
        k = self.first_after(t)
        if k > self.next_k:
            self.next_k = k

    def next_trigger(self, t_end: float) -> float:
        if self.pending != _INF:
            return self.pending
        k = self.holds_from(self.next_k)
        if k < 0:
            return _INF
        t = k * self.h
        return t if t <= t_end else _INF

    def earliest_fire(self, t: float, reach: Reach | None = None) -> float:
        """Rule 5."""
        nxt = self.pending if self.pending != _INF else self.next_k * self.h
        return nxt if nxt > t else t
