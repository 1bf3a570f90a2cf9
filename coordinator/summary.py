"""The run summary of DESIGN section 3, the same keys for every clock."""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np

from agents.core import AgentReport
from topology.model import FloatArray, Topology


def consensus_error(topology: Topology, states: FloatArray) -> float:
    """Leaderless: ``max_i ||sigma_i x_i - mean_j sigma_j x_j||``; leader-follower:
    ``max_i ||sigma_i x_i - w0||`` (w0 in the gauge of the +1 part). ``states``: (n, d)."""
    gauged = topology.sigma[:, None] * states
    target = topology.consensus_target()
    ref = gauged.mean(axis=0) if target is None else target
    return float(np.max(np.linalg.norm(gauged - ref, axis=1)))


def gauge_average(topology: Topology, states: FloatArray) -> FloatArray:
    """``(1/n) (1_n^T (x) I_d) D* x``, shape (d,): invariant once no input saturates."""
    return np.asarray((topology.sigma[:, None] * states).mean(axis=0), dtype=np.float64)


def build_summary(
    topology: Topology,
    clock: str,
    t_end: float,
    reports: Sequence[AgentReport],
    **extra: Any,
) -> dict[str, Any]:
    """The summary dict (JSON-ready; floats stay exact under ``json``)."""
    agents = list(topology.agents)
    by_agent = {r.agent: r for r in reports}
    ordered = [by_agent[a] for a in agents]
    states = np.array([r.final_state for r in ordered], dtype=np.float64)
    summary: dict[str, Any] = {
        "topology": topology.name,
        "clock": clock,
        "t_end": t_end,
        "agents": agents,
        "broadcasts": {r.agent: r.broadcasts for r in ordered},
        "total_broadcasts": sum(r.broadcasts for r in ordered),
        "trigger_times": {r.agent: list(r.trigger_times) for r in ordered},
        "gains": {a: float(g) for a, g in zip(agents, topology.gains, strict=True)},
        "t_sf": max((r.saturated_until for r in ordered), default=0.0),
        "min_inter_event": {r.agent: r.min_inter_event for r in ordered},
        "final_state": {r.agent: list(r.final_state) for r in ordered},
        "bipartition": {a: int(s) for a, s in zip(agents, topology.sigma, strict=True)},
        "consensus_error": consensus_error(topology, states),
    }
    summary.update(extra)
    return summary
