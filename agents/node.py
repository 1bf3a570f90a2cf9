"""The agent shell's lifecycle, over any :class:`etswarm.bus.transport.Bus`, whatever the clock; the
clock driver (:mod:`etswarm.agents.driver`: :mod:`etswarm.agents.virtual` or
:mod:`etswarm.agents.realtime`) does the steps through one interface.

Rules (what the lifecycle does; the steps are the driver's, the law the core's):

1. Fetch its configuration from ``config/<id>`` (only its row of the topology, x0, its
   neighbours' ranks, the fault plan and the keepalive), subscribe to its neighbours'
   ``state`` keys, its ``clock/<id>`` and ``control``, each with a handler of its own, then
   declare ``alive/agent/<id>``: when the coordinator sees the token, the agent is listening.
2. ``control`` start: the driver broadcasts x(0). Neighbour states that arrive before the
   start are held and handed to the driver right after it. Every state message is decoded
   and checked at the edge; a bad one is rejected and counted.
3. ``control`` stop goes to the driver; whenever the driver has its final report (at the
   stop, at its own horizon, at a crash) the summary is published, then the agent waits for
   ``done`` (the coordinator holds every summary) before leaving, so that closing the session
   cannot lose the summary. If the coordinator's token disappears first, leave with an error,
   unless the driver outlives it (a started real-time run); the wait for ``done`` is bounded
   too: nothing waits forever.
4. After a crash report, on the coordinator's ``kill`` the driver says die
   (:attr:`AgentNode.kill`: SIGKILL).
5. Time is injected (:class:`etswarm.bus.clock.Clock`): a test drives a node without sleeping.
6. Each line the agent logs during the run (each refusal, with its reason) is also published
   on ``agent/<id>/log`` at its sim time, bounded (:mod:`etswarm.agents.log`), for the recording.
"""

from __future__ import annotations

import gc
import math
import os
import signal
import sys
import threading
import time
from collections.abc import Callable
from typing import TYPE_CHECKING, Final, NamedTuple, TypeVar

from etswarm.agents.config import AgentConfig
from etswarm.agents.core import AgentCore
from etswarm.agents.driver import AgentSetupError, Driver, DriverContext
from etswarm.agents.log import AgentLog
from etswarm.agents.realtime import RealtimeAgent
from etswarm.agents.report import AgentReport
from etswarm.agents.runtime import AgentRuntime
from etswarm.agents.summary import summary_fields
from etswarm.agents.virtual import VirtualAgent
from etswarm.bus.clock import Clock, ClockKind, SystemClock, Wake
from etswarm.bus.keys import RunKeys, check_chunk
from etswarm.bus.transport import Bus, ask
from etswarm.bus.wire import BadMessage, decode_control, decode_grant, decode_obj, decode_state, encode_obj

if TYPE_CHECKING:
    from etswarm.faults.plan import FaultPlan

DRIVERS: dict[ClockKind, type[Driver]] = {ClockKind.VIRTUAL: VirtualAgent, ClockKind.REALTIME: RealtimeAgent}


IDLE_WAIT_S: Final = 60.0  # the main thread's longest wait while the handlers run the agent
_thread_time: Final = time.thread_time  # bound once: the compiled handler looks nothing up per call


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


def kill_this_process() -> None:
    """A crash as a crash: SIGKILL, which works in a container or on another machine too."""
    sys.stderr.flush()
    os.kill(os.getpid(), signal.SIGKILL)


_P = TypeVar("_P")  # what a handler is given: a payload, or a token's presence

class CoordinatorLost(Exception):
    """The coordinator left before stopping the run."""


class AgentOutcome(NamedTuple):
    """What the agent shell reports when it leaves."""

    report: AgentReport
    rejected: int
    received_from: dict[str, int]
    reasons: list[str]


class JoinInfo(NamedTuple):
    """What the coordinator gives an agent: its row, x0, its neighbours' ranks, the faults."""

    config: AgentConfig
    x0: list[float]
    ranks: dict[str, int]
    faults: FaultPlan | None
    max_silence: float | None
    clock: ClockKind = ClockKind.VIRTUAL
    speed: float = 1.0
    crash_at: float | None = None  # this agent's crash time in the plan (the real-time clock's)


def fetch_config(bus: Bus, keys: RunKeys, agent: str, timeout: float) -> JoinInfo:
    """Ask the coordinator for this agent's configuration and x0, retrying until ``timeout``."""
    reply = ask(bus, keys.config(agent), timeout)
    if reply is None:
        raise AgentSetupError(
            f"no coordinator for run '{keys.run_id}' answered within {timeout:g} s "
            f"(asked {keys.config(agent)})"
        )
    ok, payload = reply
    if not ok:
        text = payload.decode("utf-8", "replace")
        if "has joined run" in text:  # a second process for this id: both named
            text += f"; this second process for it (pid {os.getpid()}) is refused"
        raise AgentSetupError(text)
    try:
        data = decode_obj(payload)
        if not isinstance(data, dict):
            raise TypeError(f"a {type(data).__name__}, not a map")
        config = AgentConfig.from_dict(data["config"])
        x0 = [float(v) for v in data["x0"]]
        ranks = {str(j): int(k) for j, k in data["ranks"].items()}
        if config.agent != agent or len(x0) != config.dimension or set(ranks) != set(config.neighbours):
            raise ValueError("configuration is for another agent or has a wrong x0")
        name = str(data.get("clock", ClockKind.VIRTUAL))
        speed = float(data.get("speed", 1.0))
        if name not in DRIVERS or not (math.isfinite(speed) and speed > 0):
            raise ValueError(f"clock {name!r} at speed {speed!r}")
        clock = ClockKind(name)
        faults = None
        if data.get("faults") is not None:
            from etswarm.faults.parse import parse_fault_plan

            faults = parse_fault_plan(
                data["faults"], agents=[str(a) for a in data["agents"]], horizon=config.t_end,
                clock=clock, label="fault plan from the coordinator",
            )  # fmt: skip
        silence = data.get("max_silence")
        max_silence = None if silence is None else float(silence)
    except (BadMessage, KeyError, TypeError, ValueError, AttributeError) as exc:
        raise AgentSetupError(f"bad configuration from the coordinator: {exc}") from None
    crash_at = next((t for a, t in faults.crashes if a == agent), None) if faults is not None else None
    return JoinInfo(config, x0, ranks, faults, max_silence, clock, speed, crash_at)


def claim_id(bus: Bus, keys: RunKeys, timeout: float) -> str:
    """An agent id nobody has claimed, from the coordinator (``etswarm agent --claim``): held for
    this process while its session lives (its ``alive/claimer/<nonce>`` token), freed when it goes
    (:mod:`etswarm.coordinator.claims`, rule 2)."""
    nonce = f"{os.getpid()}-{os.urandom(4).hex()}"
    bus.declare_token(keys.alive("claimer", nonce))
    reply = ask(bus, f"{keys.claim}/{nonce}", timeout)
    if reply is None:
        raise AgentSetupError(
            f"no coordinator for run '{keys.run_id}' answered within {timeout:g} s (asked {keys.claim})"
        )
    ok, payload = reply
    text = payload.decode("utf-8", "replace")
    if not ok:
        raise AgentSetupError(text)
    try:
        return check_chunk("agent id", text)
    except ValueError as exc:
        raise AgentSetupError(f"the coordinator handed out a bad id: {exc}") from None


class AgentNode:
    """One agent's lifecycle (rules at the top of this module)."""

    def __init__(
        self,
        bus: Bus,
        run_id: str,
        agent: str,
        *,
        config_timeout: float = 10.0,
        release_timeout: float = 30.0,
        clock: Clock | None = None,
        kill: Callable[[], None] = kill_this_process,
    ) -> None:
        self.bus = bus
        self.release_timeout = release_timeout
        self.keys = RunKeys(run_id)
        self.agent = agent
        self.config_timeout = config_timeout
        self.clock = clock or SystemClock()
        self.kill = kill
        self.rejected = 0
        self._lock = threading.Lock()
        self._finished = Wake()  # is_set on every message
        self._kick = Wake()  # the main thread's: set when the run ends or the agent reports
        self._error: Exception | None = None
        self._outcome: AgentOutcome | None = None
        self._released_by = float("inf")
        self._started = False
        self._coordinator_seen = self._coordinator_gone = False
        self._held: list[tuple[str, bytes]] = []
        self._sender_of_key: dict[str, str] = {}  # a neighbour's state key -> the neighbour
        self.reasons: list[str] = []
        self.log = AgentLog(bus, self.keys.log(agent))  # its lines on agent/<id>/log (rule 6)
        self.handler_cpu_s = 0.0  # CPU time spent handling state and clock messages
        self.handled = 0

    def _reject(self, why: str) -> None:
        self.rejected += 1
        if len(self.reasons) < 20:
            self.reasons.append(why)
        self.log.line("warning", f"rejected: {why}", self._sim_time())

    def _sim_time(self) -> float | None:
        """The agent's sim time for a log line (None before the start)."""
        return self._driver.sim_time() if self._started else None

    def run(self) -> AgentOutcome:
        """Join, run until stopped, publish the summary; raises AgentSetupError/CoordinatorLost.

        Messages are handled on the bus's delivery thread, one at a time under a lock (a
        hand-over to this thread would add a thread switch to every hop of every step); this
        thread only waits for the end, in bounded waits that keep it responsive to signals.
        """
        keys = self.keys
        info = fetch_config(self.bus, keys, self.agent, self.config_timeout)
        self._x0 = info.x0
        runtime = AgentRuntime(AgentCore(info.config, max_silence=info.max_silence), info.ranks, info.faults)
        self._runtime = runtime
        ctx = DriverContext(
            self.bus, keys, runtime, self.clock, self._lock, self._reject, self._reported, self._die,
            info.crash_at,
        )  # fmt: skip
        self._driver = DRIVERS[info.clock](ctx)
        # the sender is the subscription's, so no key is parsed per message
        self._sender_of_key = {keys.state(j): j for j in info.config.neighbours}
        for key in self._sender_of_key:
            self.bus.subscribe(key, self._guarded(self._on_state, timed=True))
        self.bus.subscribe(keys.clock(self.agent), self._guarded(self._on_grant, timed=True))
        self.bus.subscribe(keys.control, self._guarded(self._on_control))
        self.bus.watch_tokens(keys.alive("coordinator", "*"), self._guarded(self._on_coordinator))
        gc.collect()
        gc.freeze()  # setup objects live to the end: the collector need not walk them again
        self.bus.declare_token(keys.alive("agent", self.agent))
        # No periodic wake-up: the handlers kick the main thread when the run ends or the agent
        # reports, and the release deadline is waited for exactly. A thousand agents polling
        # twice a second were a tenth of a core (issue 28).
        while not self._finished.is_set():
            self.clock.wait(self._kick, self._until_released())
            if self._released():
                break
        with self._lock:
            if self._error is not None:
                raise self._error
            assert self._outcome is not None
            return self._outcome

    def _finish(self) -> None:
        """The run is over for this agent: the handlers stop, the main thread returns."""
        self._finished.set()
        self._kick.set()

    def _released(self) -> bool:
        """Whether the agent has reported and its release time has come; else the kick is cleared
        (under the lock: a kick after this check sets it again)."""
        with self._lock:
            released = self._outcome is not None and self.clock.monotonic() >= self._released_by
            if not released:
                self._kick.clear()
            return released

    def _until_released(self) -> float:
        """How long the main thread may wait: until the release time once reported, else
        IDLE_WAIT_S (a bound only: every end of the run kicks it; a signal interrupts the wait)."""
        with self._lock:
            if self._outcome is None:
                return IDLE_WAIT_S
            return min(IDLE_WAIT_S, max(self._released_by - self.clock.monotonic(), 0.0))

    def _guarded(
        self, handler: Callable[[str, _P], None], timed: bool = False
    ) -> Callable[[str, _P], None]:
        """``handler`` run under the lock; an error ends the run instead of the bus thread."""

        def deliver(key: str, payload: _P) -> None:
            with self._lock:
                if self._finished.is_set():
                    return
                cpu_before = _thread_time()
                try:
                    handler(key, payload)
                except Exception as exc:  # surfaced by run(); the agent never dies in a callback
                    self._error = exc
                    self._finish()
                if timed:  # the messages of the steps, for the benchmark
                    self.handler_cpu_s += _thread_time() - cpu_before
                    self.handled += 1

        return deliver

    # -- handlers (under the lock) -------------------------------------------------------
    def _on_coordinator(self, key: str, alive: bool) -> None:
        if alive:
            self._coordinator_seen = True
        elif self._outcome is not None:
            self._finish()
        elif self._coordinator_seen and self._started and self._driver.outlives_coordinator:
            self._coordinator_gone = True  # the run goes on to its horizon
        elif self._coordinator_seen:
            raise CoordinatorLost(
                f"the coordinator of run '{self.keys.run_id}' left before the stop (its liveliness "
                "token vanished: its process ended, or was stopped or cut off past the zenoh lease)"
            )

    def _reported(self, report: AgentReport) -> None:
        """The driver has its final report (stop, horizon or crash): publish the summary."""
        self._outcome = self._publish_summary(report)
        self._released_by = self.clock.monotonic() + self.release_timeout
        self._kick.set()  # the main thread now waits for the release time
        if self._coordinator_gone and report.crashed is None:
            self._finish()  # nobody is left to say done

    def _on_control(self, key: str, payload: bytes) -> None:
        try:
            ctl = decode_control(payload)
        except BadMessage as exc:
            self._reject(f"control: {exc}")
            return
        if ctl.kind == "start" and not self._started:
            self._started = True
            self._driver.start(self._x0, ctl)
            for k, p in self._held:
                self._on_state(k, p)
            self._held.clear()
        elif ctl.kind == "stop" and self._started and self._outcome is None:
            self._driver.on_stop()
        elif ctl.kind == "done" and self._outcome is not None:
            self._finish()

    def _on_state(self, key: str, payload: bytes) -> None:
        if not self._started:
            self._held.append((key, payload))
            return
        sender = self._sender_of_key.get(key)
        if sender is None:
            self._reject(f"state on unexpected key {key}")
            return
        try:
            msg = decode_state(payload)
        except BadMessage as exc:
            self._reject(f"state from {sender}: {exc}")
            return
        self._driver.on_state(sender, msg)

    def _on_grant(self, key: str, payload: bytes) -> None:
        if not self._started:
            return
        try:
            grant = decode_grant(payload)
        except BadMessage as exc:
            self._reject(f"clock: {exc}")
            return
        if grant.agent == self.agent and (self._outcome is None or grant.kind == "kill"):
            self._driver.on_grant(grant)

    def _die(self) -> None:
        """The coordinator holds the crash report: die as a crashed process does (rule 4)."""
        self._finish()
        self.kill()

    def _publish_summary(self, report: AgentReport) -> AgentOutcome:
        links = self._runtime.link_counts()
        timing = self._driver.timing()
        peak_kb, anon_kb = process_memory_kb()
        total_rejected = self.rejected + report.rejected
        received_from = {s: c["delivered"] for s, c in links.items()}
        fields = summary_fields(
            report, rejected=total_rejected, pid=os.getpid(), received_from=received_from, links=links,
            lateness=timing.lateness, delivery_delay=timing.delivery_delay, applied=timing.applied,
            handled=self.handled, handler_cpu_s=self.handler_cpu_s, max_rss_kb=peak_kb,
            rss_anon_kb=anon_kb, wall=self.clock.wall(),
        )  # fmt: skip
        self.log.close(self._sim_time())  # the lines it did not send, said before the summary
        self.bus.publish(self.keys.summary(self.agent), encode_obj(fields))
        return AgentOutcome(report, total_rejected, received_from, list(self.reasons))
