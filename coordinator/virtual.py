"""The virtual clock over a bus: the coordinator as time authority (DESIGN sections 4 and 7).

The clock driver of :class:`coordinator.lifecycle.RunCoordinator`. Rules:

1. After the start, wait for every agent's initial plan.
2. Then, as long as the sequencer has an event at or before the horizon: grant it on
   ``clock/<agent>`` (fire, deliver or crash) and wait for the answers the sequencer says
   the event awaits (:mod:`coordinator.sequencer`, rule 3). A plan with another tag is
   stale or foreign and ignored; an undecodable one is counted.
3. A crash step awaits the crashed agent's summary; the coordinator then tells it ``kill``
   and goes on without it.
4. No event left: the lifecycle stops the run.
"""

from __future__ import annotations

import time
from typing import Any

from bus.messages import BadMessage, PlanMsg, decode, encode_grant
from coordinator.lifecycle import RunCoordinator, RunFailed, crashes_of
from coordinator.sequencer import (
    CRASH,
    DELIVER,
    FIRE,
    MAX_EVENTS,
    START,
    STATE,
    Event,
    EventBudgetExceeded,
    Plan,
    Sequencer,
    Tag,
)  # fmt: skip
from topology.model import FloatArray, Topology

_CAUSES = {"start": START, "state": STATE, "deliver": DELIVER}
_KINDS = {FIRE: "fire", DELIVER: "deliver", CRASH: "crash"}


class VirtualClock:
    """Grants events and collects the answers (rules at the top of this module)."""

    clock_name = "virtual"
    speed = 1.0

    def __init__(
        self, topology: Topology, t_end: float, crashes: tuple[tuple[str, float], ...] = (),
        max_events: int = MAX_EVENTS,
    ) -> None:  # fmt: skip
        self.topology = topology
        self.index = {a: i for i, a in enumerate(topology.agents)}
        nbrs = [tuple(j for j, _ in topology.neighbours(i)) for i in range(topology.n)]
        self.sequencer = Sequencer(nbrs, t_end, [(t, self.index[a]) for a, t in crashes], max_events)
        self.plans = 0
        self.bad_plans = 0
        self.kills = 0
        self.step_walls: list[float] = []
        self._event: Event | None = None
        self._step_started = 0.0

    @property
    def grants(self) -> int:
        """Messages on the clock keys: events granted (firings, deliveries, crashes), kills."""
        return self.sequencer.events + self.kills

    def attach(self, run: RunCoordinator) -> None:
        self.run = run
        self._clock_keys = [run.keys.clock(a) for a in self.topology.agents]
        run.bus.subscribe(f"{run.keys.root}/agent/*/plan", run.guarded(self._on_plan))

    def start_fields(self) -> dict[str, Any]:
        return {}

    def begin(self) -> None:
        """Rule 1: the initial plans are due (the sequencer awaits them from the start)."""

    def tick(self) -> None:
        """Progress is the answers' (rule 2): nothing to do on the watchdog's beat."""

    def stalled(self, limit: float) -> str:
        agents = self.topology.agents
        due = ", ".join(agents[i] for i in sorted(self.sequencer.awaiting))
        ev = self._event
        what = "the initial plans" if ev is None else (
            f"step {self.sequencer.events} ({_KINDS[ev.kind]} of agent {agents[ev.agent]} at t = {ev.t!r})"
        )  # fmt: skip
        return f"no answer within {limit:g} s for {what} from agent(s) {due}"

    def on_crash_report(self, agent: int) -> bool:
        """Rule 3."""
        if not self.sequencer.answer(agent, (CRASH, agent, 0), None):
            return False
        self._grant_msg(agent, "kill", self._event.t if self._event else 0.0, 0, None)
        self.kills += 1
        self._next_step()
        return True

    def _on_plan(self, key: str, payload: bytes) -> None:
        run = self.run
        parts = run.keys.parse(key)
        if parts is None or parts.agent not in self.index or run.phase != "steps":
            return
        self.plans += 1
        try:
            msg = decode(PlanMsg, payload)
        except BadMessage:
            self.bad_plans += 1
            return
        tag, plan = self._read_plan(msg)
        if tag is None or not self.sequencer.answer(self.index[parts.agent], tag, plan):
            return  # stale or foreign: not an answer due
        run.progressed()
        if not self.sequencer.awaiting:
            self._next_step()

    def _read_plan(self, msg: PlanMsg) -> tuple[Tag | None, Plan | None]:
        index = self.index
        who = -1 if msg.cause_agent is None else index.get(msg.cause_agent)
        if who is None:
            return None, None
        tag = (_CAUSES[msg.cause], who, msg.cause_seq)
        if msg.t_next is None:
            return tag, None
        if msg.next_kind == "deliver":
            sender = index.get(msg.next_sender or "")
            if sender is None:
                return None, None
            return tag, (msg.t_next, DELIVER, sender, msg.next_seq)
        return tag, (msg.t_next, FIRE, -1, 0)

    def _next_step(self) -> None:
        """Grant the next event, or end the steps when there is none (rule 2, 4)."""
        run = self.run
        seqr = self.sequencer
        if self._event is not None:
            self.step_walls.append(time.perf_counter() - self._step_started)
            if run.progress is not None:
                run.progress(self._event.t, self.topology.n + seqr.grants)
        try:
            ev = seqr.next_event()
        except EventBudgetExceeded as exc:
            raise RunFailed(str(exc)) from None
        if ev is None:
            run.steps_over()
            return
        self._event = ev
        self._step_started = time.perf_counter()
        run.progressed()
        sender = None if ev.sender < 0 else self.topology.agents[ev.sender]
        self._grant_msg(ev.agent, _KINDS[ev.kind], ev.t, ev.seq, sender)

    def _grant_msg(self, agent: int, kind: str, t: float, seq: int, sender: str | None) -> None:
        name = self.topology.agents[agent]
        payload = encode_grant(self.sequencer.events, name, kind, t, seq, sender, self.run.clock.wall())
        self.run.bus.publish(self._clock_keys[agent], payload)


def VirtualCoordinator(
    bus: Any,
    run_id: str,
    topology: Topology,
    x0: FloatArray,
    t_end: float,
    *,
    faults: Any = None,
    max_silence: float | None = None,
    max_events: int = MAX_EVENTS,
    **options: Any,
) -> RunCoordinator:
    """The coordinator of a virtual-clock run: the lifecycle with a :class:`VirtualClock`.

    ``faults`` is a :class:`bus.faults.FaultPlan` (or None); its crashes are the sequencer's.
    """
    driver = VirtualClock(topology, t_end, crashes_of(faults), max_events)
    return RunCoordinator(
        bus, run_id, topology, x0, t_end, driver, faults=faults, max_silence=max_silence, **options
    )
