"""One receiver's side of the fault layer (docs/design.md): pure, no clock, no I/O.

Rules:

1. ``offer`` draws the fate of an arriving copy from the fault plan: dropped, delivered at
   once (the caller applies it now), or held until ``stamp + delay``.
2. Held copies leave in the order (apply time, sender's rank, seq): ``next_delivery`` is the
   earliest, ``take`` removes it.
3. A copy older than one already applied from the same sender is stale: the caller (which
   knows what it applied) discards it instead of applying it, and counts it here.
4. Every copy the fault layer touched is counted on its link: dropped, delayed, stale (the
   copies applied are the receiver's count).
"""

from __future__ import annotations

import heapq
from collections.abc import Mapping, Sequence
from typing import NamedTuple, Protocol


class Fates(Protocol):
    """What the inbox needs of a fault plan (:class:`etswarm.faults.plan.FaultPlan`)."""

    def fate(self, sender: str, receiver: str, seq: int, t: float) -> float | None:
        """None: dropped; 0.0: delivered at once; > 0: the delay in sim seconds."""


class LinkCounts:
    """The copies of one sender's broadcasts that the fault layer touched at one receiver."""

    def __init__(self, dropped: int = 0, delayed: int = 0, stale: int = 0) -> None:
        self.dropped, self.delayed, self.stale = dropped, delayed, stale

    def __eq__(self, other: object) -> bool:
        return isinstance(other, LinkCounts) and (self.dropped, self.delayed, self.stale) == (
            other.dropped, other.delayed, other.stale)  # fmt: skip

    def __repr__(self) -> str:
        return f"LinkCounts(dropped={self.dropped}, delayed={self.delayed}, stale={self.stale})"


class HeldCopy(NamedTuple):
    """A delayed copy: applied at ``t_apply``; ``rank`` is the sender's place in agent order.
    Held copies order as tuples: by apply time, then sender rank, then seq."""

    t_apply: float
    rank: int
    seq: int
    sender: str
    t: float  # the sender's stamp
    x_hat: tuple[float, ...]


class Inbox:
    """The copies arriving at ``receiver`` (rules at the top of this module)."""

    def __init__(self, receiver: str, senders: Sequence[str], rank: Mapping[str, int], plan: Fates) -> None:
        self.receiver = receiver
        self.plan = plan
        self.senders = senders
        self.rank = rank  # each sender's place in agent order (shared, not copied: n receivers)
        self.counts: dict[str, LinkCounts] = {}  # made on a link's first fault
        self._held: list[HeldCopy] = []

    def _count(self, sender: str) -> LinkCounts:
        counts = self.counts.get(sender)
        if counts is None:
            counts = self.counts[sender] = LinkCounts()
        return counts

    def offer(self, sender: str, seq: int, t: float, x_hat: tuple[float, ...]) -> float | None:
        """The fate of a copy stamped ``t`` (rule 1): None dropped, 0.0 apply now, > 0 held."""
        delay = self.plan.fate(sender, self.receiver, seq, t)
        if delay is None:
            self._count(sender).dropped += 1
        elif delay > 0.0:
            self._count(sender).delayed += 1
            heapq.heappush(self._held, HeldCopy(t + delay, self.rank[sender], seq, sender, t, x_hat))
        return delay

    def next_delivery(self) -> HeldCopy | None:
        """The held copy due first (rule 2), or None."""
        return self._held[0] if self._held else None

    def take(self) -> HeldCopy:
        """Remove and return the held copy due first."""
        return heapq.heappop(self._held)

    def discard_stale(self, sender: str) -> None:
        """Count a stale copy the receiver discarded."""
        self._count(sender).stale += 1
