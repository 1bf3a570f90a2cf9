"""The next-event sequencer shared by the exact and the virtual clock (DESIGN section 4).

Rules:

1. Every agent has at most one plan: its next event time (``math.inf`` for none).
2. The grant is the earliest plan, ties broken by agent order (the topology's order), and
   only if it is not after the horizon ``t_end``.
3. After agent i is granted, i and its neighbours must re-plan (their inputs changed);
   nobody else does. ``awaiting`` lists the agents whose fresh plans are still due, and no
   new grant is given while it is non-empty.
"""

from __future__ import annotations

import heapq
import math
from collections.abc import Sequence


class Sequencer:
    """Grants the earliest planned event; pure, no clock, no I/O."""

    def __init__(self, neighbours: Sequence[Sequence[int]], t_end: float) -> None:
        self._neighbours = [tuple(nb) for nb in neighbours]
        self.t_end = t_end
        self._plan = [math.inf] * len(self._neighbours)
        self._version = [0] * len(self._neighbours)
        self._heap: list[tuple[float, int, int]] = []
        self.awaiting: set[int] = set(range(len(self._neighbours)))
        self.grants = 0

    def plan(self, agent: int, t: float) -> None:
        """Record agent's fresh plan (rule 1)."""
        self._version[agent] += 1
        self._plan[agent] = t
        if t <= self.t_end:
            heapq.heappush(self._heap, (t, agent, self._version[agent]))
        self.awaiting.discard(agent)

    def next_grant(self) -> tuple[float, int] | None:
        """The event to grant now (rule 2), or None when the run is over."""
        if self.awaiting:
            raise RuntimeError(f"plans still due from agents {sorted(self.awaiting)}")
        heap = self._heap
        while heap:
            t, agent, version = heap[0]
            if version != self._version[agent]:
                heapq.heappop(heap)
                continue
            heapq.heappop(heap)
            self.grants += 1
            self.awaiting = {agent, *self._neighbours[agent]}
            return t, agent
        return None

    def replanners(self, agent: int) -> tuple[int, ...]:
        """The agents that re-plan after ``agent`` fires: itself, then its neighbours."""
        return (agent, *self._neighbours[agent])
