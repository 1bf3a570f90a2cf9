"""What every clock driver of an agent shares: the wire's acceptance of a neighbour's state, and
the publication of broadcasts and fault records (:mod:`agents.virtual`, :mod:`agents.realtime`)."""

from __future__ import annotations

from collections.abc import Callable

from agents.acceptance import refuse_state
from agents.core import Broadcast
from agents.runtime import AgentRuntime
from bus.clock import Clock
from bus.keys import RunKeys
from bus.messages import FaultMsg, StateMsg, encode, encode_state
from bus.transport import Bus

Reject = Callable[[str], None]


class Driver:
    """The shared part of a clock driver: its bus, keys, runtime, clock and reject counter."""

    def __init__(self, bus: Bus, keys: RunKeys, runtime: AgentRuntime, clock: Clock, reject: Reject) -> None:
        self.bus = bus
        self.keys = keys
        self.runtime = runtime
        self.core = runtime.core
        self.clock = clock
        self.reject = reject
        self._wire_seq: dict[str, int] = {}  # the last seq accepted off the wire, per sender
        self._state_key = keys.state(runtime.agent)
        self._fault_key = keys.fault(runtime.agent)

    def accept(self, sender: str, msg: StateMsg, not_before: float) -> bool:
        """The acceptance rule at the wire (:mod:`agents.acceptance`); a refusal is counted."""
        config = self.core.config
        why = refuse_state(
            msg.seq, msg.x_hat, dimension=config.dimension, last_seq=self._wire_seq.get(sender, 0),
            t=msg.t, not_before=not_before, t_end=config.t_end,
        )  # fmt: skip
        if why is not None:
            self.reject(f"state from {sender}: {why}")
            return False
        self._wire_seq[sender] = msg.seq
        return True

    def publish_state(self, b: Broadcast) -> None:
        self.bus.publish(self._state_key, encode_state(b.seq, b.t, list(b.x_hat), self.clock.wall()))

    def publish_fault(
        self, kind: str, sender: str | None, seq: int, t: float, t_apply: float | None = None
    ) -> None:
        """What the fault layer did, on the record (after the step's own messages)."""
        msg = FaultMsg(kind=kind, sender=sender, seq=seq, t=t, t_apply=t_apply, wall=self.clock.wall())  # type: ignore[arg-type]
        self.bus.publish(self._fault_key, encode(msg))
