"""The result of ``etswarm check``: a topology's edges, bipartition, assumptions and gains as plain
data (docs/design.md: it shares ``agents``, ``gains`` and ``bipartition`` with the run summary)."""

from __future__ import annotations

import numpy as np

from etswarm.bus.data import JSONObject
from etswarm.topology.model import Topology


def check_report(topology: Topology) -> JSONObject:
    """The `check` result: shares `agents`, `gains`, `bipartition` with the run summary."""
    agents = list(topology.agents)
    n, d = topology.n, topology.dimension
    assumption2: JSONObject | None = None
    if topology.leader_follower:
        total = sum(e.abs_weight for e in topology.input_edges)
        assumption2 = {"holds": True, "sum_abs_B_eigenvalues": np.linalg.eigvalsh(total).tolist()}
    return {
        "topology": topology.name,
        "dimension": d,
        "agents": agents,
        "kind": "leader-follower" if topology.leader_follower else "leaderless",
        "edges": [
            {
                "between": [agents[e.i], agents[e.j]],
                "sign": e.sign,
                "definite": e.definite,
                "eigenvalues": e.eigenvalues.tolist(),
                "lambda_max_abs": e.lam,
            }
            for e in topology.edges
        ],
        "input_edges": [
            {
                "agent": agents[e.agent],
                "input": topology.inputs[e.input],
                "sign": e.sign,
                "definite": e.definite,
                "eigenvalues": e.eigenvalues.tolist(),
                "lambda_max_abs": e.lam,
            }
            for e in topology.input_edges
        ],
        "bipartition": {a: int(s) for a, s in zip(agents, topology.sigma, strict=True)},
        "structurally_balanced": True,
        "assumption1": {"holds": True, "null_space_dimension": d},
        "assumption2": assumption2,
        "gain_rule": topology.protocol.gain,
        "gains": {a: float(g) for a, g in zip(agents, topology.gains, strict=True)},
        "protocol": topology.protocol._asdict(),
        "horizon": topology.horizon,
        "n": n,
    }
