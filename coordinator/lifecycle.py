"""The coordinator's lifecycle of a run, whatever the clock (docs/design.md).

Rules:

1. Serve ``config/<id>`` (each agent's row, x0, its neighbours' ranks, the fault plan and
   the keepalive; an unknown id gets an error reply naming the topology) and ``run`` (the
   topology document and run parameters, for the recorder).
2. Wait until every agent's token (and the recorder's, when one is expected) is present,
   then publish ``control`` start and hand the run to the clock driver.
3. When the driver says the steps are over, publish ``control`` stop, collect every agent's
   summary (and the recorder's report), and publish ``control`` done: only then may agents
   and recorder close their sessions.
4. A summary is taken by :func:`etswarm.agents.acceptance.refuse_summary`, the recorder's rule too:
   once per agent, in the network's dimension, after the stop (on the real-time clock, from
   the horizon on), or earlier the crash summary of an agent the fault plan crashes, once its
   crash is due. An agent that crashed by the fault plan is an expected absence: its summary
   came at its crash, its token may vanish. Any other agent's token vanishing before its
   summary, or any phase making no progress for its timeout, ends the run with
   :class:`RunFailed` naming the agent: nothing waits forever.
5. The recorder's verification is held against the summaries taken here: a count that
   differs (an agent's sent, the total recorded) makes it fail, naming the member.
6. Messages are handled where the bus delivers them, one at a time under the lock, each
   kind by its own handler; the calling thread is the watchdog.

The phases and what moves the run from one to the next (:data:`TRANSITIONS`; any other
move is a bug, refused by :meth:`RunCoordinator._advance_phase`):

    JOIN       -- every agent (and the recorder) joined: publish start -->  STEPS
    STEPS      -- the clock driver has no event left: publish stop  -->  SUMMARIES
    SUMMARIES  -- every agent's summary is in                       -->  REPORT
    REPORT     -- the recorder's verification is in (or none due): done -->  DONE
"""

from __future__ import annotations

import threading
from collections.abc import Callable
from enum import StrEnum
from typing import TYPE_CHECKING, Protocol, TypeVar, Unpack, cast

from etswarm.agents.acceptance import come, refuse_summary
from etswarm.agents.summary import report_of
from etswarm.bus.clock import Clock, SystemClock, Wake
from etswarm.bus.keys import RunKeys
from etswarm.bus.messages import BadMessage, ControlMsg, ReportMsg, SummaryMsg, decode, encode, encode_obj
from etswarm.bus.transport import Bus
from etswarm.coordinator import spec as run_spec
from etswarm.coordinator.claiming import ClaimDesk
from etswarm.coordinator.claims import Claims
from etswarm.coordinator.guard import guard
from etswarm.coordinator.request import RunRequest
from etswarm.coordinator.spec import CoordinatorOutcome, Progress, RunFailed, Waits, config_document
from etswarm.coordinator.summary import cross_check

if TYPE_CHECKING:
    from etswarm.recorder.records import Verdict

_P = TypeVar("_P")  # what a handler is given: a payload, or a token's presence
CLAIM_LEASE_S = 30.0  # a claimed id not joined within it may be claimed again
RECORDER_GRACE_S = 1.0  # how long a vanished recorder's last words may take to arrive
RECORDER_LEFT = "the recorder left the run before its verification (liveliness lost)"
LEASE_S = 10.0  # zenoh's transport/link/tx/lease default: a silent peer is dropped after it


class Phase(StrEnum):
    """Where a run is in its lifecycle (the table at the top of this module)."""

    JOIN = "join"
    STEPS = "steps"
    SUMMARIES = "summaries"
    REPORT = "report"
    DONE = "done"


TRANSITIONS: dict[Phase, Phase] = {
    Phase.JOIN: Phase.STEPS,
    Phase.STEPS: Phase.SUMMARIES,
    Phase.SUMMARIES: Phase.REPORT,
    Phase.REPORT: Phase.DONE,
}


class ClockDriver(Protocol):
    """What the lifecycle needs of a clock driver (:mod:`etswarm.coordinator.virtual`)."""

    plans: int
    step_walls: list[float]
    round_sizes: list[int]

    @property
    def grants(self) -> int:
        """Events granted so far."""

    def attach(self, run: RunCoordinator) -> None:
        """Declare the driver's subscriptions; ``run`` is the lifecycle it reports to."""

    clock_name: str
    speed: float

    def start_fields(self) -> run_spec.StartFields:
        """What the start message carries for this clock (the real-time clock's t0 and speed)."""

    def begin(self) -> None:
        """The run has started (control start is out)."""

    def tick(self) -> None:
        """Called by the watchdog every quarter second while the steps run."""

    def on_crash_report(self, agent: int) -> bool:
        """The summary of a crashed agent has arrived; False if no crash of it was due."""

    def stalled(self, limit: float) -> str:
        """What the driver has waited for in vain for ``limit`` seconds."""


class RunCoordinator:
    """One run's lifecycle (rules at the top of this module), with a clock driver for the steps."""

    def __init__(
        self,
        bus: Bus,
        spec: RunRequest,
        driver: ClockDriver,
        *,
        waits: Waits | None = None,
        expect_recorder: bool = False,
        progress: Progress | None = None,
        clock: Clock | None = None,
    ) -> None:
        self.bus = bus
        self.spec = spec
        self.keys = RunKeys(spec.run_id)
        self.topology = topology = spec.topology
        self.t_end = spec.t_end
        self.driver = driver
        self.run_document = spec.run_document
        self.expect_recorder = expect_recorder
        self.waits = waits or Waits()
        self.progress = progress
        self.clock = clock or SystemClock()
        self.pids: dict[str, int] = {}
        # what is known of an agent whose token vanished (e.g. "its process is stopped")
        self.describe_absence: Callable[[str], str | None] = lambda agent: None
        self.watch: Callable[[], None] | None = None  # called while waiting (process checks)
        self.cpu_probe: Callable[[], float] | None = None  # CPU seconds of the swarm so far
        # (monotonic time, swarm CPU or None) at "join", "events" (virtual clock), "stop": mark()
        self.marks: dict[str, tuple[float, float | None]] = {}
        self.index = {a: i for i, a in enumerate(topology.agents)}
        self.lock = threading.Lock()
        self._finished = Wake()  # waited on by the main thread alone; is_set on every message
        self._error: RunFailed | None = None
        self.phase = Phase.JOIN
        self._progress_at = self.clock.monotonic()
        self._alive: set[str] = set()
        self.claims = Claims(topology.agents, CLAIM_LEASE_S)
        self._recorder_alive = False
        self._recorder_gone_at: float | None = None
        self._summaries: dict[str, SummaryMsg] = {}
        self.refused_summaries = 0
        self._crash_at = dict(spec.faults.crashes if spec.faults is not None else ())
        self._t0: float | None = None  # the real-time clock's start, and its speed
        self._speed = 1.0
        self.crashed: dict[str, float] = {}
        self.recorder_report: Verdict | None = None
        self.control = 0
        self._beat = self.clock.monotonic()  # the main loop's last look (a stopped launcher's gap)

    # -- set-up --------------------------------------------------------------------------
    def serve(self) -> None:
        """Declare the queryables and subscriptions; call before any agent starts."""
        keys = self.keys
        self.bus.serve(f"{keys.root}/config/*", self._config_reply)
        self.bus.serve(keys.run, lambda _k: (True, encode_obj(self.run_document)))
        ClaimDesk(self).serve()
        self.bus.subscribe(f"{keys.root}/agent/*/summary", self.guarded(self._on_summary))
        self.bus.subscribe(keys.recorder_report, self.guarded(self._on_recorder_report))
        self.bus.watch_tokens(f"{keys.root}/alive/*/*", self.guarded(self._on_token))
        self.driver.attach(self)
        self.bus.declare_token(keys.alive("coordinator", keys.run_id))

    def _config_reply(self, key: str) -> tuple[bool, bytes]:
        parts = self.keys.parse(key)
        agent = parts.agent if parts is not None and parts.kind == "config" else key
        i = self.index.get(agent or "")
        if i is None:
            topo = self.topology
            known = ", ".join(topo.agents[:10]) + (", ..." if topo.n > 10 else "")
            return False, f"agent '{agent}' is not in topology '{topo.name}' (agents: {known})".encode()
        if agent in self._alive:  # a second process for an id that holds its token: refused, named
            first = f"pid {self.pids[agent]}" if agent in self.pids else "its pid is the launcher's to tell"
            return False, f"agent '{agent}' has joined run '{self.keys.run_id}' already ({first})".encode()
        return True, encode_obj(config_document(self.spec, i, self.driver.clock_name, self.driver.speed))

    # -- the run (watchdog) --------------------------------------------------------------
    def run(self) -> CoordinatorOutcome:
        started = self.clock.monotonic()
        with self.lock:
            self._progress_at = started
            self._maybe_start()
        while not self.clock.wait(self._finished, 0.25):
            self._beat = self.clock.monotonic()
            if self.watch is not None:
                try:
                    self.watch()
                except RunFailed as exc:
                    self.fail(exc)
                    break
            with self.lock:
                gone = self._recorder_gone_at
                if gone is not None and self.clock.monotonic() - gone > RECORDER_GRACE_S:
                    self.fail(RunFailed(RECORDER_LEFT))
                    break
                if self.phase == Phase.STEPS:
                    self.driver.tick()
                limit = self.waits.join if self.phase == Phase.JOIN else self.waits.step
                if self.clock.monotonic() - self._progress_at > limit:
                    self.fail(RunFailed(self._stalled(limit)))
        with self.lock:
            if self._error is not None:
                raise self._error
            d = self.driver
            return CoordinatorOutcome(
                reports=[report_of(a, self._summaries[a]) for a in self.topology.agents],
                summaries=dict(self._summaries),
                grants=d.grants,
                plans=d.plans,
                control=self.control,
                wall_seconds=self.clock.monotonic() - started,
                recorder_report=self.recorder_report,
                step_walls=list(d.step_walls),
                round_sizes=list(d.round_sizes),
                started=started,
                marks=dict(self.marks),
                crashed=dict(self.crashed),
            )

    @property
    def joined(self) -> int:
        """How many of the topology's agents have joined so far."""
        return len(self._alive)

    def fail(self, exc: RunFailed) -> None:
        """End the run with ``exc`` (the first failure wins), or with this process's own stop as
        its cause if the watchdog missed its beats for half the lease (:func:`launcher_stopped`)."""
        if self._error is None:
            self._error = run_spec.launcher_stopped(self.clock.monotonic() - self._beat, LEASE_S, exc)
        self._finished.set()

    def progressed(self) -> None:
        """The run moved: the watchdog's timeout starts again."""
        self._progress_at = self.clock.monotonic()

    def _stalled(self, limit: float) -> str:
        topo = self.topology
        if self.phase == Phase.JOIN:
            missing = [a for a in topo.agents if a not in self._alive]
            shown = ", ".join(missing[:10]) + (", ..." if len(missing) > 10 else "")
            extra = "" if self._recorder_alive or not self.expect_recorder else "; the recorder is missing"
            extra += self.claims.unjoined()  # a rogue claimer is named
            return f"agents did not join within {limit:g} s (missing: {shown or 'none'}{extra})"
        if self.phase == Phase.STEPS:
            return self.driver.stalled(limit)
        if self.phase == Phase.SUMMARIES:
            silent = ", ".join(a for a in topo.agents if a not in self._summaries)
            return f"no summary within {limit:g} s from agent(s) {silent}"
        return f"the recorder sent no verification within {limit:g} s"

    # -- the lifecycle (under the lock) --------------------------------------------------
    def guarded(self, handler: Callable[[str, _P], None]) -> Callable[[str, _P], None]:
        """``handler`` run under the lock; a RunFailed it raises ends the run (drivers use it too)."""
        return guard(self.lock, self._finished, handler, self.fail)

    def _advance_phase(self, phase: Phase) -> None:
        if TRANSITIONS.get(self.phase) != phase:
            raise RuntimeError(f"the run cannot go from {self.phase} to {phase}")
        self.phase = phase
        self.progressed()

    def _maybe_start(self) -> None:
        if self.phase != Phase.JOIN or len(self._alive) < self.topology.n:
            return
        if self.expect_recorder and not self._recorder_alive:
            return
        self.mark("join")
        self._advance_phase(Phase.STEPS)
        fields = self.driver.start_fields()
        self._t0, self._speed = fields.get("t0"), fields.get("speed", 1.0)
        self._publish_control("start", **fields)
        self.driver.begin()

    def mark(self, name: str) -> None:
        """When the run reached ``name``, and the swarm's CPU so far. "events": the virtual clock
        holds every initial plan (the start, n broadcasts and plans and no event, is over)."""
        self.marks[name] = (self.clock.monotonic(), None if self.cpu_probe is None else self.cpu_probe())

    def steps_over(self) -> None:
        """The driver has no event left before the horizon (rule 3)."""
        self.mark("stop")
        self._advance_phase(Phase.SUMMARIES)
        self._publish_control("stop")
        self._maybe_finish()

    def _publish_control(self, kind: str, **fields: Unpack[run_spec.StartFields]) -> None:
        msg = ControlMsg(kind=kind, t_end=self.t_end, wall=self.clock.wall(), **fields)  # type: ignore[arg-type]
        self.bus.publish(self.keys.control, encode(msg))
        self.control += 1

    def _maybe_finish(self) -> None:
        if self.phase == Phase.SUMMARIES and len(self._summaries) == self.topology.n:
            self._advance_phase(Phase.REPORT)
        if self.phase == Phase.REPORT and (self.recorder_report is not None or not self.expect_recorder):
            if self.recorder_report is not None:
                sent = {a: m.broadcasts for a, m in self._summaries.items()}
                cross_check(self.recorder_report, sent, self.topology.agents)
            self._advance_phase(Phase.DONE)
            self._publish_control("done")
            self._finished.set()

    def _on_token(self, key: str, alive: bool) -> None:
        parts = self.keys.parse(key)
        if parts is None or parts.kind != "alive":
            return
        ident = parts.agent or ""
        if parts.role == "agent" and ident in self.index:
            if alive:
                self._alive.add(ident)
                self.claims.joined(ident)
                self._maybe_start()
            elif ident not in self._summaries:
                pid = self.pids.get(ident)
                who = f"agent '{ident}'" + (f" (pid {pid})" if pid else "")
                known = self.describe_absence(ident)
                if known is not None:
                    raise RunFailed(f"{who} stopped responding before its summary: {known}")
                raise RunFailed(
                    f"{who} left the run before its summary (liveliness lost: its process ended, "
                    f"or it was silent for the zenoh lease of {LEASE_S:g} s)"
                )
        elif parts.role == "recorder":
            self._recorder_alive = alive
            if alive:
                self._maybe_start()
            elif self.expect_recorder and self.recorder_report is None:
                # its error report (a full disk) may still be on its way: the watchdog waits for it
                self._recorder_gone_at = self.clock.monotonic()

    def _on_recorder_report(self, key: str, payload: bytes) -> None:
        try:
            report = decode(ReportMsg, payload)
        except BadMessage:
            return  # a broken report: not the recorder's verdict
        if report.error is None and self.phase not in (Phase.SUMMARIES, Phase.REPORT):
            return  # a verdict before the stop is forged: the recorder waits for it
        if report.error is not None:
            raise RunFailed(f"the recorder failed: {report.error}")
        self.recorder_report = cast("Verdict", report.model_dump())
        self._maybe_finish()

    def _come(self, t: float) -> bool:
        """Whether sim time ``t`` has come on the real-time clock (by this host's wall clock)."""
        return self.driver.clock_name == "realtime" and come(t, t0=self._t0, speed=self._speed,
                                                             wall=self.clock.wall())  # fmt: skip

    def _on_summary(self, key: str, payload: bytes) -> None:
        parts = self.keys.parse(key)
        if parts is None or parts.agent not in self.index:
            return
        agent = parts.agent
        try:
            summary = decode(SummaryMsg, payload)
        except BadMessage:
            self.refused_summaries += 1
            return
        crash_at = self._crash_at.get(agent)
        realtime = self.driver.clock_name == "realtime"
        # On the virtual clock a crash is due once granted: the driver's on_crash_report says.
        due = crash_at is not None and (self._come(crash_at) or not realtime)
        stopped = self.phase in (Phase.SUMMARIES, Phase.REPORT, Phase.DONE) or self._come(self.t_end)
        why = refuse_summary(
            summary, dimension=self.topology.dimension, t_end=self.t_end, taken=agent in self._summaries,
            stopped=stopped, crash_at=crash_at, crash_due=due,
        )  # fmt: skip
        if why is not None:
            self.refused_summaries += 1
            return
        self._summaries[agent] = summary
        if summary.crashed is not None:
            self.crashed[agent] = summary.crashed
            if not self.driver.on_crash_report(self.index[agent]):
                del self._summaries[agent], self.crashed[agent]  # no crash of it was due
                self.refused_summaries += 1
            return
        self._maybe_finish()

