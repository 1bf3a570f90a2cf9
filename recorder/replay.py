"""Rebuild every agent's trajectory from the broadcasts alone (for `etswarm report`).

Each broadcast fixes x_hat; between them every agent flows with the law. Replaying the
recorded broadcasts through the same agent cores recovers the traces exactly, and checks the
recording against the law: every replayed broadcast must equal the recorded one.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

from agents.config import agent_config
from agents.core import AgentCore, AgentReport, TracePoint
from topology.model import Topology


@dataclass
class Replay:
    reports: list[AgentReport]
    traces: list[list[TracePoint]]
    mismatches: int


def replay(topology: Topology, states: Sequence[tuple[str, dict[str, Any]]], t_end: float) -> Replay:
    """Replay ``(agent, state message)`` pairs in file order; initial broadcasts are seq 1."""
    index = {a: i for i, a in enumerate(topology.agents)}
    cores = [AgentCore(agent_config(topology, i, t_end), trace=[]) for i in range(topology.n)]
    nbrs = [[j for j, _ in topology.neighbours(i)] for i in range(topology.n)]
    ordered = sorted(
        ((m["t"], k, a, m) for k, (a, m) in enumerate(states) if a in index), key=lambda r: (r[0], r[1])
    )
    initial = {a: m for _, _, a, m in ordered if m["seq"] == 1}
    for a in topology.agents:
        if a not in initial:
            raise ValueError(f"the recording has no initial broadcast of agent {a}")
    for a in topology.agents:
        cores[index[a]].start(initial[a]["x_hat"])
    for a in topology.agents:
        for j in nbrs[index[a]]:
            cores[j].receive(0.0, a, 1, initial[a]["x_hat"])
    for core in cores:
        core.begin()
    mismatches = 0
    for t, _, a, m in ordered:
        if m["seq"] == 1:
            continue
        i = index[a]
        b = cores[i].fire(t)
        if list(b.x_hat) != m["x_hat"] or b.seq != m["seq"]:
            mismatches += 1
        for j in nbrs[i]:
            cores[j].receive(t, a, m["seq"], m["x_hat"])
    reports = [core.finish(max(t_end, core.t_ref)) for core in cores]
    return Replay(reports, [core.trace or [] for core in cores], mismatches)
