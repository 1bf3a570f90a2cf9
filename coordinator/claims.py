"""Agent ids handed out to processes that do not know theirs (``etswarm agent --claim``, ``agents
--count``, compose's ``--scale``). Pure: time is given.

Rules:

1. ``claim(now, claimer)`` gives the first agent, in topology order, that is neither joined nor
   held by a claim; None when every agent is taken.
2. A claim made by a named claimer (a session holding its ``alive/claimer/<id>`` token) is held
   until that agent joins or the claimer is seen to go (``released``: its token vanished, its
   process exited): then its ids not joined are free again at once. It never lapses while the
   claimer lives, so no second process is handed an id whose first is still starting.
3. A claim made without a claimer (an older client) lapses after ``lease`` seconds.
4. ``joined(agent)`` takes an agent out for good: it holds its token (whether it claimed its id
   or was started with it).
5. :meth:`unjoined` says which ids are held by which claimer and not joined: a rogue claimer that
   takes every id and never joins is named in the run's join timeout.
"""

from __future__ import annotations

from collections.abc import Sequence


class Claims:
    """Which agent ids are free to claim (rules at the top of this module)."""

    def __init__(self, agents: Sequence[str], lease: float) -> None:
        self.agents = list(agents)
        self.lease = lease
        self._claimed_at: dict[str, float] = {}
        self._holder: dict[str, str] = {}  # agent -> the claimer holding it (rule 2)
        self._joined: set[str] = set()
        self._next = 0  # every agent before it is joined or claimed: claims stay O(1) on average

    def joined(self, agent: str) -> None:
        self._joined.add(agent)
        self._holder.pop(agent, None)

    def released(self, claimer: str) -> list[str]:
        """Rule 2: ``claimer`` is gone; the ids it held and did not join, now free."""
        freed = [a for a, c in self._holder.items() if c == claimer]
        for agent in freed:
            del self._holder[agent]
            self._claimed_at.pop(agent, None)
        if freed:
            self._next = min(self._next, min(self.agents.index(a) for a in freed))
        return freed

    def claim(self, now: float, claimer: str | None = None) -> str | None:
        for k in range(len(self.agents)):
            agent = self.agents[(self._next + k) % len(self.agents)]
            if agent in self._joined or agent in self._holder:
                continue
            at = self._claimed_at.get(agent)
            if at is not None and now - at < self.lease:
                continue
            self._claimed_at[agent] = now
            if claimer is not None:
                self._holder[agent] = claimer
            self._next = (self._next + k + 1) % len(self.agents)
            return agent
        return None

    def unjoined(self) -> str:
        """Rule 5: ``"; ids 1..5 claimed by one session (claimer C) and never joined"``, or ""."""
        by: dict[str, list[str]] = {}
        for agent, claimer in self._holder.items():
            by.setdefault(claimer, []).append(agent)
        if not by:
            return ""
        order = {a: k for k, a in enumerate(self.agents)}
        parts = []
        for claimer, ids in sorted(by.items()):
            ids.sort(key=order.__getitem__)
            ranks = [order[a] for a in ids]
            run = len(ids) > 2 and ranks[-1] - ranks[0] == len(ids) - 1  # contiguous in topology order
            shown = f"{ids[0]}..{ids[-1]}" if run else ", ".join(ids[:5]) + (", ..." if len(ids) > 5 else "")
            what = f"id{'s' if len(ids) > 1 else ''} {shown}"
            parts.append(f"{what} claimed by one session (claimer {claimer}) and never joined")
        return "; " + "; ".join(parts)
