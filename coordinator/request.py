"""The one request of a run (:class:`RunRequest`), built once from the CLI's options or the API's
arguments and passed as it is to the exact clock or the launcher."""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import TYPE_CHECKING

from etswarm.bus.clock import ClockKind
from etswarm.coordinator.sequencer import MAX_EVENTS
from etswarm.recorder.records import RunDocument
from etswarm.topology.model import Document, FloatArray, Topology

if TYPE_CHECKING:
    from etswarm.coordinator.simulate import SimulationResult
    from etswarm.faults.plan import FaultPlan


@dataclass(frozen=True)
class RunRequest:
    """One run, asked for once: built from the CLI's options or the API's arguments, then passed
    as it is to every part of the run. The horizon ``t_end`` and the ``run_id`` are named here
    and nowhere else: the coordinator, its clock driver and each agent's configuration take them
    from this request (an agent's t_end is its configuration's).

    ``x0`` has shape (n, d), rows in agent order. ``run_document`` is what the ``run``
    queryable serves the recorder (the launcher makes it:
    :func:`etswarm.coordinator.launch.make_run_document`); ``document`` is the effective topology
    document it holds.
    """

    run_id: str
    topology: Topology
    x0: FloatArray
    t_end: float
    faults: FaultPlan | None = None
    max_silence: float | None = None
    run_document: RunDocument | None = None
    clock: ClockKind = ClockKind.VIRTUAL
    speed: float = 1.0
    max_events: int = MAX_EVENTS
    document: Document | None = field(default=None, repr=False)


def simulate_request(request: RunRequest, *, trace: bool = False) -> SimulationResult:
    """:func:`etswarm.coordinator.simulate.simulate` of a run request: its topology, x0, t_end,
    faults, keepalive and event budget."""
    from etswarm.coordinator.simulate import simulate

    plan = request.faults
    return simulate(
        request.topology, request.x0, request.t_end, trace=trace, faults=plan,
        crashes=plan.crashes if plan is not None else (), max_silence=request.max_silence,
        max_events=request.max_events,
    )  # fmt: skip
