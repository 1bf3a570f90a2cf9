"""The network as data: schema, loading, checks, gains, generators, built-in examples.

Pure: imports neither zenoh nor the clock. The one entry point most callers need is
:func:`topology.load.load_topology`, which returns a checked :class:`topology.model.Topology`
or raises :class:`topology.errors.TopologyError` with a one-line message. The names below are
loaded on first use, so an agent process that needs only ``topology.model`` does not pay for
YAML and the schema.
"""

from __future__ import annotations

from importlib import import_module
from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:
    from topology.errors import TopologyError
    from topology.load import load_topology
    from topology.model import Edge, InputEdge, Protocol, Topology

_LAZY = {
    "TopologyError": "topology.errors",
    "load_topology": "topology.load",
    "Edge": "topology.model",
    "InputEdge": "topology.model",
    "Protocol": "topology.model",
    "Topology": "topology.model",
}

__all__ = ["Edge", "InputEdge", "Protocol", "Topology", "TopologyError", "load_topology"]


def __getattr__(name: str) -> Any:
    if name in _LAZY:
        return getattr(import_module(_LAZY[name]), name)
    raise AttributeError(f"module 'topology' has no attribute {name!r}")
