"""etswarm: dynamic event-triggered bipartite consensus on matrix-weighted networks, as a real swarm.

The public API (everything in ``__all__``)::

    import etswarm
    topology = etswarm.Topology.load("paper-g1")          # or Topology.from_arrays(...)
    run = etswarm.simulate(topology, x0_seed=0)            # the exact clock, in this process
    run.total_broadcasts, run.events, run.states(ts)       # counts, (agent, seq, t), x(t) exactly
    swarm = etswarm.run(topology, x0_seed=0)               # OS processes over zenoh
    etswarm.Recording.open(swarm.recording).verification   # any recording, read back

Each error has its own type, with the one-line message the command line prints.

The parts live in the repository's top-level folders and are installed under this name:
:mod:`etswarm.topology`, :mod:`etswarm.bus`, :mod:`etswarm.faults`, :mod:`etswarm.security`,
:mod:`etswarm.agents`, :mod:`etswarm.figures`, :mod:`etswarm.recorder`,
:mod:`etswarm.coordinator`, :mod:`etswarm.api` and the command line, :mod:`etswarm.cli`.

Importing ``etswarm`` imports nothing else: the names below are loaded on first use, so an agent
process (``python -m etswarm.agents.process``), which starts a thousand times on one machine,
pays only for what it uses.
"""

from __future__ import annotations

from importlib import import_module
from typing import TYPE_CHECKING

if TYPE_CHECKING:
    from etswarm.api.recording import Recording
    from etswarm.api.run import Run, run, simulate
    from etswarm.api.topology import Topology
    from etswarm.coordinator.request import RunRequest
    from etswarm.coordinator.sequencer import EventBudgetExceeded
    from etswarm.coordinator.spec import RunFailed
    from etswarm.coordinator.summary import Summary
    from etswarm.faults.plan import FaultPlan, FaultPlanError
    from etswarm.recorder.mcap_checks import RecordingError
    from etswarm.topology.errors import TopologyError
    from etswarm.topology.protocol import Protocol
    from etswarm.topology.report import CheckReport

# name -> the module that defines it
_LAZY = {
    "Topology": "etswarm.api.topology",
    "Protocol": "etswarm.topology.protocol",
    "CheckReport": "etswarm.topology.report",
    "simulate": "etswarm.api.run",
    "run": "etswarm.api.run",
    "Run": "etswarm.api.run",
    "Recording": "etswarm.api.recording",
    "Summary": "etswarm.coordinator.summary",
    "RunRequest": "etswarm.coordinator.request",
    "FaultPlan": "etswarm.faults.plan",
    "TopologyError": "etswarm.topology.errors",
    "FaultPlanError": "etswarm.faults.plan",
    "RecordingError": "etswarm.recorder.mcap_checks",
    "EventBudgetExceeded": "etswarm.coordinator.sequencer",
    "RunFailed": "etswarm.coordinator.spec",
}

__all__ = [
    "CheckReport",
    "EventBudgetExceeded",
    "FaultPlan",
    "FaultPlanError",
    "Protocol",
    "Recording",
    "RecordingError",
    "Run",
    "RunFailed",
    "RunRequest",
    "Summary",
    "Topology",
    "TopologyError",
    "run",
    "simulate",
]


def __getattr__(name: str) -> object:
    """The public names, imported on first use (PEP 562)."""
    module = _LAZY.get(name)
    if module is None:
        raise AttributeError(f"module 'etswarm' has no attribute {name!r}")
    value = getattr(import_module(module), name)
    globals()[name] = value  # once: the next look-up is a plain attribute
    return value


def __dir__() -> list[str]:
    return sorted([*globals(), *__all__])
