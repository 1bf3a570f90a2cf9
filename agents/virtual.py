"""The agent's virtual-clock driver: state -> plan, grant -> fire, deliver or crash.

Rules (what the driver does with each message of the steps; the law is in the core, the
fault layer in :class:`agents.runtime.AgentRuntime`):

1. At the start, broadcast x(0) (seq 1, t = 0). Once every neighbour's initial broadcast is
   in, begin and publish the first plan (cause ``start``).
2. A neighbour's accepted broadcast goes through the fault layer (dropped, held or applied
   at its stamp) and is answered by a fresh plan tagged with it (cause ``state``): a dropped
   or delayed copy is answered too, so no step waits for a plan that never comes.
3. A grant ``fire`` at t: fire, broadcast, publish the plan tagged with its own broadcast.
   A grant ``deliver``: apply the held copy due first (or discard it as stale), publish the
   plan tagged ``deliver``. A grant ``crash``: report at the crash time and wait for the
   coordinator's ``kill``; then die (:attr:`kill`, SIGKILL in a process).
4. Whatever the fault layer did (drop, delay, stale, crash) is published on
   ``agent/<id>/fault`` after the plan, off the critical path: it is on the record.
5. A grant that does not fit the agent's plan is rejected and counted.
"""

from __future__ import annotations

import math
from collections.abc import Callable

from agents.core import AgentReport
from agents.driver import Driver, Reject
from agents.runtime import AgentRuntime
from bus.clock import Clock
from bus.keys import RunKeys
from bus.messages import GrantMsg, StateMsg, encode_plan
from bus.transport import Bus
from coordinator.sequencer import DELIVER


class VirtualAgent(Driver):
    """Drives one agent's runtime on the virtual clock (rules at the top of this module)."""

    def __init__(
        self, bus: Bus, keys: RunKeys, runtime: AgentRuntime, clock: Clock, reject: Reject,
        on_crash: Callable[[AgentReport], None],
    ) -> None:  # fmt: skip
        super().__init__(bus, keys, runtime, clock, reject)
        self.on_crash = on_crash
        self._sender_of = runtime.sender_of_rank
        self._crash_report: AgentReport | None = None
        self._plan_key = keys.plan(runtime.agent)

    def start(self, x0: list[float]) -> None:
        """Rule 1: the initial broadcast."""
        self.publish_state(self.core.start(x0))

    def on_state(self, sender: str, msg: StateMsg) -> None:
        """Rule 2."""
        core = self.core
        if self.runtime.crashed is not None:
            return  # a crashed agent receives nothing
        if not self.accept(sender, msg, not_before=core.t_ref):
            return
        x_hat = tuple(msg.x_hat)
        outcome, t_apply = self.runtime.on_copy(msg.t, sender, msg.seq, msg.t, x_hat)
        if outcome == "rejected":
            self.reject(f"state from {sender}: seq {msg.seq} not above the last applied")
            return
        if core.running:
            self._publish_plan("state", sender, msg.seq)
        elif core.ready:
            core.begin()
            self._publish_plan("start", None, 0)
        if outcome == "dropped":
            self.publish_fault("drop", sender, msg.seq, msg.t)
        elif outcome == "delayed":
            self.publish_fault("delay", sender, msg.seq, msg.t, t_apply)

    def on_grant(self, grant: GrantMsg) -> None:
        """Rules 3 and 5."""
        core = self.core
        if grant.kind == "kill":
            if self._crash_report is not None:
                self.on_crash(self._crash_report)
            return
        if self.runtime.crashed is not None:
            return
        if not core.running or grant.t < core.t_ref or not math.isfinite(grant.t):
            self.reject(f"clock: grant {grant.step} ({grant.kind} at t {grant.t!r}) does not fit")
            return
        if grant.kind == "crash":
            self._crash_report = self.runtime.crash(grant.t)
            self.publish_fault("crash", None, 0, grant.t)
            return
        plan = self.runtime.plan()
        if grant.kind == "fire":
            if grant.seq != core.seq + 1 or plan is None or plan[0] != grant.t or plan[1] == DELIVER:
                self.reject(f"clock: grant {grant.step} (fire, seq {grant.seq}, t {grant.t!r}) does not fit")
                return
            b = self.runtime.fire(grant.t)
            self.publish_state(b)
            self._publish_plan("state", self.core.agent, b.seq)
            return
        expected = None
        if plan is not None and plan[1] == DELIVER:
            expected = (plan[0], self._sender_of[plan[2]], plan[3])
        if expected != (grant.t, grant.sender, grant.seq):
            self.reject(f"clock: grant {grant.step} (deliver {grant.sender}/{grant.seq}) does not fit")
            return
        copy, outcome = self.runtime.deliver()
        self._publish_plan("deliver", copy.sender, copy.seq)
        if outcome == "stale":
            self.publish_fault("stale", copy.sender, copy.seq, copy.t, copy.t_apply)

    @property
    def crash_report(self) -> AgentReport | None:
        """The report made at the crash (None: no crash)."""
        return self._crash_report

    # -- publications --------------------------------------------------------------------
    def _publish_plan(self, cause: str, agent: str | None, seq: int) -> None:
        plan = self.runtime.plan()
        wall = self.clock.wall()
        if plan is None:
            payload = encode_plan(cause, agent, seq, None, None, None, 0, wall)
        elif plan[1] == DELIVER:
            sender = self._sender_of[plan[2]]
            payload = encode_plan(cause, agent, seq, plan[0], "deliver", sender, plan[3], wall)
        else:
            payload = encode_plan(cause, agent, seq, plan[0], "fire", None, 0, wall)
        self.bus.publish(self._plan_key, payload)
