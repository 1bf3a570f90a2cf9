"""The result of ``etswarm check``: a topology's edges, bipartition, assumptions and gains as plain
data (docs/design.md: it shares ``agents``, ``gains`` and ``bipartition`` with the run summary)."""

from __future__ import annotations

from typing import TYPE_CHECKING, TypedDict

import numpy as np

from etswarm.topology.laws import describe

if TYPE_CHECKING:
    from etswarm.topology.model import Topology


class EdgeReport(TypedDict):
    """An edge of the check report."""

    between: list[str]
    sign: int
    definite: bool
    eigenvalues: list[float]
    lambda_max_abs: float


class InputEdgeReport(TypedDict):
    """An input edge of the check report."""

    agent: str
    input: str
    sign: int
    definite: bool
    eigenvalues: list[float]
    lambda_max_abs: float


class Assumption1(TypedDict):
    holds: bool
    null_space_dimension: int


class Assumption2(TypedDict):
    holds: bool
    sum_abs_B_eigenvalues: list[float]


class ProtocolReport(TypedDict):
    saturation: float
    rho: float
    delta: float
    beta: float
    theta: float
    psi0: float
    gain: str


class CheckReport(TypedDict):
    """``etswarm check --json`` (docs/design.md, The check report), in this order."""

    topology: str
    dimension: int
    agents: list[str]
    kind: str
    edges: list[EdgeReport]
    input_edges: list[InputEdgeReport]
    bipartition: dict[str, int]
    structurally_balanced: bool
    assumption1: Assumption1
    assumption2: Assumption2 | None
    gain_rule: str
    gains: dict[str, float]
    protocol: ProtocolReport
    law: dict[str, object]  # the law's spec, rule, conditions and Zeno behaviour (etswarm.topology.laws)
    horizon: float
    n: int


def check_report(topology: Topology) -> CheckReport:
    """The `check` result: shares `agents`, `gains`, `bipartition` with the run summary."""
    agents = list(topology.agents)
    n, d = topology.n, topology.dimension
    assumption2: Assumption2 | None = None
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
        "protocol": _protocol(topology),
        "law": {**topology.law.as_dict(), **describe(topology.law)},
        "horizon": topology.horizon,
        "n": n,
    }


def _protocol(topology: Topology) -> ProtocolReport:
    p = topology.protocol
    return {"saturation": p.saturation, "rho": p.rho, "delta": p.delta, "beta": p.beta, "theta": p.theta,
            "psi0": p.psi0, "gain": p.gain}  # fmt: skip
