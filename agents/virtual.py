"""The agent's virtual-clock driver: state -> plan, grant -> fire, deliver or crash.

Rules (what the driver does with each message of the steps; the law is in the core, the
fault layer in :class:`etswarm.agents.runtime.AgentRuntime`):

1. At the start, broadcast x(0) (seq 1, t = 0). Once every neighbour's initial broadcast is
   in, begin and publish the first plan (cause ``start``).
2. A neighbour's accepted broadcast goes through the fault layer (dropped, held or applied
   at its stamp) and is answered by a fresh plan tagged with it (cause ``state``): a dropped
   or delayed copy is answered too, so no step waits for a plan that never comes.
3. A grant ``fire`` at t: fire, broadcast, publish the plan tagged with its own broadcast.
   A grant ``deliver``: apply the held copy due first (or discard it as stale), publish the
   plan tagged ``deliver``. A grant ``crash``: report at the crash time; at the coordinator's
   ``kill``, die (SIGKILL in a process).
4. Whatever the fault layer did (drop, delay, stale, crash) is published on
   ``agent/<id>/fault`` after the plan, off the critical path: it is on the record.
5. A grant that does not fit the agent's plan is rejected and counted.
6. ``control`` stop: flow to the horizon and report.
"""

from __future__ import annotations

import math

from etswarm.agents.driver import Driver, DriverContext
from etswarm.agents.runtime import CopyOutcome
from etswarm.bus.answers import encode_answer
from etswarm.bus.clock import ClockKind
from etswarm.bus.plan import Cause, EventKind
from etswarm.bus.wire import Control, Grant, State


class VirtualAgent(Driver):
    """Drives one agent's runtime on the virtual clock (rules at the top of this module)."""

    kind = ClockKind.VIRTUAL

    def __init__(self, ctx: DriverContext) -> None:
        super().__init__(ctx)
        self._sender_of = ctx.runtime.sender_of_rank
        self._plan_key = ctx.keys.plan(ctx.runtime.agent)

    def start(self, x0: list[float], ctl: Control) -> None:
        """Rule 1: the initial broadcast."""
        self.publish_state(self.core.start(x0))

    def on_state(self, sender: str, msg: State) -> None:
        """Rule 2."""
        core = self.core
        if self.runtime.crashed is not None:
            return  # a crashed agent receives nothing
        if not self.accept(sender, msg, not_before=core.t_ref):
            return
        outcome, t_apply = self.runtime.on_copy(msg.t, sender, msg.seq, msg.t, tuple(msg.x_hat))
        if outcome == CopyOutcome.REJECTED:
            self.refused_copy(sender, msg.seq)
            return
        if core.running:
            self._publish_plan(Cause.STATE, sender, msg.seq)
        elif core.ready:
            core.begin()
            self._publish_plan(Cause.START, None, 0)
        self.record_outcome(outcome, sender, msg.seq, msg.t, t_apply)

    def on_grant(self, grant: Grant) -> None:
        """Rules 3 and 5."""
        core = self.core
        if grant.kind == "kill":
            if self._crash_report is not None:
                self.ctx.die()
            return
        if self.runtime.crashed is not None:
            return
        if not core.running or grant.t < core.t_ref or not math.isfinite(grant.t):
            self.reject(f"clock: grant {grant.step} ({grant.kind} at t {grant.t!r}) does not fit")
            return
        if grant.kind == "crash":
            self.crash(grant.t)
            return
        plan = self.runtime.plan()
        if grant.kind == "fire":
            fits = plan is not None and plan.t == grant.t and plan.kind == EventKind.FIRE
            if grant.seq != core.seq + 1 or not fits:
                self.reject(f"clock: grant {grant.step} (fire, seq {grant.seq}, t {grant.t!r}) does not fit")
                return
            b = self.runtime.fire(grant.t)
            self.publish_state(b)
            self._publish_plan(Cause.STATE, self.core.agent, b.seq)
            return
        expected = None
        if plan is not None and plan.kind == EventKind.DELIVER:
            expected = (plan.t, self._sender_of[plan.sender], plan.seq)
        if expected != (grant.t, grant.sender, grant.seq):
            self.reject(f"clock: grant {grant.step} (deliver {grant.sender}/{grant.seq}) does not fit")
            return
        copy, outcome = self.runtime.deliver()
        self._publish_plan(Cause.DELIVER, copy.sender, copy.seq)
        self.record_outcome(outcome, copy.sender, copy.seq, copy.t, copy.t_apply)

    def on_stop(self) -> None:
        """Rule 6: flow to the horizon of the agent's configuration."""
        core = self.core
        self.ctx.report(core.finish(max(core.config.t_end, core.t_ref)))

    def _publish_plan(self, cause: Cause, agent: str | None, seq: int) -> None:
        runtime = self.runtime
        payload = encode_answer(cause, agent, seq, runtime.plan(), self._sender_of, self.clock.wall(),
                                runtime.bound())  # fmt: skip
        self.bus.publish(self._plan_key, payload)
