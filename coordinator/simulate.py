"""The in-process swarm on the exact clock: every agent in one process, each behind its own
receiver-side fault layer, driven by the sequencer shared with the virtual clock."""

from __future__ import annotations

import gc
import math
from dataclasses import dataclass, field

import numpy as np

from etswarm.agents.config import agent_configs
from etswarm.agents.core import AgentCore, Broadcast, TracePoint
from etswarm.agents.report import AgentReport
from etswarm.agents.runtime import AgentRuntime, CopyOutcome
from etswarm.bus.plan import Cause, EventKind, Tag
from etswarm.coordinator.sequencer import MAX_EVENTS, Event, EventBudgetExceeded, Sequencer
from etswarm.coordinator.summary import LinkRow
from etswarm.coordinator.zeno import zeno_budget
from etswarm.faults.inbox import Fates
from etswarm.topology.model import FloatArray, Topology

_CRASH, _DELIVER = EventKind.CRASH, EventKind.DELIVER  # read once, not per event


@dataclass
class SimulationResult:
    """The outcome of a run: the broadcast log in order, each agent's report, optional traces.

    ``traces[i]`` is agent i's list of ``(t, x, u_hat)`` at every input change (when traced).
    ``delayed_applied`` lists every copy a receiver applied after a delay, as ``(t_apply,
    receiver, sender, seq)``; ``stale`` the delayed copies discarded as stale, the same way.
    """

    topology: Topology
    x0: FloatArray
    t_end: float
    broadcasts: list[Broadcast]
    reports: list[AgentReport]
    traces: list[list[TracePoint]] = field(default_factory=list)
    links: list[LinkRow] = field(default_factory=list)
    delayed_applied: list[tuple[float, str, str, int]] = field(default_factory=list)
    stale: list[tuple[float, str, str, int]] = field(default_factory=list)
    rounds: list[int] = field(default_factory=list)  # batched: the events of each round


def links_table(
    topology: Topology, runtimes: list[AgentRuntime], reports: list[AgentReport]
) -> list[LinkRow]:
    """One row per directed link, docs/design.md: {from, to, sent, delivered, dropped, delayed, stale}."""
    return link_rows(
        topology,
        {r.agent: r.broadcasts for r in reports},
        {rt.agent: rt.link_counts() for rt in runtimes},
    )


def link_rows(
    topology: Topology, sent: dict[str, int], counts: dict[str, dict[str, dict[str, int]]]
) -> list[LinkRow]:
    """The links table from each sender's broadcast count and each receiver's link counts."""
    out: list[LinkRow] = []
    none: dict[str, int] = {}
    for e in topology.edges:
        for frm, to in ((e.i, e.j), (e.j, e.i)):
            a, b = topology.agents[frm], topology.agents[to]
            c = counts.get(b, {}).get(a, none)
            row: LinkRow = {
                "from": a, "to": b, "sent": sent.get(a, 0), "delivered": int(c.get("delivered", 0)),
                "dropped": int(c.get("dropped", 0)), "delayed": int(c.get("delayed", 0)),
                "stale": int(c.get("stale", 0)),
            }  # fmt: skip
            out.append(row)
    return out


def simulate(
    topology: Topology,
    x0: FloatArray,
    t_end: float | None = None,
    *,
    trace: bool = False,
    faults: Fates | None = None,
    crashes: tuple[tuple[str, float], ...] = (),
    max_silence: float | None = None,
    max_events: int = MAX_EVENTS,
    batched: bool = False,
) -> SimulationResult:
    """Run the whole swarm on the exact clock (docs/design.md).

    Parameters
    ----------
    x0 : ndarray, shape (n, d)
        Initial states, rows in agent order.
    t_end : float, optional
        Horizon; defaults to the topology's.
    trace : bool
        Keep each agent's ``(t, x, u_hat)`` at every input change (for the figures).
    faults : FaultPlan, optional
        The fate of every copy at its receiver (:class:`etswarm.faults.plan.FaultPlan`).
    crashes : tuple of (agent, t)
        Agents killed at sim time t.
    max_silence : float, optional
        Keepalive: an agent also broadcasts when it has not for this long.
    max_events : int
        The event budget: past it :class:`etswarm.coordinator.zeno.ZenoBudget` (an
        ``EventBudgetExceeded``) names the law, the busiest agent and where its inter-event
        times collapsed.
    batched : bool
        Step in the virtual clock's rounds (every final event at once, by the agents' bounds:
        :meth:`etswarm.coordinator.sequencer.Sequencer.next_events`) instead of one event at a
        time: the same result bit for bit, and ``rounds`` says how many events each round had.
    """
    horizon = topology.horizon if t_end is None else float(t_end)
    # The run makes no reference cycles (refcounting frees all it drops), and with a thousand
    # cores alive every full collection walks all their objects: 7% of a run at n = 1000.
    collecting = gc.isenabled()
    gc.disable()
    try:
        return _run(topology, x0, horizon, trace, faults, crashes, max_silence, max_events, batched)
    finally:
        if collecting:
            gc.enable()


def _run(
    topology: Topology,
    x0: FloatArray,
    horizon: float,
    trace: bool,
    faults: Fates | None,
    crashes: tuple[tuple[str, float], ...],
    max_silence: float | None,
    max_events: int,
    batched: bool,
) -> SimulationResult:
    n = topology.n
    index = {a: i for i, a in enumerate(topology.agents)}
    cores = [
        AgentCore(config, max_silence=max_silence, trace=trace)
        for config in agent_configs(topology, horizon)
    ]
    runtimes = [AgentRuntime(core, index, faults) for core in cores]
    nbrs = [tuple(j for j, _ in topology.neighbours(i)) for i in range(n)]
    log: list[Broadcast] = []
    reports: list[AgentReport | None] = [None] * n
    result = SimulationResult(topology, np.asarray(x0, dtype=np.float64), horizon, log, [])
    sequencer = Sequencer(nbrs, horizon, [(t, index[a]) for a, t in crashes], max_events)

    for i, rt in enumerate(runtimes):
        log.append(rt.core.start(x0[i]))
    for b in list(log):  # the initial broadcasts are set-up: never faulted
        for j in nbrs[index[b.agent]]:
            runtimes[j].on_copy(0.0, b.agent, b.seq, b.t, b.x_hat)
    for i, rt in enumerate(runtimes):
        rt.core.begin()
        sequencer.answer(i, sequencer.awaiting[i], rt.plan(), rt.bound() if batched else -math.inf)
    try:
        if batched:
            while events := sequencer.next_events():
                result.rounds.append(len(events))
                for each in events:  # each touches agents no other of the round touches
                    _step(each, sequencer, runtimes, nbrs, faults, result, reports, True)
        else:
            while (ev := sequencer.next_event()) is not None:
                _step(ev, sequencer, runtimes, nbrs, faults, result, reports, False)
    except EventBudgetExceeded:
        times = [core.trigger_times for core in cores]
        raise zeno_budget(
            topology.law.text(), max_events, horizon, sequencer.t_over, topology.agents, times
        ) from None
    for i, rt in enumerate(runtimes):
        if reports[i] is None:
            reports[i] = rt.core.finish(horizon)
    result.reports = [r for r in reports if r is not None]
    result.traces = [rt.core.trace or [] for rt in runtimes] if trace else []
    result.links = links_table(topology, runtimes, result.reports)
    return result


def _step(
    ev: Event, sequencer: Sequencer, runtimes: list[AgentRuntime], nbrs: list[tuple[int, ...]],
    faults: Fates | None, result: SimulationResult, reports: list[AgentReport | None], bounds: bool,
) -> None:  # fmt: skip
    """Event ``ev`` done, and its answers given to the sequencer (with the agents' bounds)."""
    i = ev.agent
    rt = runtimes[i]
    if ev.kind == _CRASH:
        reports[i] = rt.crash(ev.t)
        sequencer.answer(i, Tag(Cause.CRASH, i, 0), None)
        return
    awaiting = sequencer.awaiting
    tag = awaiting[i]
    if ev.kind == _DELIVER:
        copy, outcome = rt.deliver()
        row = (copy.t_apply, rt.agent, copy.sender, copy.seq)
        (result.stale if outcome == CopyOutcome.STALE else result.delayed_applied).append(row)
        sequencer.answer(i, tag, rt.plan(), rt.bound() if bounds else -math.inf)
        return
    b = rt.fire(ev.t)
    result.broadcasts.append(b)
    answering = [i]
    for j in nbrs[i]:
        if awaiting.get(j) != tag:
            continue  # crashed
        answering.append(j)
        if faults is None:  # every copy applied at once: straight to the core
            runtimes[j].core.receive(b.t, b.agent, b.seq, b.x_hat)
        else:
            runtimes[j].on_copy(b.t, b.agent, b.seq, b.t, b.x_hat)
    for j in answering:
        sequencer.answer(j, tag, runtimes[j].plan(), runtimes[j].bound() if bounds else -math.inf)
