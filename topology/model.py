"""Checked network data: plain frozen dataclasses and numpy arrays, built by `etswarm.topology.checks`."""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from numpy.typing import NDArray

from etswarm.bus.data import JSONValue
from etswarm.topology.laws import DYNAMIC, LawSpec
from etswarm.topology.protocol import GainRule, Protocol

FloatArray = NDArray[np.float64]
# A topology document as YAML or JSON holds it, before etswarm.topology.schema has checked it.
Document = dict[str, JSONValue]
__all__ = ["Edge", "FloatArray", "GainRule", "InputEdge", "Protocol", "Topology"]


@dataclass(frozen=True)
class Edge:
    """An undirected edge ``i -- j`` (agent indices, ``i < j`` in file order) with weight A_ij.

    ``weight`` is the signed d x d matrix, ``sign`` is sgn(A_ij) in {+1, -1}, ``eigenvalues``
    are those of A_ij (ascending), ``lam`` is the largest eigenvalue of |A_ij| and ``definite``
    says whether A_ij is definite (not only semi-definite).
    """

    i: int
    j: int
    weight: FloatArray
    sign: int
    eigenvalues: FloatArray
    lam: float
    definite: bool

    @property
    def abs_weight(self) -> FloatArray:
        """|A_ij| = sgn(A_ij) A_ij, shape (d, d)."""
        return self.sign * self.weight


@dataclass(frozen=True)
class InputEdge:
    """A directed edge from leader input ``input`` to agent ``agent`` with weight B_il."""

    agent: int
    input: int
    weight: FloatArray
    sign: int
    eigenvalues: FloatArray
    lam: float
    definite: bool

    @property
    def abs_weight(self) -> FloatArray:
        """|B_il|, shape (d, d)."""
        return self.sign * self.weight


@dataclass(frozen=True)
class Topology:
    """A checked matrix-weighted network with its protocol, gauge and gains.

    Attributes
    ----------
    agents : tuple of str, length n
        Agent ids in file order; agent index k is ``agents[k]``.
    input_values : ndarray, shape (m, d)
        Leader inputs w_l (rows in ``inputs`` order); empty for a leaderless network.
    sigma : ndarray of int, shape (n,)
        The gauge D* = diag(sigma_i I_d); sigma = +1 on the part holding the first agent.
    input_sigma : ndarray of int, shape (m,)
        The gauge of the input nodes in the balanced graph G-bar (Assumption 2).
    gains : ndarray, shape (n,)
        varpi_i (leaderless) or omega_i (leader-follower) for the chosen gain rule.
    law : LawSpec
        The triggering law every agent runs (the ``law:`` section; default ``dynamic``).
    """

    name: str
    dimension: int
    agents: tuple[str, ...]
    edges: tuple[Edge, ...]
    inputs: tuple[str, ...]
    input_values: FloatArray
    input_edges: tuple[InputEdge, ...]
    protocol: Protocol
    horizon: float
    sigma: NDArray[np.int64]
    input_sigma: NDArray[np.int64]
    gains: FloatArray
    source: str = ""
    law: LawSpec = DYNAMIC
    _neighbours: tuple[tuple[tuple[int, Edge], ...], ...] = field(default=(), repr=False)
    # the effective document it was built from (what a run hands its recorder)
    document: Document = field(default_factory=dict, repr=False, compare=False)

    @property
    def n(self) -> int:
        """Number of agents."""
        return len(self.agents)

    @property
    def leader_follower(self) -> bool:
        """True when the network has leader inputs (paper, section 5)."""
        return len(self.input_edges) > 0

    def neighbours(self, i: int) -> tuple[tuple[int, Edge], ...]:
        """The neighbours of agent ``i`` with the edge to each, in file order of the edges."""
        return self._neighbours[i]

    def input_edges_of(self, i: int) -> tuple[InputEdge, ...]:
        """The input edges into agent ``i``."""
        return tuple(e for e in self.input_edges if e.agent == i)

    def index(self, agent: str) -> int:
        """The index of agent id ``agent``."""
        return self.agents.index(agent)

    def consensus_target(self) -> FloatArray | None:
        """w0 in the gauge of the +1 part (leader-follower), shape (d,); None when leaderless."""
        if not self.leader_follower:
            return None
        l0 = self.input_edges[0].input
        return np.asarray(self.input_sigma[l0] * self.input_values[l0], dtype=np.float64)
