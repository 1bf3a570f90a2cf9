"""The agent shell on the virtual clock, over any :class:`bus.transport.Bus`.

Rules (what the agent does with each message; the law itself is in the core):

1. Fetch its configuration from ``config/<id>`` (only its row of the topology, and x0),
   subscribe to its neighbours' ``state`` keys, ``clock`` and ``control``, then declare
   ``alive/agent/<id>``: when the coordinator sees the token, the agent is listening.
2. ``control`` start: broadcast x(0) (seq 1, t = 0). Neighbour states that arrive before
   the start are held and applied right after it.
3. A neighbour's ``state``: decoded and checked (schema, finite, dimension, seq above the
   last, time not before the agent's own and not after the horizon), else rejected and
   counted. Once every neighbour's initial broadcast is in, the agent begins and publishes its
   first ``plan``; after that, every accepted broadcast is answered by a fresh plan tagged
   with the broadcast it answers (sender, seq).
4. A ``clock`` grant naming this agent: fire at the granted time, broadcast, publish the plan
   tagged with its own (id, seq). Grants for others are ignored; malformed ones are counted.
5. ``control`` stop: flow to the horizon and publish the summary; then wait for ``done``
   (the coordinator holds every summary) before leaving, so that closing the session cannot
   lose the summary. If the coordinator's token disappears first, leave with an error; the
   wait for ``done`` is bounded too: nothing waits forever.
"""

from __future__ import annotations

import math
import os
import queue
import resource
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from agents.config import AgentConfig
from agents.core import AgentCore, AgentReport
from bus.keys import RunKeys
from bus.messages import (
    BadMessage,
    ControlMsg,
    GrantMsg,
    PlanMsg,
    StateMsg,
    SummaryMsg,
    decode,
    decode_obj,
    encode,
)
from bus.transport import Bus


class AgentSetupError(RuntimeError):
    """The agent cannot join the run (unknown id, no coordinator, bad configuration)."""


class CoordinatorLost(RuntimeError):
    """The coordinator left before stopping the run."""


@dataclass
class AgentOutcome:
    """What the agent shell reports when it leaves."""

    report: AgentReport
    rejected: int
    received_from: dict[str, int]
    reasons: list[str] = field(default_factory=list)


def fetch_config(bus: Bus, keys: RunKeys, agent: str, timeout: float) -> tuple[AgentConfig, np.ndarray]:
    """Ask the coordinator for this agent's configuration and x0, retrying until ``timeout``."""
    deadline = time.monotonic() + timeout
    while True:
        left = deadline - time.monotonic()
        if left <= 0:
            raise AgentSetupError(
                f"no coordinator for run '{keys.run_id}' answered within {timeout:g} s "
                f"(asked {keys.config(agent)})"
            )
        reply = bus.query(keys.config(agent), timeout=min(1.0, max(left, 0.05)))
        if reply is None:
            time.sleep(min(0.1, max(left, 0.0)))
            continue
        ok, payload = reply
        if not ok:
            raise AgentSetupError(payload.decode("utf-8", "replace"))
        try:
            data = decode_obj(payload)
            config = AgentConfig.from_dict(data["config"])
            x0 = np.array(data["x0"], dtype=np.float64)
            if config.agent != agent or x0.shape != (config.dimension,):
                raise ValueError("configuration is for another agent or has a wrong x0")
        except (BadMessage, KeyError, TypeError, ValueError) as exc:
            raise AgentSetupError(f"bad configuration from the coordinator: {exc}") from None
        return config, x0


class AgentNode:
    """One agent on the virtual clock (rules at the top of this module)."""

    def __init__(
        self,
        bus: Bus,
        run_id: str,
        agent: str,
        *,
        config_timeout: float = 10.0,
        release_timeout: float = 30.0,
        wall_clock: Callable[[], float] = time.time,
    ) -> None:
        self.bus = bus
        self.release_timeout = release_timeout
        self.keys = RunKeys(run_id)
        self.agent = agent
        self.config_timeout = config_timeout
        self.wall = wall_clock
        self.inbox: queue.Queue[tuple[str, str, Any]] = queue.Queue()
        self.rejected = 0
        self.reasons: list[str] = []
        self.received_from: dict[str, int] = {}

    def _reject(self, why: str) -> None:
        self.rejected += 1
        if len(self.reasons) < 20:
            self.reasons.append(why)

    def run(self) -> AgentOutcome:
        """Join, run until stopped, publish the summary; raises AgentSetupError/CoordinatorLost."""
        keys = self.keys
        config, x0 = fetch_config(self.bus, keys, self.agent, self.config_timeout)
        core = AgentCore(config)
        self.received_from = {j: 0 for j in config.neighbours}
        put = self.inbox.put
        for j in config.neighbours:
            self.bus.subscribe(keys.state(j), lambda k, p: put(("state", k, p)))
        self.bus.subscribe(keys.clock, lambda k, p: put(("clock", k, p)))
        self.bus.subscribe(keys.control, lambda k, p: put(("control", k, p)))
        self.bus.watch_tokens(keys.alive("coordinator", "*"), lambda k, alive: put(("coordinator", k, alive)))
        self.bus.declare_token(keys.alive("agent", self.agent))

        started = False
        held: list[tuple[str, bytes]] = []
        coordinator_seen = False
        outcome: AgentOutcome | None = None
        released_by = math.inf
        while True:
            try:
                # A bounded wait keeps the main thread responsive to signals; it never spins.
                kind, key, payload = self.inbox.get(timeout=0.5)
            except queue.Empty:
                if outcome is not None and time.monotonic() > released_by:
                    return outcome
                continue
            if kind == "coordinator":
                if payload:
                    coordinator_seen = True
                elif outcome is not None:
                    return outcome
                elif coordinator_seen:
                    raise CoordinatorLost(f"the coordinator of run '{keys.run_id}' left before the stop")
            elif kind == "control":
                try:
                    ctl = decode(ControlMsg, payload)
                except BadMessage as exc:
                    self._reject(f"control: {exc}")
                    continue
                if ctl.kind == "start" and not started:
                    started = True
                    self._publish_state(core.start(x0))
                    for k, p in held:
                        self._on_state(core, k, p)
                    held.clear()
                elif ctl.kind == "stop" and started and outcome is None:
                    outcome = self._stop(core, ctl.t_end)
                    released_by = time.monotonic() + self.release_timeout
                elif ctl.kind == "done" and outcome is not None:
                    return outcome
            elif kind == "state":
                if not started:
                    held.append((key, payload))
                else:
                    self._on_state(core, key, payload)
            elif kind == "clock" and started:
                self._on_grant(core, payload)

    # -- message handlers ----------------------------------------------------------------
    def _on_state(self, core: AgentCore, key: str, payload: bytes) -> None:
        where = self.keys.agent_of(key)
        if where is None:
            self._reject(f"state on unexpected key {key}")
            return
        sender = where[0]
        try:
            msg = decode(StateMsg, payload)
        except BadMessage as exc:
            self._reject(f"state from {sender}: {exc}")
            return
        if msg.t < core.t_ref or msg.t > core.config.t_end:
            self._reject(f"state from {sender}: sim time {msg.t!r} outside [{core.t_ref!r}, t_end]")
            return
        if not core.receive(msg.t, sender, msg.seq, np.array(msg.x_hat)):
            # The core counted it (old seq or wrong dimension); keep the reason only.
            if len(self.reasons) < 20:
                self.reasons.append(f"state from {sender}: seq {msg.seq}, dimension {len(msg.x_hat)}")
            return
        self.received_from[sender] += 1
        if core.running:
            self._publish_plan(core, sender, msg.seq)
        elif core.ready:
            core.begin()
            self._publish_plan(core, None, 0)

    def _on_grant(self, core: AgentCore, payload: bytes) -> None:
        try:
            grant = decode(GrantMsg, payload)
        except BadMessage as exc:
            self._reject(f"clock: {exc}")
            return
        if grant.agent != self.agent:
            return
        if (
            not core.running
            or grant.seq != core.seq + 1
            or grant.t < core.t_ref
            or not math.isfinite(grant.t)
        ):
            self._reject(f"clock: grant {grant.step} (seq {grant.seq}, t {grant.t!r}) does not fit")
            return
        b = core.fire(grant.t)
        self._publish_state(b)
        self._publish_plan(core, self.agent, b.seq)

    # -- publications --------------------------------------------------------------------
    def _publish_state(self, b: Any) -> None:
        msg = StateMsg(seq=b.seq, t=b.t, x_hat=b.x_hat.tolist(), wall=self.wall())
        self.bus.publish(self.keys.state(self.agent), encode(msg))

    def _publish_plan(self, core: AgentCore, cause: str | None, seq: int) -> None:
        t_next = core.next_event_time
        msg = PlanMsg(
            cause_agent=cause,
            cause_seq=seq,
            t_next=None if t_next == math.inf else t_next,
            wall=self.wall(),
        )
        self.bus.publish(self.keys.plan(self.agent), encode(msg))

    def _stop(self, core: AgentCore, t_end: float) -> AgentOutcome:
        report = core.finish(max(t_end, core.t_ref))
        total_rejected = self.rejected + core.rejected
        msg = SummaryMsg(
            pid=os.getpid(),
            broadcasts=report.broadcasts,
            trigger_times=report.trigger_times,
            final_state=report.final_state,
            psi=report.psi,
            saturated_until=report.saturated_until,
            rejected=total_rejected,
            received=report.received,
            received_from=self.received_from,
            lateness=[],
            max_rss_kb=resource.getrusage(resource.RUSAGE_SELF).ru_maxrss,
            wall=self.wall(),
        )
        self.bus.publish(self.keys.summary(self.agent), encode(msg))
        return AgentOutcome(report, total_rejected, dict(self.received_from), list(self.reasons))
