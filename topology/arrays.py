"""A topology from numpy arrays (:meth:`etswarm.topology.model.Topology.from_arrays`): the arrays
become the document a YAML file would hold, which then meets the very checks and one-line errors of
a file (:func:`etswarm.topology.load.topology_from_document`)."""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import TYPE_CHECKING

import numpy as np
from numpy.typing import ArrayLike

from etswarm.bus.data import JSONValue
from etswarm.topology.errors import TopologyError
from etswarm.topology.protocol import Protocol

if TYPE_CHECKING:
    from etswarm.topology.model import Document, FloatArray


def _array(value: ArrayLike, what: str, ndim: int, shape: str) -> FloatArray:
    try:
        out = np.asarray(value, dtype=np.float64)
    except (TypeError, ValueError) as exc:
        raise TopologyError(f"{what}: not an array of numbers ({exc})") from None
    if out.ndim != ndim:
        raise TopologyError(f"{what}: expected an array of shape {shape}, got shape {out.shape}")
    return out


def _ids(ids: Sequence[str] | None, count: int, prefix: str, what: str) -> list[str]:
    if ids is None:
        return [f"{prefix}{k}" for k in range(1, count + 1)]
    out = [str(a) for a in ids]
    if len(out) != count:
        raise TopologyError(f"{what}: {len(out)} ids for {count} rows of the arrays")
    return out


def arrays_document(
    weights: ArrayLike,
    *,
    protocol: Protocol | Mapping[str, float | str],
    agents: Sequence[str] | None = None,
    inputs: ArrayLike | None = None,
    input_weights: ArrayLike | None = None,
    input_ids: Sequence[str] | None = None,
    horizon: float = 6.0,
    name: str = "arrays",
) -> Document:
    """The topology document of the arrays (see :meth:`Topology.from_arrays`)."""
    a = _array(weights, "weights", 4, "(n, n, d, d)")
    n, d = a.shape[0], a.shape[2]
    if a.shape != (n, n, d, d):
        raise TopologyError(f"weights: expected an array of shape (n, n, d, d), got shape {a.shape}")
    ids = _ids(agents, n, "", "agents")
    edges: list[JSONValue] = []
    for i in range(n):
        if np.any(a[i, i] != 0):
            raise TopologyError(f"weights[{i}, {i}]: an agent has no edge to itself (A_ii must be 0)")
        for j in range(i + 1, n):
            if not np.array_equal(a[i, j], a[j, i]):
                raise TopologyError(
                    f"weights[{j}, {i}] differs from weights[{i}, {j}]: an undirected edge has one weight"
                )
            if np.any(a[i, j] != 0):
                edges.append({"between": [ids[i], ids[j]], "weight": a[i, j].tolist()})
    doc: Document = {"name": name, "dimension": d, "agents": list[JSONValue](ids), "edges": edges}
    if (inputs is None) != (input_weights is None):
        raise TopologyError("inputs and input_weights: give both (a leader-follower network) or neither")
    if inputs is not None and input_weights is not None:
        w = _array(inputs, "inputs", 2, "(m, d)")
        b = _array(input_weights, "input_weights", 4, "(n, m, d, d)")
        m = w.shape[0]
        if w.shape != (m, d) or b.shape != (n, m, d, d):
            raise TopologyError(
                f"inputs {w.shape} and input_weights {b.shape}: expected (m, d) and (n, m, d, d) "
                f"with n = {n}, d = {d}"
            )
        leaders = _ids(input_ids, m, "w", "input_ids")
        doc["inputs"] = {leaders[k]: w[k].tolist() for k in range(m)}
        doc["input_edges"] = [
            {"agent": ids[i], "input": leaders[k], "weight": b[i, k].tolist()}
            for i in range(n) for k in range(m) if np.any(b[i, k] != 0)
        ]  # fmt: skip
    doc["protocol"] = dict(protocol._asdict() if isinstance(protocol, Protocol) else protocol)
    doc["horizon"] = horizon
    return doc

