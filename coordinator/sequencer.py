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
"""

from __future__ import annotations

import heapq
from collections.abc import Sequence
from typing import Final, NamedTuple

from bus.plan import START_TAG, Cause, EventKind, Plan, Tag

CRASH, DELIVER, FIRE = EventKind.CRASH, EventKind.DELIVER, EventKind.FIRE
_STATE, _CRASH_CAUSE, _DELIVER_CAUSE = Cause.STATE, Cause.CRASH, Cause.DELIVER

_NO_PLAN = -1
# An event and its tags are made per event: tuple.__new__ skips NamedTuple's __new__, a Python frame.
_new_tuple = tuple.__new__
_heappush: Final = heapq.heappush  # bound once: no module lookup per plan
_heappop: Final = heapq.heappop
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
    """Gives the earliest event and knows which answers it awaits; pure, no clock, no I/O."""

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
        self._version = [0] * n
        # heap of (t, kind, agent, sender, seq, version); crashes carry version _NO_PLAN
        self._heap: list[tuple[float, EventKind, int, int, int, int]] = [
            (t, CRASH, i, -1, 0, _NO_PLAN) for t, i in crashes if t <= t_end
        ]
        heapq.heapify(self._heap)
        self._seq = [1] * n  # broadcast numbers given so far (seq 1 is the initial broadcast)
        self.alive = [True] * n
        self.awaiting: dict[int, Tag] = dict.fromkeys(range(n), START_TAG)
        self.events = 0
        self.grants = 0  # firings given (the initial broadcasts are not grants)

    def answer(self, agent: int, tag: Tag, plan: Plan | None) -> bool:
        """Take ``agent``'s answer ``tag`` with its fresh plan (rules 1, 3); False if not due."""
        due = self.awaiting.get(agent)
        if due is not tag and due != tag:  # most answers carry the very tag the event named
            return False
        del self.awaiting[agent]
        self._version[agent] += 1
        if tag[0] == _CRASH_CAUSE:
            self.alive[agent] = False
            self._answering = []
        elif plan is not None and plan[0] <= self.t_end:
            _heappush(self._heap, (plan[0], plan[1], agent, plan[2], plan[3], self._version[agent]))
        return True

    def next_event(self) -> Event | None:
        """The event to happen now (rule 2), or None when the run is over."""
        if self.awaiting:
            raise RuntimeError(f"answers still due from agents {sorted(self.awaiting)}")
        heap = self._heap
        while heap:
            t, kind, agent, sender, seq, version = _heappop(heap)
            if not self.alive[agent] or (kind != CRASH and version != self._version[agent]):
                continue
            if self.events >= self.max_events:
                raise EventBudgetExceeded(
                    f"more than {self.max_events} events before t = {self.t_end:g} (the run had reached "
                    f"t = {t:.6g}); raise --max-events if the network really needs them"
                )
            self.events += 1
            if kind == CRASH:
                self._version[agent] += 1  # its plan dies with it
                self.awaiting = {agent: _new_tuple(Tag, (_CRASH_CAUSE, agent, 0))}
                return _new_tuple(Event, (t, CRASH, agent, -1, 0))
            if kind == DELIVER:
                self.awaiting = {agent: _new_tuple(Tag, (_DELIVER_CAUSE, sender, seq))}
                return _new_tuple(Event, (t, DELIVER, agent, sender, seq))
            self.grants += 1
            self._seq[agent] += 1
            q = self._seq[agent]
            tag = _new_tuple(Tag, (_STATE, agent, q))
            self.awaiting = {j: tag for j in self.replanners(agent)}
            return _new_tuple(Event, (t, FIRE, agent, -1, q))
        return None

    def replanners(self, agent: int) -> tuple[int, ...]:
        """The agents that answer a firing of ``agent``: itself, then its live neighbours."""
        if self._answering:
            return self._answering[agent]
        alive = self.alive
        return (agent, *(j for j in self._neighbours[agent] if alive[j]))

