"""The virtual clock over a bus: the coordinator as time authority (docs/design.md).

The clock driver of :class:`etswarm.coordinator.lifecycle.RunCoordinator`. Rules:

1. After the start, wait for every agent's initial plan.
2. Then, as long as the sequencer has an event at or before the horizon: grant it on
   ``clock/<agent>`` (fire, deliver or crash) and wait for the answers the sequencer says
   the event awaits (:mod:`etswarm.coordinator.sequencer`, rule 3). A plan with another tag is
   stale or foreign and ignored; an undecodable one is counted.
3. A crash step awaits the crashed agent's summary; the coordinator then tells it ``kill``
   and goes on without it.
4. No event left: the lifecycle stops the run.
"""

from __future__ import annotations

import time
from typing import Unpack

from etswarm.bus.answers import decode_answer
from etswarm.bus.plan import Cause, EventKind, Tag
from etswarm.bus.transport import Bus
from etswarm.bus.wire import BadMessage, decode_plan, encode_grant
from etswarm.coordinator.lifecycle import Phase, RunCoordinator
from etswarm.coordinator.request import RunRequest
from etswarm.coordinator.sequencer import MAX_EVENTS, Event, EventBudgetExceeded, Sequencer
from etswarm.coordinator.spec import CoordinatorOptions, RunFailed, StartFields, crashes_of
from etswarm.coordinator.zeno import ZenoBudget
from etswarm.topology.model import Topology

_KINDS = {EventKind.FIRE: "fire", EventKind.DELIVER: "deliver", EventKind.CRASH: "crash"}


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

    def start_fields(self) -> StartFields:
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
        if not self.sequencer.answer(agent, Tag(Cause.CRASH, agent, 0), None):
            return False
        self._grant_msg(agent, "kill", self._event.t if self._event else 0.0, 0, None)
        self.kills += 1
        self._next_step()
        return True

    def _on_plan(self, key: str, payload: bytes) -> None:
        run = self.run
        parts = run.keys.parse(key)
        if parts is None or parts.agent not in self.index or run.phase != Phase.STEPS:
            return
        self.plans += 1
        try:
            answer = decode_answer(decode_plan(payload), self.index)
        except BadMessage:
            return  # counted as a plan; the recorder counts it as rejected
        if answer is None or not self.sequencer.answer(self.index[parts.agent], *answer):
            return  # stale or foreign: not an answer due
        run.progressed()
        if not self.sequencer.awaiting:
            self._next_step()

    def _next_step(self) -> None:
        """Grant the next event, or end the steps when there is none (rule 2, 4)."""
        run = self.run
        seqr = self.sequencer
        if self._event is not None:
            self.step_walls.append(time.perf_counter() - self._step_started)
            if run.progress is not None:
                run.progress(self._event.t, self.topology.n + seqr.grants)
        elif "events" not in run.marks:
            run.mark("events")  # every initial plan is in: the start is over
        try:
            ev = seqr.next_event()
        except EventBudgetExceeded:
            raise RunFailed(str(self._over_budget())) from None
        if ev is None:
            run.steps_over()
            return
        self._event = ev
        self._step_started = time.perf_counter()
        run.progressed()
        sender = None if ev.sender < 0 else self.topology.agents[ev.sender]
        self._grant_msg(ev.agent, _KINDS[ev.kind], ev.t, ev.seq, sender)

    def _over_budget(self) -> ZenoBudget:
        """The budget's end as :mod:`etswarm.coordinator.zeno` says it: the law, the agent with the
        most broadcasts (its trigger times are in the agents, not here), the time reached."""
        seqr = self.sequencer
        counts = seqr.broadcasts()
        busiest = max(range(len(counts)), key=lambda i: counts[i])
        law, agent = self.topology.law.text(), self.topology.agents[busiest]
        return ZenoBudget(law, seqr.max_events, seqr.t_end, seqr.t_over, agent, counts[busiest], None, None)

    def _grant_msg(self, agent: int, kind: str, t: float, seq: int, sender: str | None) -> None:
        name = self.topology.agents[agent]
        payload = encode_grant(self.sequencer.events, name, kind, t, seq, sender, self.run.clock.wall())
        self.run.bus.publish(self._clock_keys[agent], payload)


def VirtualCoordinator(
    bus: Bus, spec: RunRequest, *, max_events: int = MAX_EVENTS, **options: Unpack[CoordinatorOptions]
) -> RunCoordinator:
    """The coordinator of a virtual-clock run: the lifecycle with a :class:`VirtualClock`;
    the fault plan's crashes are the sequencer's. ``options``: :class:`RunCoordinator`'s."""
    driver = VirtualClock(spec.topology, spec.t_end, crashes_of(spec.faults), max_events)
    return RunCoordinator(bus, spec, driver, **options)
