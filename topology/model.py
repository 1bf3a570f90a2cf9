"""Checked network data: plain frozen dataclasses and numpy arrays, built by `etswarm.topology.checks`."""

from __future__ import annotations

import os
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from etswarm.topology.protocol import GainRule, Protocol

if TYPE_CHECKING:
    from etswarm.topology.report import CheckReport

FloatArray = NDArray[np.float64]
# A topology document as read from YAML, before etswarm.topology.schema has checked it.
Document = dict[str, Any]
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
    _neighbours: tuple[tuple[tuple[int, Edge], ...], ...] = field(default=(), repr=False)
    # the effective document it was built from (what a run hands its recorder)
    document: Document = field(default_factory=dict, repr=False, compare=False)

    @classmethod
    def load(
        cls, name_or_path: str | os.PathLike[str], *, horizon: float | None = None,
        gain: GainRule | None = None, saturation: float | None = None, rho: float | None = None,
        delta: float | None = None, beta: float | None = None, theta: float | None = None,
        psi0: float | None = None,
    ) -> Topology:  # fmt: skip
        """Load and check a topology: a YAML file, or a built-in name (``paper-g1``,
        ``paper-g1-leader``, ``random-N``, ``random-N-SEED``).

        The keyword arguments override the file's ``horizon`` and protocol parameters (None:
        the file's), exactly as ``etswarm check/simulate/run``'s options do.

        Raises
        ------
        TopologyError
            One line naming the offending item, the message ``etswarm`` prints.
        """
        from etswarm.topology.load import load_topology

        given = {"horizon": horizon, "gain": gain, "saturation": saturation, "rho": rho, "delta": delta,
                 "beta": beta, "theta": theta, "psi0": psi0}  # fmt: skip
        return load_topology(os.fspath(name_or_path), {k: v for k, v in given.items() if v is not None})

    @classmethod
    def from_arrays(
        cls, weights: ArrayLike, *, protocol: Protocol | Mapping[str, float | str],
        agents: Sequence[str] | None = None, inputs: ArrayLike | None = None,
        input_weights: ArrayLike | None = None, input_ids: Sequence[str] | None = None,
        horizon: float = 6.0, name: str = "arrays",
    ) -> Topology:  # fmt: skip
        """A topology from numpy arrays, with the same checks and one-line errors as a file.

        Parameters
        ----------
        weights : array_like, shape (n, n, d, d)
            ``weights[i, j]`` is the matrix weight A_ij (symmetric blocks: A_ji = A_ij; a zero
            block is no edge; the diagonal blocks are zero).
        protocol : Protocol or mapping
            ``saturation``, ``rho``, ``delta``, ``beta``, ``theta``, ``psi0`` and optionally
            ``gain`` (``"paper"`` or ``"local"``).
        agents : sequence of str, length n, optional
            The agent ids (default ``"1"`` to ``"n"``).
        inputs : array_like, shape (m, d), optional
            The leader inputs w_l (a leader-follower network; with ``input_weights``).
        input_weights : array_like, shape (n, m, d, d), optional
            ``input_weights[i, l]`` is B_il (a zero block: no input edge).
        input_ids : sequence of str, length m, optional
            The inputs' ids (default ``"w1"`` to ``"wm"``).
        horizon : float
            The run's default horizon t_end, in sim seconds.
        name : str
            The topology's name (in summaries and messages).

        Raises
        ------
        TopologyError
            An array of the wrong shape, an asymmetric weight, or any rule of a topology file
            broken (docs/design.md, Topology files), in one line.
        """
        from etswarm.topology.arrays import arrays_document
        from etswarm.topology.load import topology_from_document

        doc = arrays_document(
            weights, protocol=protocol, agents=agents, inputs=inputs, input_weights=input_weights,
            input_ids=input_ids, horizon=horizon, name=name,
        )  # fmt: skip
        return topology_from_document(doc, name)

    def check(self) -> CheckReport:
        """The check report (``etswarm check --json``, docs/design.md, The check report): edges
        with sign and eigenvalues, bipartition, Assumptions 1 and 2, gains. A topology that
        exists has passed every check, so each ``holds`` is true."""
        from etswarm.topology.report import check_report

        return check_report(self)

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
