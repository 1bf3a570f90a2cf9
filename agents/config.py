"""An agent's local configuration: its row of the topology and nothing more.

This is what the coordinator hands each agent (in-process, or over the config queryable):
its neighbours with the signed weights A_ij, its input edges B_il with the values w_l, its
gain, the protocol and the triggering law. The agent core derives everything else from it, so
the in-process and the distributed agents compute with the very same floats. Plain tuples of floats: an agent
process needs no numpy.
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import TYPE_CHECKING, Any, NamedTuple, TypedDict

from etswarm.topology.laws import DYNAMIC, LawSpec, law_from_document
from etswarm.topology.protocol import Protocol

if TYPE_CHECKING:
    from etswarm.topology.model import InputEdge, Topology

Vector = tuple[float, ...]
Matrix = tuple[Vector, ...]


class ProtocolDict(TypedDict):
    """The protocol's parameters as plain data."""

    saturation: float
    rho: float
    delta: float
    beta: float
    theta: float
    psi0: float
    gain: str


class ConfigDict(TypedDict):
    """An agent's configuration as plain data (:meth:`AgentConfig.to_dict`): lists and floats."""

    agent: str
    dimension: int
    neighbours: list[str]
    weights: list[list[list[float]]]
    signs: list[int]
    input_weights: list[list[list[float]]]
    input_signs: list[int]
    input_values: list[list[float]]
    gain: float
    protocol: ProtocolDict
    t_end: float
    law: dict[str, Any]


def _matrix(rows: Any, d: int) -> Matrix:
    m = tuple([tuple([float(v) for v in row]) for row in rows])
    if len(m) != d or any(len(r) != d for r in m):
        raise ValueError(f"a weight must be {d}x{d}")
    return m


def _vector(values: Any, d: int) -> Vector:
    v = tuple([float(x) for x in values])
    if len(v) != d:
        raise ValueError(f"a vector must have {d} entries")
    return v


class AgentConfig(NamedTuple):
    """One agent's local view of the network.

    Attributes
    ----------
    neighbours : tuple of str, length k
        Neighbour ids, in the topology's edge order.
    weights : tuple of k matrices (d x d, as tuples of rows)
        Signed A_ij for each neighbour.
    signs : tuple of int, length k
        sgn(A_ij).
    input_weights : tuple of m_i matrices
        Signed B_il for each input edge into this agent (empty when it is a follower).
    input_signs : tuple of int, length m_i
    input_values : tuple of m_i vectors (length d)
        w_l for each input edge.
    law : LawSpec
        The triggering law and its parameters (:mod:`etswarm.topology.laws`).
    """

    agent: str
    dimension: int
    neighbours: tuple[str, ...]
    weights: tuple[Matrix, ...]
    signs: tuple[int, ...]
    input_weights: tuple[Matrix, ...]
    input_signs: tuple[int, ...]
    input_values: tuple[Vector, ...]
    gain: float
    protocol: Protocol
    t_end: float
    law: LawSpec = DYNAMIC

    def to_dict(self) -> ConfigDict:
        """Plain data (lists and floats), exact under msgpack or JSON round trips."""
        p = self.protocol
        return {
            "agent": self.agent,
            "dimension": self.dimension,
            "neighbours": list(self.neighbours),
            "weights": [[list(r) for r in m] for m in self.weights],
            "signs": list(self.signs),
            "input_weights": [[list(r) for r in m] for m in self.input_weights],
            "input_signs": list(self.input_signs),
            "input_values": [list(v) for v in self.input_values],
            "gain": self.gain,
            "protocol": {
                "saturation": p.saturation,
                "rho": p.rho,
                "delta": p.delta,
                "beta": p.beta,
                "theta": p.theta,
                "psi0": p.psi0,
                "gain": p.gain,
            },
            "t_end": self.t_end,
            "law": self.law.as_dict(),
        }

    @classmethod
    def from_dict(cls, data: Mapping[str, Any]) -> AgentConfig:
        """Inverse of :meth:`to_dict`; ValueError/KeyError/TypeError on a malformed one."""
        d = int(data["dimension"])
        neighbours = tuple(str(j) for j in data["neighbours"])
        weights = tuple(_matrix(m, d) for m in data["weights"])
        signs = tuple(int(s) for s in data["signs"])
        input_weights = tuple(_matrix(m, d) for m in data["input_weights"])
        input_signs = tuple(int(s) for s in data["input_signs"])
        input_values = tuple(_vector(v, d) for v in data["input_values"])
        if not len(neighbours) == len(weights) == len(signs):
            raise ValueError("neighbours, weights and signs differ in length")
        if not len(input_weights) == len(input_signs) == len(input_values):
            raise ValueError("input weights, signs and values differ in length")
        return cls(
            agent=str(data["agent"]),
            dimension=d,
            neighbours=neighbours,
            weights=weights,
            signs=signs,
            input_weights=input_weights,
            input_signs=input_signs,
            input_values=input_values,
            gain=float(data["gain"]),
            protocol=Protocol(**data["protocol"]),
            t_end=float(data["t_end"]),
            law=law_from_document(data["law"], "config law"),
        )


def agent_config(topology: Topology, i: int, t_end: float | None = None) -> AgentConfig:
    """The local configuration of agent index ``i``."""
    return _config(topology, i, t_end, {}, topology.input_edges_of(i))


def agent_configs(topology: Topology, t_end: float | None = None) -> list[AgentConfig]:
    """Every agent's :func:`agent_config`, each weight converted once (not once per end)."""
    matrices: dict[int, Matrix] = {}
    inputs: list[list[InputEdge]] = [[] for _ in range(topology.n)]
    for e in topology.input_edges:
        inputs[e.agent].append(e)
    return [_config(topology, i, t_end, matrices, tuple(inputs[i])) for i in range(topology.n)]


def _config(
    topology: Topology, i: int, t_end: float | None, matrices: dict[int, Matrix], ins: tuple[InputEdge, ...]
) -> AgentConfig:
    d = topology.dimension
    nbs = topology.neighbours(i)
    weights = []
    for _, e in nbs:
        m = matrices.get(id(e))  # an edge lives as long as its topology, so its id is its name
        if m is None:
            m = matrices[id(e)] = _matrix(e.weight.tolist(), d)
        weights.append(m)
    return AgentConfig(
        agent=topology.agents[i],
        dimension=d,
        neighbours=tuple([topology.agents[j] for j, _ in nbs]),
        weights=tuple(weights),
        signs=tuple([e.sign for _, e in nbs]),
        input_weights=tuple([_matrix(e.weight.tolist(), d) for e in ins]),
        input_signs=tuple([e.sign for e in ins]),
        input_values=tuple([_vector(topology.input_values[e.input].tolist(), d) for e in ins]),
        gain=float(topology.gains[i]),
        protocol=topology.protocol,
        t_end=float(topology.horizon if t_end is None else t_end),
        law=topology.law,
    )
