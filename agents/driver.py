"""The one interface of an agent's clock driver, and what both drivers share.

:class:`etswarm.agents.node.AgentNode` runs the lifecycle and hands every step to a :class:`Driver`
(:mod:`etswarm.agents.virtual`, :mod:`etswarm.agents.realtime`) through the same five calls, whatever the
clock: ``start``, ``on_state``, ``on_grant``, ``on_stop``, ``timing``. A driver reports through
its :class:`DriverContext`: ``report`` when it has its final report (at the stop, its horizon
or its crash), ``die`` when the coordinator holds a crash report.

Shared here: the wire's acceptance of a neighbour's state (:mod:`etswarm.agents.acceptance`), the
publication of broadcasts and fault records, and the crash.
"""

from __future__ import annotations

import threading
from collections.abc import Callable
from typing import ClassVar, NamedTuple

from etswarm.agents.acceptance import refuse_wire_state
from etswarm.agents.core import Broadcast
from etswarm.agents.report import AgentReport
from etswarm.agents.runtime import AgentRuntime, CopyOutcome
from etswarm.bus.clock import Clock, ClockKind
from etswarm.bus.keys import RunKeys
from etswarm.bus.transport import Bus
from etswarm.bus.wire import Control, Grant, State, encode_fault, encode_state

Reject = Callable[[str], None]


class AgentSetupError(Exception):
    """The agent cannot join the run (unknown id, no coordinator, bad configuration)."""


class DriverContext(NamedTuple):
    """What a driver is given: the node's bus, keys, runtime, clock and lock, the agent's crash
    time in the plan (the real-time clock acts on it), and the node's callbacks."""

    bus: Bus
    keys: RunKeys
    runtime: AgentRuntime
    clock: Clock
    lock: threading.Lock
    reject: Reject
    report: Callable[[AgentReport], None]
    die: Callable[[], None]
    crash_at: float | None = None


class Timing(NamedTuple):
    """What a real-time driver measured (empty on the virtual clock)."""

    lateness: list[float]  # per broadcast after t = 0: wall fired - wall planned (s)
    delivery_delay: list[float]  # per applied copy after set-up: sim time applied - stamp
    applied: list[tuple[str, int, float]]  # (sender, seq, sim time applied), for replay


# What each outcome of the fault layer puts on the record (applied and rejected copies: nothing).
_FAULT_KIND = {CopyOutcome.DROPPED: "drop", CopyOutcome.DELAYED: "delay", CopyOutcome.STALE: "stale"}


class Driver:
    """The interface every clock driver has, and the parts they share."""

    kind: ClassVar[ClockKind]

    def __init__(self, ctx: DriverContext) -> None:
        self.ctx = ctx
        self.bus = ctx.bus
        self.runtime = ctx.runtime
        self.core = ctx.runtime.core
        self.clock = ctx.clock
        self.reject = ctx.reject
        self._wire_seq: dict[str, int] = {}  # the last seq accepted off the wire, per sender
        self._state_key = ctx.keys.state(ctx.runtime.agent)
        self._fault_key = ctx.keys.fault(ctx.runtime.agent)
        self._crash_report: AgentReport | None = None

    # -- the interface -------------------------------------------------------------------
    def start(self, x0: list[float], ctl: Control) -> None:
        """``control`` start: broadcast x(0)."""
        raise NotImplementedError

    def on_state(self, sender: str, msg: State) -> None:
        """A neighbour's decoded state message."""
        raise NotImplementedError

    def on_grant(self, grant: Grant) -> None:
        """A decoded message on this agent's ``clock`` key."""
        raise NotImplementedError

    def on_stop(self) -> None:
        """``control`` stop (a driver that reports at its own horizon ignores it). The run's
        horizon is the agent's configuration's, its one source (never the control message's)."""

    @property
    def outlives_coordinator(self) -> bool:
        """Whether the run goes on to its horizon if the coordinator vanishes now."""
        return False

    def timing(self) -> Timing:
        return Timing([], [], [])

    def sim_time(self) -> float:
        """The agent's sim time now, for its log lines: on the virtual clock, its last event's."""
        return self.core.t_ref

    # -- shared parts --------------------------------------------------------------------
    def accept(self, sender: str, msg: State, not_before: float) -> bool:
        """The acceptance rule at the wire (:mod:`etswarm.agents.acceptance`); a refusal is counted."""
        config = self.core.config
        why = refuse_wire_state(
            msg.seq, msg.x_hat, dimension=config.dimension, last_seq=self._wire_seq.get(sender, 0),
            t=msg.t, not_before=not_before, t_end=config.t_end,
        )  # fmt: skip
        if why is not None:
            self.reject(f"state from {sender}: {why}")
            return False
        self._wire_seq[sender] = msg.seq
        return True

    def refused_copy(self, sender: str, seq: int) -> None:
        self.reject(f"state from {sender}: seq {seq} not above the last applied")

    def publish_state(self, b: Broadcast) -> None:
        self.bus.publish(self._state_key, encode_state(b.seq, b.t, list(b.x_hat), self.clock.wall()))

    def record_outcome(
        self, outcome: CopyOutcome, sender: str, seq: int, t: float, t_apply: float | None = None
    ) -> None:
        """What the fault layer did with a copy, on the record (after the step's own messages)."""
        kind = _FAULT_KIND.get(outcome)
        if kind is not None:
            self.publish_fault(kind, sender, seq, t, t_apply if outcome != CopyOutcome.DROPPED else None)

    def publish_fault(
        self, kind: str, sender: str | None, seq: int, t: float, t_apply: float | None = None
    ) -> None:
        self.bus.publish(self._fault_key, encode_fault(kind, sender, seq, t, t_apply, self.clock.wall()))

    def crash(self, t: float) -> None:
        """Finish at the crash time, put the crash on the record and report at once."""
        self._crash_report = self.runtime.crash(t)
        self.publish_fault("crash", None, 0, t)
        self.ctx.report(self._crash_report)
