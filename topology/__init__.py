"""The network as data: schema, loading, checks, gains, generators, built-in examples.

Pure: imports neither zenoh nor the clock. The one entry point most callers need is
:func:`topology.load.load_topology`, which returns a checked :class:`topology.model.Topology`
or raises :class:`topology.errors.TopologyError` with a one-line message.
"""

from topology.errors import TopologyError
from topology.load import load_topology
from topology.model import Edge, InputEdge, Protocol, Topology

__all__ = ["Edge", "InputEdge", "Protocol", "Topology", "TopologyError", "load_topology"]
