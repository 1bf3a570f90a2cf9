"""The in-process swarm on the exact clock: every agent core in one process, an in-memory bus."""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from agents.config import agent_config
from agents.core import AgentCore, AgentReport, Broadcast, TracePoint
from coordinator.sequencer import Sequencer
from topology.model import FloatArray, Topology


@dataclass
class SimulationResult:
    """The outcome of a run: the broadcast log in order, each agent's report, optional traces.

    ``traces[i]`` is agent i's list of ``(t, x, u_hat)`` at every input change (when traced).
    """

    topology: Topology
    x0: FloatArray
    t_end: float
    broadcasts: list[Broadcast]
    reports: list[AgentReport]
    traces: list[list[TracePoint]] = field(default_factory=list)


def initial_states(topology: Topology, seed: int) -> FloatArray:
    """``default_rng(seed).uniform(-1, 1, size=(n, d))``, rows in the file's agent order."""
    return np.random.default_rng(seed).uniform(-1.0, 1.0, size=(topology.n, topology.dimension))


def simulate(
    topology: Topology, x0: FloatArray, t_end: float | None = None, *, trace: bool = False
) -> SimulationResult:
    """Run the whole swarm on the exact clock (DESIGN section 4).

    Parameters
    ----------
    x0 : ndarray, shape (n, d)
        Initial states, rows in agent order.
    t_end : float, optional
        Horizon; defaults to the topology's.
    trace : bool
        Keep each agent's ``(t, x, u_hat)`` at every input change (for the figures).
    """
    horizon = topology.horizon if t_end is None else float(t_end)
    n = topology.n
    cores = [AgentCore(agent_config(topology, i, horizon), trace=[] if trace else None) for i in range(n)]
    nbrs = [tuple(j for j, _ in topology.neighbours(i)) for i in range(n)]
    index = {a: i for i, a in enumerate(topology.agents)}
    log: list[Broadcast] = []

    def deliver(b: Broadcast, sender: int) -> None:
        for j in nbrs[sender]:
            cores[j].receive(b.t, b.agent, b.seq, b.x_hat)

    for i, core in enumerate(cores):
        b = core.start(x0[i])
        log.append(b)
    for b in list(log):
        deliver(b, index[b.agent])
    sequencer = Sequencer(nbrs, horizon)
    for i, core in enumerate(cores):
        core.begin()
        sequencer.plan(i, core.next_event_time)
    while (grant := sequencer.next_grant()) is not None:
        t, i = grant
        b = cores[i].fire(t)
        log.append(b)
        deliver(b, i)
        for j in sequencer.replanners(i):
            sequencer.plan(j, cores[j].next_event_time)
    reports = [core.finish(horizon) for core in cores]
    traces = [core.trace or [] for core in cores] if trace else []
    return SimulationResult(topology, np.asarray(x0, dtype=np.float64), horizon, log, reports, traces)
