"""An agent's local configuration: its row of the topology and nothing more.

This is what the coordinator hands each agent (in-process, or over the config queryable):
its neighbours with the signed weights A_ij, its input edges B_il with the values w_l, its
gain and the protocol. The agent core derives everything else from it, so the in-process and
the distributed agents compute with the very same floats.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

from topology.model import FloatArray, Protocol, Topology


@dataclass(frozen=True)
class AgentConfig:
    """One agent's local view of the network.

    Attributes
    ----------
    neighbours : tuple of str, length k
        Neighbour ids, in the topology's edge order.
    weights : ndarray, shape (k, d, d)
        Signed A_ij for each neighbour.
    signs : tuple of int, length k
        sgn(A_ij).
    input_weights : ndarray, shape (m_i, d, d)
        Signed B_il for each input edge into this agent (empty when it is a follower).
    input_signs : tuple of int, length m_i
    input_values : ndarray, shape (m_i, d)
        w_l for each input edge.
    """

    agent: str
    dimension: int
    neighbours: tuple[str, ...]
    weights: FloatArray
    signs: tuple[int, ...]
    input_weights: FloatArray
    input_signs: tuple[int, ...]
    input_values: FloatArray
    gain: float
    protocol: Protocol
    t_end: float

    def to_dict(self) -> dict[str, Any]:
        """Plain data (lists and floats), exact under msgpack or JSON round trips."""
        p = self.protocol
        return {
            "agent": self.agent,
            "dimension": self.dimension,
            "neighbours": list(self.neighbours),
            "weights": self.weights.tolist(),
            "signs": list(self.signs),
            "input_weights": self.input_weights.tolist(),
            "input_signs": list(self.input_signs),
            "input_values": self.input_values.tolist(),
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
        }

    @classmethod
    def from_dict(cls, data: dict[str, Any]) -> AgentConfig:
        """Inverse of :meth:`to_dict` (the caller validates the shape of ``data``)."""
        d = int(data["dimension"])
        k = len(data["neighbours"])
        m = len(data["input_signs"])
        return cls(
            agent=str(data["agent"]),
            dimension=d,
            neighbours=tuple(str(j) for j in data["neighbours"]),
            weights=np.array(data["weights"], dtype=np.float64).reshape(k, d, d),
            signs=tuple(int(s) for s in data["signs"]),
            input_weights=np.array(data["input_weights"], dtype=np.float64).reshape(m, d, d),
            input_signs=tuple(int(s) for s in data["input_signs"]),
            input_values=np.array(data["input_values"], dtype=np.float64).reshape(m, d),
            gain=float(data["gain"]),
            protocol=Protocol(**data["protocol"]),
            t_end=float(data["t_end"]),
        )


def agent_config(topology: Topology, i: int, t_end: float | None = None) -> AgentConfig:
    """The local configuration of agent index ``i``."""
    d = topology.dimension
    nbs = topology.neighbours(i)
    ins = topology.input_edges_of(i)
    return AgentConfig(
        agent=topology.agents[i],
        dimension=d,
        neighbours=tuple(topology.agents[j] for j, _ in nbs),
        weights=np.array([e.weight for _, e in nbs], dtype=np.float64).reshape(len(nbs), d, d),
        signs=tuple(e.sign for _, e in nbs),
        input_weights=np.array([e.weight for e in ins], dtype=np.float64).reshape(len(ins), d, d),
        input_signs=tuple(e.sign for e in ins),
        input_values=np.array([topology.input_values[e.input] for e in ins], dtype=np.float64).reshape(
            len(ins), d
        ),
        gain=float(topology.gains[i]),
        protocol=topology.protocol,
        t_end=float(topology.horizon if t_end is None else t_end),
    )
