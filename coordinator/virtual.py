"""The virtual clock over a bus: the coordinator as time authority (DESIGN section 4).

Rules:

1. Serve ``config/<id>`` (each agent's row and x0; an unknown id gets an error reply naming
   the topology) and ``run`` (the topology document and run parameters, for the recorder).
2. Wait until every agent's token (and the recorder's, when one is expected) is present,
   then publish ``control`` start.
3. Wait for every agent's initial plan. Then, as long as the sequencer has an event at or
   before the horizon: grant it on ``clock`` and wait for the fresh plans of the fired agent
   and its neighbours, each tagged with the granted (agent, seq). Plans with another tag
   are stale and ignored; an undecodable one is counted.
4. Then publish ``control`` stop, collect every agent's summary (and the recorder's report),
   and publish ``control`` done: only then may agents and recorder close their sessions.
5. An agent's token vanishing before its summary, or any wait running past its timeout,
   ends the run with :class:`RunFailed` naming the agent: nothing waits forever.
"""

from __future__ import annotations

import queue
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from agents.config import agent_config
from agents.core import AgentReport
from bus.keys import RunKeys
from bus.messages import BadMessage, ControlMsg, GrantMsg, PlanMsg, SummaryMsg, decode, encode, encode_obj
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


Progress = Callable[[float, int], None]


class VirtualCoordinator:
    """Drives one run on the virtual clock (rules at the top of this module)."""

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
        self.inbox: queue.Queue[tuple[str, str, Any]] = queue.Queue()
        self._index = {a: i for i, a in enumerate(topology.agents)}
        self._alive: set[str] = set()
        self._recorder_alive = False
        self._summaries: dict[str, SummaryMsg] = {}
        self.recorder_report: dict[str, Any] | None = None
        self.plans = 0
        self.bad_plans = 0
        self.control = 0
        self.pids: dict[str, int] = {}
        self.watch: Callable[[], None] | None = None  # called while waiting (process checks)

    # -- set-up --------------------------------------------------------------------------
    def serve(self) -> None:
        """Declare the queryables and subscriptions; call before any agent starts."""
        keys = self.keys
        self.bus.serve(f"{keys.root}/config/*", self._config_reply)
        self.bus.serve(keys.run, lambda _k: (True, encode_obj(self.run_document)))
        put = self.inbox.put
        self.bus.subscribe(f"{keys.root}/agent/*/plan", lambda k, p: put(("plan", k, p)))
        self.bus.subscribe(f"{keys.root}/agent/*/summary", lambda k, p: put(("summary", k, p)))
        self.bus.subscribe(keys.recorder_report, lambda k, p: put(("recorder", k, p)))
        self.bus.watch_tokens(f"{keys.root}/alive/*/*", lambda k, alive: put(("token", k, alive)))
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

    # -- the run -------------------------------------------------------------------------
    def run(self) -> CoordinatorOutcome:
        keys, topo = self.keys, self.topology
        started = time.monotonic()
        self._wait_for(
            lambda: len(self._alive) == topo.n and (self._recorder_alive or not self.expect_recorder),
            self.join_timeout,
            lambda: (
                "agents did not join within "
                f"{self.join_timeout:g} s (joined: {len(self._alive)}/{topo.n}"
                + ("" if self._recorder_alive or not self.expect_recorder else ", recorder missing")
                + ")"
            ),
        )
        nbrs = [tuple(j for j, _ in topo.neighbours(i)) for i in range(topo.n)]
        sequencer = Sequencer(nbrs, self.t_end)
        self._publish_control("start")
        seq = [1] * topo.n
        due: dict[int, tuple[str | None, int]] = {i: (None, 0) for i in range(topo.n)}
        broadcasts = topo.n
        step_walls: list[float] = []
        self._collect_plans(sequencer, due, "the initial plans")
        while (grant := sequencer.next_grant()) is not None:
            t, i = grant
            t0 = time.perf_counter()
            seq[i] += 1
            agent = topo.agents[i]
            msg = GrantMsg(step=sequencer.grants, agent=agent, t=t, seq=seq[i], wall=self.wall())
            self.bus.publish(keys.clock, encode(msg))
            due = {j: (agent, seq[i]) for j in sequencer.replanners(i)}
            self._collect_plans(sequencer, due, f"step {sequencer.grants} (agent {agent} at t = {t!r})")
            step_walls.append(time.perf_counter() - t0)
            broadcasts += 1
            if self.progress is not None:
                self.progress(t, broadcasts)
        self._publish_control("stop")
        self._wait_for(
            lambda: len(self._summaries) == topo.n,
            self.step_timeout,
            lambda: (
                "no summary within "
                f"{self.step_timeout:g} s from agent(s) "
                + ", ".join(a for a in topo.agents if a not in self._summaries)
            ),
        )
        if self.expect_recorder:
            self._wait_for(
                lambda: self.recorder_report is not None,
                self.step_timeout,
                lambda: f"the recorder sent no verification within {self.step_timeout:g} s",
                recorder_may_leave=True,
            )
        self._publish_control("done")
        reports = [self._report(a) for a in topo.agents]
        return CoordinatorOutcome(
            reports=reports,
            summaries=dict(self._summaries),
            grants=sequencer.grants,
            plans=self.plans,
            control=self.control,
            bad_plans=self.bad_plans,
            wall_seconds=time.monotonic() - started,
            recorder_report=self.recorder_report,
            step_walls=step_walls,
        )

    def _publish_control(self, kind: str) -> None:
        msg = ControlMsg(kind=kind, t_end=self.t_end, wall=self.wall())  # type: ignore[arg-type]
        self.bus.publish(self.keys.control, encode(msg))
        self.control += 1

    def _collect_plans(self, sequencer: Sequencer, due: dict[int, tuple[str | None, int]], what: str) -> None:
        agents = self.topology.agents

        def on_plan(agent: str, plan: PlanMsg) -> None:
            i = self._index.get(agent)
            if i is None or due.get(i) != (plan.cause_agent, plan.cause_seq):
                return  # stale or foreign: not the answer to this step
            del due[i]
            sequencer.plan(i, float("inf") if plan.t_next is None else plan.t_next)

        self._wait_for(
            lambda: not due,
            self.step_timeout,
            lambda: (
                f"no plan within {self.step_timeout:g} s for {what} from agent(s) "
                + ", ".join(agents[i] for i in sorted(due))
            ),
            on_plan=on_plan,
        )

    def _wait_for(
        self,
        done: Callable[[], bool],
        timeout: float,
        message: Callable[[], str],
        *,
        on_plan: Callable[[str, PlanMsg], None] | None = None,
        recorder_may_leave: bool = False,
    ) -> None:
        deadline = time.monotonic() + timeout
        while not done():
            left = deadline - time.monotonic()
            if left <= 0:
                raise RunFailed(message())
            try:
                kind, key, payload = self.inbox.get(timeout=min(left, 0.25))
            except queue.Empty:
                if self.watch is not None:
                    self.watch()
                continue
            self._handle(kind, key, payload, on_plan, recorder_may_leave)

    def _handle(
        self,
        kind: str,
        key: str,
        payload: Any,
        on_plan: Callable[[str, PlanMsg], None] | None,
        recorder_may_leave: bool,
    ) -> None:
        keys = self.keys
        if kind == "token":
            where = keys.alive_of(key)
            if where is None:
                return
            role, ident = where
            if role == "agent" and ident in self._index:
                if payload:
                    self._alive.add(ident)
                elif ident not in self._summaries:
                    pid = self.pids.get(ident)
                    who = f"agent '{ident}'" + (f" (pid {pid})" if pid else "")
                    raise RunFailed(f"{who} left the run before its summary (liveliness lost)")
            elif role == "recorder":
                self._recorder_alive = bool(payload)
                if not payload and self.recorder_report is None and not recorder_may_leave:
                    raise RunFailed("the recorder left the run (liveliness lost)")
            return
        if kind == "recorder":
            try:
                from bus.messages import decode_obj

                report = decode_obj(payload)
            except BadMessage:
                return
            if isinstance(report, dict):
                self.recorder_report = report
            return
        where = keys.agent_of(key)
        if where is None:
            return
        agent = where[0]
        if kind == "plan":
            self.plans += 1
            try:
                plan = decode(PlanMsg, payload)
            except BadMessage:
                self.bad_plans += 1
                return
            if on_plan is not None:
                on_plan(agent, plan)
        elif kind == "summary" and agent in self._index:
            try:
                self._summaries[agent] = decode(SummaryMsg, payload)
            except BadMessage:
                return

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
