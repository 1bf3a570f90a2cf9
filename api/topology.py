"""The public face of a topology (:class:`etswarm.Topology`): the checked network of
:mod:`etswarm.topology.model`, with the ways to make one (a file or built-in name, numpy arrays)
and its check report."""

from __future__ import annotations

import dataclasses
import os
from collections.abc import Mapping, Sequence

from numpy.typing import ArrayLike

from etswarm.bus.data import JSONValue
from etswarm.topology import model
from etswarm.topology.arrays import arrays_document
from etswarm.topology.errors import TopologyError
from etswarm.topology.laws import LawError, parse_law
from etswarm.topology.load import load_topology, topology_from_document
from etswarm.topology.protocol import GainRule, Protocol
from etswarm.topology.report import CheckReport, check_report


class Topology(model.Topology):
    """A checked matrix-weighted network with its protocol, gauge and gains (every field of
    :class:`etswarm.topology.model.Topology`): what :func:`etswarm.simulate` and :func:`etswarm.run`
    take. Make one with :meth:`load` or :meth:`from_arrays`."""

    @classmethod
    def of(cls, topology: model.Topology) -> Topology:
        """``topology`` as this class (the same fields; no check is run again)."""
        if isinstance(topology, cls):
            return topology
        return cls(**{f.name: getattr(topology, f.name) for f in dataclasses.fields(topology)})

    @classmethod
    def load(
        cls, name_or_path: str | os.PathLike[str], *, horizon: float | None = None,
        gain: GainRule | None = None, saturation: float | None = None, rho: float | None = None,
        delta: float | None = None, beta: float | None = None, theta: float | None = None,
        psi0: float | None = None, law: str | None = None,
    ) -> Topology:  # fmt: skip
        """Load and check a topology: a YAML file, or a built-in name (``paper-g1``,
        ``paper-g1-leader``, ``random-N``, ``random-N-SEED``).

        The keyword arguments override the file's ``horizon``, protocol parameters and triggering
        law (None: the file's), exactly as ``etswarm check/simulate/run``'s options do; ``law`` is
        ``--law``'s spec (``"static"``, ``"petc:h=0.01"``; docs/design.md, Trigger laws).

        Raises
        ------
        TopologyError
            One line naming the offending item, the message ``etswarm`` prints.
        """
        given: dict[str, JSONValue] = {
            "horizon": horizon, "gain": gain, "saturation": saturation, "rho": rho, "delta": delta,
            "beta": beta, "theta": theta, "psi0": psi0,
        }  # fmt: skip
        overrides: dict[str, JSONValue] = {k: v for k, v in given.items() if v is not None}
        if law is not None:
            try:
                overrides["law"] = {**parse_law(law).as_dict()}
            except LawError as exc:
                raise TopologyError(str(exc).replace("--law ", "law ", 1)) from None
        return cls.of(load_topology(os.fspath(name_or_path), overrides))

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
        doc = arrays_document(
            weights, protocol=protocol, agents=agents, inputs=inputs, input_weights=input_weights,
            input_ids=input_ids, horizon=horizon, name=name,
        )  # fmt: skip
        return cls.of(topology_from_document(doc, name))

    def check(self) -> CheckReport:
        """The check report (``etswarm check --json``, docs/design.md, The check report): edges
        with sign and eigenvalues, bipartition, Assumptions 1 and 2, gains. A topology that
        exists has passed every check, so each ``holds`` is true."""
        return check_report(self)
