"""Agent ids handed out to processes that do not know theirs (``etswarm agent --claim``, compose's
``--scale``). Pure: time is given.

Rules:

1. ``claim(now)`` gives the first agent, in topology order, that is neither joined nor claimed
   within the last ``lease`` seconds (a claimer that never joins gives its id back by being
   silent for the lease); None when every agent is taken.
2. ``joined(agent)`` takes an agent out for good: it holds its token (whether it claimed its id
   or was started with it).
"""

from __future__ import annotations

from collections.abc import Sequence


class Claims:
    """Which agent ids are free to claim (rules at the top of this module)."""

    def __init__(self, agents: Sequence[str], lease: float) -> None:
        self.agents = list(agents)
        self.lease = lease
        self._claimed_at: dict[str, float] = {}
        self._joined: set[str] = set()
        self._next = 0  # every agent before it is joined or claimed: claims stay O(1) on average

    def joined(self, agent: str) -> None:
        self._joined.add(agent)

    def claim(self, now: float) -> str | None:
        for k in range(len(self.agents)):
            agent = self.agents[(self._next + k) % len(self.agents)]
            if agent in self._joined:
                continue
            at = self._claimed_at.get(agent)
            if at is not None and now - at < self.lease:
                continue
            self._claimed_at[agent] = now
            self._next = (self._next + k + 1) % len(self.agents)
            return agent
        return None
