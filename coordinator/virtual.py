"""The virtual clock over a bus: the coordinator as time authority (docs/design.md).

The clock driver of :class:`etswarm.coordinator.lifecycle.RunCoordinator`. Rules:

1. After the start, wait for every agent's initial plan.
2. Then, as long as the sequencer has an event at or before the horizon, a round: grant every
   event final now (:meth:`etswarm.coordinator.sequencer.Sequencer.next_events`, by the bounds
   the agents' answers carry: one event when they give no lookahead), each on
   ``clock/<agent>`` (fire, deliver or crash), and wait for every answer the round awaits
   (:mod:`etswarm.coordinator.sequencer`, rule 3). A plan with another tag is stale or foreign
   and ignored; an undecodable one is counted.
3. A crash awaits the crashed agent's summary; the coordinator then tells it ``kill`` and goes
   on without it.
4. No event left: the lifecycle stops the run.
"""

from __future__ import annotations

import time
from typing import Unpack

from etswarm.bus.answers import bound_of, decode_answer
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
        self.step_walls: list[float] = []  # per event: its round's wall time over the round's events
        self.round_sizes: list[int] = []
        self._round: list[Event] = []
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
        waiting = sorted(self.sequencer.awaiting)
        due = ", ".join(agents[i] for i in waiting[:10])
        if len(waiting) > 10:
            due += f" and {len(waiting) - 10} more"
        what = "the initial plans"
        if self._round:
            ev = self._round[0]
            more = f", and {len(self._round) - 1} more events" if len(self._round) > 1 else ""
            what = (f"step {self.sequencer.events - len(self._round) + 1} ({_KINDS[ev.kind]} of agent "
                    f"{agents[ev.agent]} at t = {ev.t!r}{more})")  # fmt: skip
        return f"no answer within {limit:g} s for {what} from agent(s) {due}"

    def on_crash_report(self, agent: int) -> bool:
        """Rule 3."""
        if not self.sequencer.answer(agent, Tag(Cause.CRASH, agent, 0), None):
            return False
        t = next((ev.t for ev in self._round if ev.agent == agent and ev.kind == EventKind.CRASH), 0.0)
        self._grant_msg(agent, "kill", t, 0, None, self.sequencer.events)
        self.kills += 1
        if not self.sequencer.awaiting:  # the round's other answers may still be due
            self._next_step()
        return True

    def _on_plan(self, key: str, payload: bytes) -> None:
        run = self.run
        parts = run.keys.parse(key)
        if parts is None or parts.agent not in self.index or run.phase != Phase.STEPS:
            return
        self.plans += 1
        try:
            msg = decode_plan(payload)
        except BadMessage:
            return  # counted as a plan; the recorder counts it as rejected
        answer = decode_answer(msg, self.index)
        if answer is None or not self.sequencer.answer(self.index[parts.agent], *answer, bound_of(msg)):
            return  # stale or foreign: not an answer due
        run.progressed()
        if not self.sequencer.awaiting:
            self._next_step()

    def _next_step(self) -> None:
        """Grant the next round, or end the steps when there is none (rule 2, 4)."""
        run = self.run
        seqr = self.sequencer
        if self._round:
            size = len(self._round)
            per_event = (time.perf_counter() - self._step_started) / size
            self.step_walls.extend([per_event] * size)
            self.round_sizes.append(size)
            if run.progress is not None:
                run.progress(self._round[-1].t, self.topology.n + seqr.grants)
        elif "events" not in run.marks:
            run.mark("events")  # every initial plan is in: the start is over
        try:
            events = seqr.next_events()
        except EventBudgetExceeded:
            raise RunFailed(str(self._over_budget())) from None
        self._round = events
        if not events:
            run.steps_over()
            return
        self._step_started = time.perf_counter()
        run.progressed()
        agents = self.topology.agents
        step = seqr.events - len(events)
        for ev in events:
            step += 1
            sender = None if ev.sender < 0 else agents[ev.sender]
            self._grant_msg(ev.agent, _KINDS[ev.kind], ev.t, ev.seq, sender, step)

    def _over_budget(self) -> ZenoBudget:
        """The budget's end as :mod:`etswarm.coordinator.zeno` says it: the law, the agent with the
        most broadcasts (its trigger times are in the agents, not here), the time reached."""
        seqr = self.sequencer
        counts = seqr.broadcasts()
        busiest = max(range(len(counts)), key=lambda i: counts[i])
        law, agent = self.topology.law.text(), self.topology.agents[busiest]
        return ZenoBudget(law, seqr.max_events, seqr.t_end, seqr.t_over, agent, counts[busiest], None, None)

    def _grant_msg(self, agent: int, kind: str, t: float, seq: int, sender: str | None, step: int) -> None:
        name = self.topology.agents[agent]
        payload = encode_grant(step, name, kind, t, seq, sender, self.run.clock.wall())
        self.run.bus.publish(self._clock_keys[agent], payload)


def VirtualCoordinator(
    bus: Bus, spec: RunRequest, *, max_events: int = MAX_EVENTS, **options: Unpack[CoordinatorOptions]
) -> RunCoordinator:
    """The coordinator of a virtual-clock run: the lifecycle with a :class:`VirtualClock`;
    the fault plan's crashes are the sequencer's. ``options``: :class:`RunCoordinator`'s."""
    driver = VirtualClock(spec.topology, spec.t_end, crashes_of(spec.faults), max_events)
    return RunCoordinator(bus, spec, driver, **options)
