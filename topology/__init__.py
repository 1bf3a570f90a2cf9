"""The network as data: schema, loading, checks, gains, generators, built-in examples.

Pure: imports neither zenoh nor the clock. The one entry point most callers need is
:func:`etswarm.topology.load.load_topology`, which returns a checked :class:`etswarm.topology.model.Topology`
or raises :class:`etswarm.topology.errors.TopologyError` with a one-line message. The names below are
loaded on first use, so an agent process that needs only ``etswarm.topology.model`` does not pay for
YAML and the schema.
"""

from __future__ import annotations

from importlib import import_module
from typing import TYPE_CHECKING

if TYPE_CHECKING:
    from etswarm.topology.errors import TopologyError
    from etswarm.topology.load import load_topology
    from etswarm.topology.model import Edge, InputEdge, Protocol, Topology

_LAZY = {
    "TopologyError": "etswarm.topology.errors",
    "load_topology": "etswarm.topology.load",
    "Edge": "etswarm.topology.model",
    "InputEdge": "etswarm.topology.model",
    "Protocol": "etswarm.topology.model",
    "Topology": "etswarm.topology.model",
}

__all__ = ["Edge", "InputEdge", "Protocol", "Topology", "TopologyError", "load_topology"]


def __getattr__(name: str) -> object:
    if name in _LAZY:
        return getattr(import_module(_LAZY[name]), name)
    raise AttributeError(f"module 'topology' has no attribute {name!r}")
