"""What a recording holds, as typed data: the run's description (the ``run`` queryable's document,
the ``etswarm.run`` metadata), the recorded messages (validated with the wire's models, then plain
dicts of their fields) and the recorder's verification."""

from __future__ import annotations

from typing import TYPE_CHECKING, NotRequired, TypedDict

if TYPE_CHECKING:
    from etswarm.faults.plan import PlanDocument
    from etswarm.topology.model import Document


class RunDocument(TypedDict):
    """What the ``run`` queryable serves, and a recording's ``etswarm.run`` metadata: enough for a
    recording to stand on its own (docs/design.md, The recording). A recording made by an older
    etswarm may lack the NotRequired keys."""

    run_id: str
    clock: str
    topology: Document
    agents: list[str]
    t_end: float
    speed: NotRequired[float]
    x0: NotRequired[dict[str, list[float]]]
    faults: NotRequired[PlanDocument | None]
    security: NotRequired[str]
    max_silence: NotRequired[float | None]
    law: NotRequired[dict[str, str | float]]  # {"kind": ..., <params>} (topology.laws); none: the paper's


class StateRecord(TypedDict):
    """A counted broadcast (a ``StateMsg``'s fields)."""

    seq: int
    t: float
    x_hat: list[float]
    wall: NotRequired[float]  # the sender's wall time (the recorder's own replay keeps none)


class FaultRecord(TypedDict):
    """A fault record: its receiver and a ``FaultMsg``'s fields."""

    receiver: str
    kind: str
    sender: str | None
    seq: int
    t: float
    t_apply: float | None
    wall: float


class XRecord(TypedDict):
    """An x(t) record of ``/agent/<id>/x``: an agent's state at an input change or at its end."""

    t: float
    x: list[float]
    sigma_x: list[float]
    u_hat: list[float]


class SummaryRecord(TypedDict):
    """An agent's recorded end-of-run summary (a ``SummaryMsg``'s fields)."""

    pid: int
    broadcasts: int
    trigger_times: list[float]
    final_state: list[float]
    psi: float | None
    saturated_until: float
    rejected: int
    received: int
    received_from: dict[str, int]
    lateness: list[float]
    max_rss_kb: int
    rss_anon_kb: int
    wall: float
    handled: int
    handler_cpu_s: float
    keepalives: int
    psi_restarts: int
    crashed: float | None
    finished_at: float
    links: dict[str, dict[str, int]]
    since_saturation: list[list[float]]
    delivery_delay: list[float]
    applied: list[tuple[str, int, float]]


class AgentCheck(TypedDict):
    """One agent's row of the recorder's verification (:func:`etswarm.recorder.verify.check_agent`)."""

    recorded: int
    sent: int | None
    missing_seqs: list[int]
    repeated: int
    ok: bool
    missing: int
    above_sent: int


class Verdict(TypedDict):
    """The count proof (:func:`etswarm.recorder.verify.verify_counts`), and what the recorder adds
    to it in its report on ``recorder/report`` and in the ``etswarm.verification`` metadata."""

    ok: bool
    recorded_broadcasts: int
    sent_broadcasts: int
    agents: dict[str, AgentCheck]
    disagreement: NotRequired[str | None]
    rejected: NotRequired[int]
    complete: NotRequired[bool]
    recording: NotRequired[str]
    error: NotRequired[str | None]
