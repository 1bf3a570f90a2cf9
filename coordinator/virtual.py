"""The virtual clock over a bus: the coordinator as time authority (DESIGN section 4).

Rules:

1. Serve ``config/<id>`` (each agent's row and x0; an unknown id gets an error reply naming
   the topology) and ``run`` (the topology document and run parameters, for the recorder).
2. Wait until every agent's token (and the recorder's, when one is expected) is present,
   then publish ``control`` start.
3. Wait for every agent's initial plan. Then, as long as the sequencer has an event at or
   before the horizon: grant it on ``clock/<agent>`` and wait for the fresh plans of the fired agent
   and its neighbours, each tagged with the granted (agent, seq). Plans with another tag
   are stale and ignored; an undecodable one is counted.
4. Then publish ``control`` stop, collect every agent's summary (and the recorder's report),
   and publish ``control`` done: only then may agents and recorder close their sessions.
5. An agent's token vanishing before its summary, or any phase making no progress for its
   timeout, ends the run with :class:`RunFailed` naming the agent: nothing waits forever.
"""

from __future__ import annotations

import threading
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from agents.config import agent_config
from agents.core import AgentReport
from bus.keys import RunKeys
from bus.messages import (
    BadMessage,
    ControlMsg,
    GrantMsg,
    PlanMsg,
    SummaryMsg,
    decode,
    decode_obj,
    encode,
    encode_obj,
)
from bus.transport import Bus
from coordinator.sequencer import Sequencer
from topology.model import FloatArray, Topology


class RunFailed(RuntimeError):
    """The distributed run cannot go on; the message names the agent and the reason."""


@dataclass
class CoordinatorOutcome:
    """What the coordinator learned: agent summaries and the control traffic it saw."""

    reports: list[AgentReport]
    summaries: dict[str, SummaryMsg]
    grants: int
    plans: int
    control: int
    bad_plans: int
    wall_seconds: float
    recorder_report: dict[str, Any] | None = None
    step_walls: list[float] = field(default_factory=list)
    join_seconds: float = 0.0
    steps_seconds: float = 0.0
    steps_cpu_seconds: float | None = None  # CPU of every process of the swarm while stepping


Progress = Callable[[float, int], None]


class VirtualCoordinator:
    """Drives one run on the virtual clock (rules at the top of this module).

    Messages are handled where the bus delivers them, one at a time under a lock: the plan
    that completes a step issues the next grant at once, with no hand-over to another
    thread on the critical path. The calling thread is the watchdog: it waits in bounded
    steps, runs the process checks and raises RunFailed when a phase makes no progress.
    """

    def __init__(
        self,
        bus: Bus,
        run_id: str,
        topology: Topology,
        x0: FloatArray,
        t_end: float,
        *,
        run_document: dict[str, Any] | None = None,
        expect_recorder: bool = False,
        join_timeout: float = 60.0,
        step_timeout: float = 20.0,
        progress: Progress | None = None,
        wall_clock: Callable[[], float] = time.time,
    ) -> None:
        self.bus = bus
        self.keys = RunKeys(run_id)
        self.topology = topology
        self.x0 = np.asarray(x0, dtype=np.float64)
        self.t_end = t_end
        self.run_document = run_document or {}
        self.expect_recorder = expect_recorder
        self.join_timeout = join_timeout
        self.step_timeout = step_timeout
        self.progress = progress
        self.wall = wall_clock
        self.pids: dict[str, int] = {}
        self.watch: Callable[[], None] | None = None  # called while waiting (process checks)
        self.cpu_probe: Callable[[], float] | None = None  # CPU seconds of the swarm so far
        self.steps_cpu_seconds: float | None = None
        self._cpu_at_join = 0.0
        self._index = {a: i for i, a in enumerate(topology.agents)}
        nbrs = [tuple(j for j, _ in topology.neighbours(i)) for i in range(topology.n)]
        self._sequencer = Sequencer(nbrs, t_end)
        self._seq = [1] * topology.n
        self._lock = threading.Lock()
        self._finished = threading.Event()
        self._error: RunFailed | None = None
        self._phase = "join"  # join -> initial -> steps -> summaries -> report -> done
        self._progress_at = time.monotonic()
        self._due: dict[int, tuple[str | None, int]] = {}
        self._step_started = 0.0
        self._last_t = 0.0
        self._step_walls: list[float] = []
        self._what = ""
        self._alive: set[str] = set()
        self._recorder_alive = False
        self._summaries: dict[str, SummaryMsg] = {}
        self.recorder_report: dict[str, Any] | None = None
        self.plans = 0
        self.bad_plans = 0
        self.control = 0
        self.joined_at = self.stepped_at = 0.0

    # -- set-up --------------------------------------------------------------------------
    def serve(self) -> None:
        """Declare the queryables and subscriptions; call before any agent starts."""
        keys = self.keys
        self.bus.serve(f"{keys.root}/config/*", self._config_reply)
        self.bus.serve(keys.run, lambda _k: (True, encode_obj(self.run_document)))
        deliver = self._deliver
        self.bus.subscribe(f"{keys.root}/agent/*/plan", lambda k, p: deliver("plan", k, p))
        self.bus.subscribe(f"{keys.root}/agent/*/summary", lambda k, p: deliver("summary", k, p))
        self.bus.subscribe(keys.recorder_report, lambda k, p: deliver("recorder", k, p))
        self.bus.watch_tokens(f"{keys.root}/alive/*/*", lambda k, alive: deliver("token", k, alive))
        self.bus.declare_token(keys.alive("coordinator", keys.run_id))

    def _config_reply(self, key: str) -> tuple[bool, bytes]:
        agent = key.rsplit("/", 1)[-1]
        i = self._index.get(agent)
        if i is None:
            known = ", ".join(self.topology.agents[:10]) + (", ..." if self.topology.n > 10 else "")
            return False, (
                f"agent '{agent}' is not in topology '{self.topology.name}' (agents: {known})"
            ).encode()
        cfg = agent_config(self.topology, i, self.t_end)
        return True, encode_obj({"config": cfg.to_dict(), "x0": self.x0[i].tolist()})

    # -- the run (watchdog) --------------------------------------------------------------
    def run(self) -> CoordinatorOutcome:
        started = time.monotonic()
        with self._lock:
            self._progress_at = started
            self._maybe_start()
        while not self._finished.wait(0.25):
            if self.watch is not None:
                try:
                    self.watch()
                except RunFailed as exc:
                    self._fail(exc)
                    break
            with self._lock:
                limit = self.join_timeout if self._phase == "join" else self.step_timeout
                if time.monotonic() - self._progress_at > limit:
                    self._error = RunFailed(self._stalled(limit))
                    self._finished.set()
        with self._lock:
            if self._error is not None:
                raise self._error
            return CoordinatorOutcome(
                reports=[self._report(a) for a in self.topology.agents],
                summaries=dict(self._summaries),
                grants=self._sequencer.grants,
                plans=self.plans,
                control=self.control,
                bad_plans=self.bad_plans,
                wall_seconds=time.monotonic() - started,
                recorder_report=self.recorder_report,
                step_walls=list(self._step_walls),
                join_seconds=self.joined_at - started,
                steps_seconds=self.stepped_at - self.joined_at,
                steps_cpu_seconds=self.steps_cpu_seconds,
            )

    def _fail(self, exc: RunFailed) -> None:
        with self._lock:
            if self._error is None:
                self._error = exc
            self._finished.set()

    def _stalled(self, limit: float) -> str:
        topo = self.topology
        if self._phase == "join":
            missing = [a for a in topo.agents if a not in self._alive]
            shown = ", ".join(missing[:10]) + (", ..." if len(missing) > 10 else "")
            extra = "" if self._recorder_alive or not self.expect_recorder else "; the recorder is missing"
            return f"agents did not join within {limit:g} s (missing: {shown or 'none'}{extra})"
        if self._phase in ("initial", "steps"):
            due = ", ".join(topo.agents[i] for i in sorted(self._due))
            return f"no plan within {limit:g} s for {self._what} from agent(s) {due}"
        if self._phase == "summaries":
            silent = ", ".join(a for a in topo.agents if a not in self._summaries)
            return f"no summary within {limit:g} s from agent(s) {silent}"
        return f"the recorder sent no verification within {limit:g} s"

    # -- the run (state machine, under the lock) -----------------------------------------
    def _deliver(self, kind: str, key: str, payload: Any) -> None:
        with self._lock:
            if self._finished.is_set():
                return
            try:
                self._handle(kind, key, payload)
            except RunFailed as exc:
                self._error = exc
                self._finished.set()

    def _advance_phase(self, phase: str) -> None:
        self._phase = phase
        self._progress_at = time.monotonic()

    def _maybe_start(self) -> None:
        topo = self.topology
        if self._phase != "join" or len(self._alive) < topo.n:
            return
        if self.expect_recorder and not self._recorder_alive:
            return
        self.joined_at = time.monotonic()
        if self.cpu_probe is not None:
            self._cpu_at_join = self.cpu_probe()
        self._advance_phase("initial")
        self._due = {i: (None, 0) for i in range(topo.n)}
        self._what = "the initial plans"
        self._publish_control("start")

    def _next_step(self) -> None:
        """Grant the next event, or stop the run when there is none (rule 3)."""
        seqr = self._sequencer
        if self._phase == "steps":
            self._step_walls.append(time.perf_counter() - self._step_started)
            if self.progress is not None:
                self.progress(self._last_t, self.topology.n + seqr.grants)
        grant = seqr.next_grant()
        if grant is None:
            self.stepped_at = time.monotonic()
            if self.cpu_probe is not None:
                self.steps_cpu_seconds = self.cpu_probe() - self._cpu_at_join
            self._advance_phase("summaries")
            self._publish_control("stop")
            return
        t, i = grant
        self._advance_phase("steps")
        self._step_started = time.perf_counter()
        self._last_t = t
        self._seq[i] += 1
        agent = self.topology.agents[i]
        self._due = {j: (agent, self._seq[i]) for j in seqr.replanners(i)}
        self._what = f"step {seqr.grants} (agent {agent} at t = {t!r})"
        msg = GrantMsg(step=seqr.grants, agent=agent, t=t, seq=self._seq[i], wall=self.wall())
        self.bus.publish(self.keys.clock(agent), encode(msg))

    def _publish_control(self, kind: str) -> None:
        msg = ControlMsg(kind=kind, t_end=self.t_end, wall=self.wall())  # type: ignore[arg-type]
        self.bus.publish(self.keys.control, encode(msg))
        self.control += 1

    def _maybe_finish(self) -> None:
        if self._phase == "summaries" and len(self._summaries) == self.topology.n:
            self._advance_phase("report")
        if self._phase == "report" and (self.recorder_report is not None or not self.expect_recorder):
            self._advance_phase("done")
            self._publish_control("done")
            self._finished.set()

    def _handle(self, kind: str, key: str, payload: Any) -> None:
        keys = self.keys
        if kind == "token":
            where = keys.alive_of(key)
            if where is None:
                return
            role, ident = where
            if role == "agent" and ident in self._index:
                if payload:
                    self._alive.add(ident)
                    self._maybe_start()
                elif ident not in self._summaries:
                    pid = self.pids.get(ident)
                    who = f"agent '{ident}'" + (f" (pid {pid})" if pid else "")
                    raise RunFailed(f"{who} left the run before its summary (liveliness lost)")
            elif role == "recorder":
                self._recorder_alive = bool(payload)
                if payload:
                    self._maybe_start()
                elif self.expect_recorder and self.recorder_report is None:
                    raise RunFailed("the recorder left the run before its verification (liveliness lost)")
            return
        if kind == "recorder":
            try:
                report = decode_obj(payload)
            except BadMessage:
                return
            if isinstance(report, dict):
                self.recorder_report = report
                self._maybe_finish()
            return
        where = keys.agent_of(key)
        if where is None or where[0] not in self._index:
            return
        agent = where[0]
        if kind == "plan":
            self.plans += 1
            try:
                plan = decode(PlanMsg, payload)
            except BadMessage:
                self.bad_plans += 1
                return
            i = self._index[agent]
            if self._phase not in ("initial", "steps") or self._due.get(i) != (
                plan.cause_agent,
                plan.cause_seq,
            ):
                return  # stale or foreign: not the answer to this step
            del self._due[i]
            self._progress_at = time.monotonic()
            self._sequencer.plan(i, float("inf") if plan.t_next is None else plan.t_next)
            if not self._due:
                self._next_step()
        elif kind == "summary":
            try:
                self._summaries[agent] = decode(SummaryMsg, payload)
            except BadMessage:
                return
            self._maybe_finish()

    def _report(self, agent: str) -> AgentReport:
        s = self._summaries[agent]
        return AgentReport(
            agent=agent,
            broadcasts=s.broadcasts,
            trigger_times=list(s.trigger_times),
            final_state=list(s.final_state),
            psi=s.psi,
            saturated_until=s.saturated_until,
            rejected=s.rejected,
            received=s.received,
        )
