"""One agent as every clock drives it: its sans-io core behind its receiver-side fault layer.

The exact clock (``simulate``) and the agent shells drive this same object, so that they
apply the same copies at the same times (docs/design.md); the core and the law never know
about faults. Rules:

1. A neighbour's copy goes through the inbox first (:mod:`etswarm.faults.inbox`): dropped, held, or
   applied at once at the time the caller gives.
2. The plan is the earliest of the core's own firing and the inbox's next held delivery, in
   the sequencer's form :class:`etswarm.bus.plan.Plan`; a delivery before a firing at one
   sim time.
3. A granted delivery applies the held copy at its apply time, unless it is stale.
4. A crash finishes the core at the crash time; the agent does nothing after.
"""

from __future__ import annotations

from collections.abc import Mapping
from enum import StrEnum

from etswarm.agents.core import AgentCore, Broadcast
from etswarm.agents.report import AgentReport
from etswarm.bus.plan import EventKind, Plan, fire_plan
from etswarm.faults.inbox import Fates, HeldCopy, Inbox, LinkCounts


class CopyOutcome(StrEnum):
    """What became of a neighbour's copy at this receiver."""

    APPLIED = "applied"  # given to the core
    DROPPED = "dropped"  # lost by the fault plan
    DELAYED = "delayed"  # held until its apply time
    REJECTED = "rejected"  # refused by the core (not above the last applied)
    STALE = "stale"  # a held copy overtaken by a newer one from the same sender


class NoFaults:
    """The empty fault plan: every copy is delivered at once."""

    def fate(self, sender: str, receiver: str, seq: int, t: float) -> float | None:
        return 0.0


class AgentRuntime:
    """An agent core with its inbox (rules at the top of this module)."""

    def __init__(self, core: AgentCore, rank: Mapping[str, int], plan: Fates | None = None) -> None:
        self.core = core
        self.inbox = Inbox(core.agent, core.config.neighbours, rank, plan or NoFaults())
        self._faulty = plan is not None  # without a plan every copy is applied at once
        self.crashed: float | None = None

    @property
    def agent(self) -> str:
        return self.core.agent

    def on_copy(
        self, t_apply: float, sender: str, seq: int, t: float, x_hat: tuple[float, ...]
    ) -> tuple[CopyOutcome, float]:
        """Take a neighbour's copy stamped ``t`` (rule 1): (APPLIED, t_apply), (DROPPED, t),
        (DELAYED, the time it will be applied) or (REJECTED, t_apply)."""
        if not self._faulty:
            return self._apply(t_apply, sender, seq, x_hat, t), t_apply
        delay = self.inbox.offer(sender, seq, t, x_hat)
        if delay is None:
            return CopyOutcome.DROPPED, t
        if delay > 0.0:
            return CopyOutcome.DELAYED, t + delay
        return self._apply(t_apply, sender, seq, x_hat, t), t_apply

    def plan(self) -> Plan | None:
        """The next event of this agent (rule 2), or None."""
        t_fire = self.core.next_event_time
        held = self.inbox.next_delivery() if self._faulty else None
        if held is not None and held.t_apply <= t_fire and held.t_apply <= self.core.config.t_end:
            return Plan(held.t_apply, EventKind.DELIVER, held.rank, held.seq)
        return fire_plan(t_fire)

    def deliver(self, t: float | None = None) -> tuple[HeldCopy, CopyOutcome]:
        """Apply the held copy due first (rule 3) at its apply time (or at ``t``, on a clock that
        may be late): the copy and APPLIED, STALE or REJECTED."""
        copy = self.inbox.take()
        if copy.seq < self.core.last_applied(copy.sender):
            self.inbox.discard_stale(copy.sender)
            return copy, CopyOutcome.STALE
        return copy, self._apply(copy.t_apply if t is None else t, copy.sender, copy.seq, copy.x_hat, copy.t)

    def bound(self) -> float:
        """A lower bound on this agent's next firing whatever its neighbours broadcast (the
        lookahead the virtual clock batches by; ``math.inf``: none before the horizon)."""
        return self.core.earliest_fire()

    def fire(self, t: float) -> Broadcast:
        return self.core.fire(t)

    def crash(self, t: float) -> AgentReport:
        """Finish at the crash time (rule 4)."""
        self.crashed = t
        report = self.core.finish(max(t, self.core.t_ref))
        report.crashed = t
        return report

    def _apply(
        self, t_apply: float, sender: str, seq: int, x_hat: tuple[float, ...], stamp: float
    ) -> CopyOutcome:
        ok = self.core.receive(t_apply, sender, seq, x_hat, stamp)
        return CopyOutcome.APPLIED if ok else CopyOutcome.REJECTED

    @property
    def sender_of_rank(self) -> dict[int, str]:
        """The neighbour at each rank (agent order)."""
        return {self.inbox.rank[j]: j for j in self.core.config.neighbours}

    def link_counts(self) -> dict[str, dict[str, int]]:
        """Per sender: its copies delivered (applied), dropped, delayed and stale here."""
        counts = self.inbox.counts
        none = LinkCounts()
        return {
            s: {"delivered": n, "dropped": (c := counts.get(s, none)).dropped, "delayed": c.delayed,
                "stale": c.stale}
            for s, n in self.core.applied_from().items()
        }  # fmt: skip
