"""The agent shell on the virtual clock, over any :class:`bus.transport.Bus`.

Rules (what the agent does with each message; the law itself is in the core):

1. Fetch its configuration from ``config/<id>`` (only its row of the topology, and x0),
   subscribe to its neighbours' ``state`` keys, its ``clock/<id>`` and ``control``, then declare
   ``alive/agent/<id>``: when the coordinator sees the token, the agent is listening.
2. ``control`` start: broadcast x(0) (seq 1, t = 0). Neighbour states that arrive before
   the start are held and applied right after it.
3. A neighbour's ``state``: decoded and checked (schema, finite, dimension, seq above the
   last, time not before the agent's own and not after the horizon), else rejected and
   counted. Once every neighbour's initial broadcast is in, the agent begins and publishes its
   first ``plan``; after that, every accepted broadcast is answered by a fresh plan tagged
   with the broadcast it answers (sender, seq).
4. A grant on ``clock/<id>``: fire at the granted time, broadcast, publish the plan tagged
   with its own (id, seq). A grant naming another agent or not fitting is counted as rejected.
5. ``control`` stop: flow to the horizon and publish the summary; then wait for ``done``
   (the coordinator holds every summary) before leaving, so that closing the session cannot
   lose the summary. If the coordinator's token disappears first, leave with an error; the
   wait for ``done`` is bounded too: nothing waits forever.
"""

from __future__ import annotations

import gc
import math
import os
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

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
from bus.transport import Bus, ask


def process_memory_kb() -> tuple[int, int]:
    """(peak resident, anonymous resident) memory of this process image, in kB.

    The peak is the kernel's high-water mark of this image (VmHWM). Not ``ru_maxrss``: Linux
    carries that across exec, so a process spawned by a large parent reports the parent's
    size (every agent showed the coordinator's 59 MiB). Anonymous memory (RssAnon) is what
    the process adds beyond pages of shared libraries.
    """
    found = {"VmHWM:": 0, "RssAnon:": 0}
    try:
        with open("/proc/self/status") as f:
            for line in f:
                parts = line.split()  # e.g. ["VmHWM:", "44016", "kB"]
                if parts and parts[0] in found:
                    found[parts[0]] = int(parts[1])
    except OSError:
        pass
    return found["VmHWM:"], found["RssAnon:"]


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


def fetch_config(bus: Bus, keys: RunKeys, agent: str, timeout: float) -> tuple[AgentConfig, list[float]]:
    """Ask the coordinator for this agent's configuration and x0, retrying until ``timeout``."""
    reply = ask(bus, keys.config(agent), timeout)
    if reply is None:
        raise AgentSetupError(
            f"no coordinator for run '{keys.run_id}' answered within {timeout:g} s "
            f"(asked {keys.config(agent)})"
        )
    ok, payload = reply
    if not ok:
        raise AgentSetupError(payload.decode("utf-8", "replace"))
    try:
        data = decode_obj(payload)
        config = AgentConfig.from_dict(data["config"])
        x0 = [float(v) for v in data["x0"]]
        if config.agent != agent or len(x0) != config.dimension:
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
        self.rejected = 0
        self._lock = threading.Lock()
        self._finished = threading.Event()
        self._error: Exception | None = None
        self._outcome: AgentOutcome | None = None
        self._released_by = math.inf
        self._started = False
        self._coordinator_seen = False
        self._held: list[tuple[str, bytes]] = []
        self.reasons: list[str] = []
        self.received_from: dict[str, int] = {}
        self.handler_cpu_s = 0.0  # CPU time spent handling state and clock messages
        self.handled = 0

    def _reject(self, why: str) -> None:
        self.rejected += 1
        if len(self.reasons) < 20:
            self.reasons.append(why)

    def run(self) -> AgentOutcome:
        """Join, run until stopped, publish the summary; raises AgentSetupError/CoordinatorLost.

        Messages are handled on the bus's delivery thread, one at a time under a lock (a
        hand-over to this thread would add a thread switch to every hop of every step); this
        thread only waits for the end, in bounded waits that keep it responsive to signals.
        """
        keys = self.keys
        config, x0 = fetch_config(self.bus, keys, self.agent, self.config_timeout)
        self._core = AgentCore(config)
        self._x0 = x0
        self.received_from = {j: 0 for j in config.neighbours}
        for j in config.neighbours:
            self.bus.subscribe(keys.state(j), lambda k, p: self._deliver("state", k, p))
        self.bus.subscribe(keys.clock(self.agent), lambda k, p: self._deliver("clock", k, p))
        self.bus.subscribe(keys.control, lambda k, p: self._deliver("control", k, p))
        self.bus.watch_tokens(
            keys.alive("coordinator", "*"), lambda k, alive: self._deliver("coordinator", k, alive)
        )
        gc.collect()
        gc.freeze()  # setup objects live to the end: the collector need not walk them again
        self.bus.declare_token(keys.alive("agent", self.agent))
        while not self._finished.wait(0.5):
            with self._lock:
                if self._outcome is not None and time.monotonic() > self._released_by:
                    break
        with self._lock:
            if self._error is not None:
                raise self._error
            assert self._outcome is not None
            return self._outcome

    def _deliver(self, kind: str, key: str, payload: Any) -> None:
        with self._lock:
            if self._finished.is_set():
                return
            cpu_before = time.thread_time()
            try:
                if self._handle(kind, key, payload):
                    self._finished.set()
            except Exception as exc:  # surfaced by run(); the agent never dies in a callback
                self._error = exc
                self._finished.set()
            if kind in ("state", "clock"):  # the messages of the steps, for the benchmark
                self.handler_cpu_s += time.thread_time() - cpu_before
                self.handled += 1

    def _handle(self, kind: str, key: str, payload: Any) -> bool:
        """Apply one message (rules at the top of the module); True when the agent is done."""
        core = self._core
        if kind == "coordinator":
            if payload:
                self._coordinator_seen = True
            elif self._outcome is not None:
                return True
            elif self._coordinator_seen:
                raise CoordinatorLost(f"the coordinator of run '{self.keys.run_id}' left before the stop")
        elif kind == "control":
            try:
                ctl = decode(ControlMsg, payload)
            except BadMessage as exc:
                self._reject(f"control: {exc}")
                return False
            if ctl.kind == "start" and not self._started:
                self._started = True
                self._publish_state(core.start(self._x0))
                for k, p in self._held:
                    self._on_state(core, k, p)
                self._held.clear()
            elif ctl.kind == "stop" and self._started and self._outcome is None:
                self._outcome = self._stop(core, ctl.t_end)
                self._released_by = time.monotonic() + self.release_timeout
            elif ctl.kind == "done" and self._outcome is not None:
                return True
        elif kind == "state":
            if not self._started:
                self._held.append((key, payload))
            else:
                self._on_state(core, key, payload)
        elif kind == "clock" and self._started:
            self._on_grant(core, payload)
        return False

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
        if not core.receive(msg.t, sender, msg.seq, msg.x_hat):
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
        msg = StateMsg(seq=b.seq, t=b.t, x_hat=list(b.x_hat), wall=self.wall())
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
        peak_kb, anon_kb = process_memory_kb()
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
            handled=self.handled,
            handler_cpu_s=self.handler_cpu_s,
            max_rss_kb=peak_kb,
            rss_anon_kb=anon_kb,
            wall=self.wall(),
        )
        self.bus.publish(self.keys.summary(self.agent), encode(msg))
        return AgentOutcome(report, total_rejected, dict(self.received_from), list(self.reasons))
