"""The next-event sequencer shared by the exact and the virtual clock (docs/design.md).

Rules:

1. Every live agent has at most one plan: its next event, a firing (its own trigger or a
   keepalive) or the delivery of a copy it holds, as ``(t, kind, sender, seq)``; ``None``
   for none before the horizon.
2. The next event is the earliest of the plans and the scheduled crashes, not after the
   horizon ``t_end``. Ties at one sim time: crashes (agent order), then deliveries (by
   receiver, then sender, in agent order, then seq), then firings (agent order).
3. Every event names the answers it awaits, as ``awaiting`` {agent: tag}: after a firing
   of i (its broadcast number q) the fresh plans of i and of each live neighbour, tagged
   ``(STATE, i, q)`` (a neighbour whose copy was dropped or delayed answers too); after a
   delivery to r of (s, q) the plan of r tagged ``(DELIVER, s, q)``; after a crash of i the
   acknowledgement of i, tagged ``(CRASH, i, 0)``; at the start every agent's plan, tagged
   ``(START, -1, 0)``. An answer with another tag is not the one due (stale or foreign) and
   is refused. No event is given while an answer is due.
4. A crashed agent is dead from its crash on: it has no plan and answers nothing more.
5. At most ``max_events`` events are given: a network within every input limit can still ask
   for more events than any machine can follow (huge gains trigger every few nanoseconds);
   past the budget :class:`EventBudgetExceeded` says where the run was.
6. An answer may carry the agent's bound: no firing of it before that time, whatever its
   neighbours broadcast (its law's lookahead). :meth:`Sequencer.next_events` gives, in one
   round, every event no other can precede and change (:mod:`etswarm.coordinator.batches`): the
   same events, each to the same agent in the same state, as :meth:`Sequencer.next_event` one
   at a time; without bounds, exactly the one :meth:`Sequencer.next_event` gives.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import Final, NamedTuple

from etswarm.bus.plan import START_TAG, Cause, EventKind, Plan, Tag
from etswarm.coordinator.batches import Lows, earliest_firings, earliest_plans, final_crashes, final_plans

CRASH, DELIVER, FIRE = EventKind.CRASH, EventKind.DELIVER, EventKind.FIRE
_STATE, _CRASH_CAUSE, _DELIVER_CAUSE = Cause.STATE, Cause.CRASH, Cause.DELIVER

# An event and its tags are made per event: tuple.__new__ skips NamedTuple's __new__, a Python frame.
_new_tuple = tuple.__new__
_DELIVER_KIND: Final = int(EventKind.DELIVER)  # the heap holds kinds as plain ints
CANDIDATES = 16  # the plans a round looks at, at least (four times the last round's events if more)
MAX_EVENTS = 1_000_000  # the default budget: about 80 s of simulate, far more than any example needs


class EventBudgetExceeded(Exception):
    """More events than the budget before the horizon (rule 5); the text says when and how to raise it."""


class Event(NamedTuple):
    """What happens next: ``kind`` (CRASH, DELIVER, FIRE) to ``agent`` at sim time ``t``.

    For a firing ``seq`` is the agent's new broadcast number; for a delivery ``sender`` and
    ``seq`` name the copy; for a crash both are -1 and 0.
    """

    t: float
    kind: EventKind
    agent: int
    sender: int
    seq: int


class Sequencer:
    """Gives the earliest event and knows which answers it awaits; pure, no clock, no I/O.

    The plans are an indexed binary heap of agents (one slot per agent, rule 1): an answer
    moves its agent's slot, so no stale entry is ever pushed or popped (a firing replans
    about five agents). Plans compare by (t, kind, agent): one plan per agent, so sender and
    seq never decide. Crashes are a list sorted by (t, agent), taken before any plan at
    their t (CRASH is the first kind).
    """

    def __init__(
        self,
        neighbours: Sequence[Sequence[int]],
        t_end: float,
        crashes: Sequence[tuple[float, int]] = (),
        max_events: int = MAX_EVENTS,
    ) -> None:
        self.max_events = max_events
        self._neighbours = [tuple(nb) for nb in neighbours]
        n = len(self._neighbours)
        self._answering = [(i, *nb) for i, nb in enumerate(self._neighbours)]  # while all live
        self.t_end = t_end
        self._crashes = sorted([(t, i) for t, i in crashes if t <= t_end])
        self._next_crash = 0
        self._heap: list[int] = []  # agents, earliest plan first
        self._slot = [-1] * n  # each agent's place in the heap (-1: no plan)
        self._t = [0.0] * n  # each agent's plan
        self._kind = [0] * n
        self._sender = [0] * n
        self._copy_seq = [0] * n
        self._seq = [1] * n  # broadcast numbers given so far (seq 1 is the initial broadcast)
        self.alive = [True] * n
        self.bounds = [-math.inf] * n  # each agent's bound on its next firing (rule 6)
        self.last_round = 0
        self.awaiting: dict[int, Tag] = dict.fromkeys(range(n), START_TAG)
        self.events = 0
        self.grants = 0  # firings given (the initial broadcasts are not grants)
        self.t_over = math.nan  # the time of the event past the budget (rule 5)

    def answer(self, agent: int, tag: Tag, plan: Plan | None, bound: float = -math.inf) -> bool:
        """Take ``agent``'s answer ``tag`` with its fresh plan and bound (rules 1, 3, 6); False if
        not due. A bound past the agent's own planned firing is taken as that firing."""
        due = self.awaiting.get(agent)
        if due is not tag and due != tag:  # most answers carry the very tag the event named
            return False
        del self.awaiting[agent]
        if plan is not None and plan[1] == FIRE and bound > plan[0]:
            bound = plan[0]
        self.bounds[agent] = bound if bound == bound else -math.inf  # NaN: no bound
        if tag[0] == _CRASH_CAUSE:
            self.alive[agent] = False
            self._answering = []
            self._remove(agent)
        elif plan is not None and plan[0] <= self.t_end:
            self._t[agent] = plan[0]
            self._kind[agent] = int(plan[1])
            self._sender[agent] = plan[2]
            self._copy_seq[agent] = plan[3]
            slot = self._slot[agent]
            if slot < 0:  # a new slot at the end; _fix records where it settles
                slot = len(self._heap)
                self._heap.append(agent)
            self._fix(slot)
        else:
            self._remove(agent)
        return True

    def next_event(self) -> Event | None:
        """The event to happen now (rule 2), or None when the run is over."""
        if self.awaiting:
            raise RuntimeError(f"answers still due from agents {sorted(self.awaiting)}")
        heap, crashes = self._heap, self._crashes
        while True:
            crash_due = self._next_crash < len(crashes)
            if crash_due and (not heap or crashes[self._next_crash][0] <= self._t[heap[0]]):
                t, agent = crashes[self._next_crash]
                self._next_crash += 1
                if not self.alive[agent]:
                    continue
                self._count(t)
                self._remove(agent)  # its plan dies with it
                self.awaiting = {agent: _new_tuple(Tag, (_CRASH_CAUSE, agent, 0))}
                return _new_tuple(Event, (t, CRASH, agent, -1, 0))
            if not heap:
                return None
            agent = heap[0]
            t = self._t[agent]
            self._count(t)
            self._remove(agent)
            kind = self._kind[agent]
            if kind == _DELIVER_KIND:
                sender, seq = self._sender[agent], self._copy_seq[agent]
                self.awaiting = {agent: _new_tuple(Tag, (_DELIVER_CAUSE, sender, seq))}
                return _new_tuple(Event, (t, DELIVER, agent, sender, seq))
            self.grants += 1
            self._seq[agent] += 1
            q = self._seq[agent]
            tag = _new_tuple(Tag, (_STATE, agent, q))
            self.awaiting = {j: tag for j in self.replanners(agent)}
            return _new_tuple(Event, (t, FIRE, agent, -1, q))

    def broadcasts(self) -> list[int]:
        """Each agent's broadcasts so far, the initial one included (who fired most, at a budget)."""
        return list(self._seq)

    def next_events(self) -> list[Event]:
        """Every event final now (rule 6), in the sequencer's order; [] when the run is over."""
        if self.awaiting:
            raise RuntimeError(f"answers still due from agents {sorted(self.awaiting)}")
        crashes, alive = self._crashes, self.alive
        while self._next_crash < len(crashes) and not alive[crashes[self._next_crash][1]]:
            self._next_crash += 1
        heap = self._heap
        crash_first = self._next_crash < len(crashes) and (
            not heap or crashes[self._next_crash][0] <= self._t[heap[0]]
        )  # fmt: skip
        if not crash_first and not heap:
            return []
        # The candidates: the earliest plans, more of them the larger the last round was (a plan
        # far ahead of them is all but never final: some agent within two hops fires first).
        candidates = earliest_plans(self, max(CANDIDATES, 4 * self.last_round))
        t_max = self._t[candidates[-1]] if candidates else crashes[self._next_crash][0]
        low = Lows(*earliest_firings(self, candidates, t_max, 4 * len(candidates)))
        n_crashes = max(final_crashes(self, low, t_max), 1 if crash_first else 0)
        crashing = [crashes[self._next_crash + i][1] for i in range(n_crashes)]
        agents = final_plans(self, candidates, -1 if crash_first else heap[0], low, crashing)
        events: list[Event] = []
        awaiting: dict[int, Tag] = {}
        for _ in range(n_crashes):
            t, agent = crashes[self._next_crash]
            self._next_crash += 1
            if alive[agent]:
                events.append(self._take_crash(t, agent, awaiting))
        for agent in agents:
            events.append(self._take_plan(agent, awaiting))
        self.awaiting = awaiting
        self.last_round = len(events)
        events.sort(key=_order)
        return events

    def _take_crash(self, t: float, agent: int, awaiting: dict[int, Tag]) -> Event:
        self._count(t)
        self._remove(agent)  # its plan dies with it
        awaiting[agent] = _new_tuple(Tag, (_CRASH_CAUSE, agent, 0))
        return _new_tuple(Event, (t, CRASH, agent, -1, 0))

    def _take_plan(self, agent: int, awaiting: dict[int, Tag]) -> Event:
        t = self._t[agent]
        self._count(t)
        self._remove(agent)
        if self._kind[agent] == _DELIVER_KIND:
            sender, seq = self._sender[agent], self._copy_seq[agent]
            awaiting[agent] = _new_tuple(Tag, (_DELIVER_CAUSE, sender, seq))
            return _new_tuple(Event, (t, DELIVER, agent, sender, seq))
        self.grants += 1
        self._seq[agent] += 1
        q = self._seq[agent]
        tag = _new_tuple(Tag, (_STATE, agent, q))
        for j in self.replanners(agent):
            awaiting[j] = tag
        return _new_tuple(Event, (t, FIRE, agent, -1, q))

    def replanners(self, agent: int) -> tuple[int, ...]:
        """The agents that answer a firing of ``agent``: itself, then its live neighbours."""
        if self._answering:
            return self._answering[agent]
        alive = self.alive
        return (agent, *(j for j in self._neighbours[agent] if alive[j]))

    # -- the indexed heap ----------------------------------------------------------------------
    def _count(self, t: float) -> None:
        """One more event given (rule 5)."""
        if self.events >= self.max_events:
            self.t_over = t
            raise EventBudgetExceeded(
                f"more than {self.max_events} events before t = {self.t_end:g} (the run had reached "
                f"t = {t:.6g}); raise --max-events if the network really needs them"
            )
        self.events += 1

    def _before(self, a: int, b: int) -> bool:
        """Whether agent a's plan comes before agent b's: by (t, kind, agent)."""
        ta, tb = self._t[a], self._t[b]
        if ta != tb:
            return ta < tb
        ka, kb = self._kind[a], self._kind[b]
        return ka < kb if ka != kb else a < b

    def _fix(self, slot: int) -> None:
        """Move the agent at ``slot`` up, or else down, to where its plan belongs."""
        heap, slots = self._heap, self._slot
        agent = heap[slot]
        start = slot
        while slot > 0:
            parent = (slot - 1) >> 1
            above = heap[parent]
            if not self._before(agent, above):
                break
            heap[slot] = above
            slots[above] = slot
            slot = parent
        if slot == start:  # not moved up: perhaps down
            size = len(heap)
            while True:
                child = 2 * slot + 1
                if child >= size:
                    break
                if child + 1 < size and self._before(heap[child + 1], heap[child]):
                    child += 1
                below = heap[child]
                if not self._before(below, agent):
                    break
                heap[slot] = below
                slots[below] = slot
                slot = child
        heap[slot] = agent
        slots[agent] = slot

    def _remove(self, agent: int) -> None:
        """Take ``agent``'s plan out of the heap (none: nothing to do)."""
        slot = self._slot[agent]
        if slot < 0:
            return
        self._slot[agent] = -1
        heap = self._heap
        last = heap.pop()
        if last != agent:  # the last agent fills the hole, and _fix records where it settles
            heap[slot] = last
            self._fix(slot)


def _order(ev: Event) -> tuple[float, int, int]:
    """An event's place in the sequencer's order: (t, kind, agent)."""
    return (ev[0], int(ev[1]), ev[2])
