"""The run summary (docs/design.md, "Run summary"), the same keys for every clock."""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import NotRequired, TypedDict

import numpy as np

from etswarm.agents.report import AgentReport, state_at
from etswarm.recorder.records import Verdict
from etswarm.topology.model import FloatArray, Topology

# One row of the links table: what became of the copies on one directed link.
LinkRow = TypedDict(
    "LinkRow",
    {"from": str, "to": str, "sent": int, "delivered": int, "dropped": int, "delayed": int, "stale": int},
)


class Percentiles(TypedDict):
    """{p50, p99, max} by nearest rank (None for no values)."""

    p50: float | None
    p99: float | None
    max: float | None


class Latency(Percentiles):
    """A real-time figure over the run, and per agent (``lateness_ms``, ``delivery_delay_ms``)."""

    per_agent: dict[str, Percentiles]


class Verification(TypedDict):
    """The recorder's verdict as the coordinator checked it (None: no recorder reported)."""

    ok: bool | None
    rejected: int | None
    disagreement: str | None


class Timing(TypedDict):
    """Wall-clock and CPU figures of a networked run (docs/design.md, ``timing``)."""

    spawn_s: float | None
    join_s: float
    start_s: float | None
    start_cpu_s: float | None
    steps_s: float
    events: int
    per_event_mean_s: float | None
    per_event_median_s: float | None
    per_event_p90_s: float | None
    agent_handler_cpu_mean_s: float | None
    swarm_cpu_per_event_s: float | None
    rounds: int
    batch_median: int | None
    batch_p90: int | None


class Summary(TypedDict):
    """The run summary (docs/design.md, "Run summary"): its keys are the contract, written in
    this order. The keys of every clock come first; ``run`` adds the networked ones and the
    real-time clock its own (NotRequired: absent from ``simulate``'s)."""

    topology: str
    clock: str
    law: dict[str, str | float]  # {"kind": ..., <params>}: the triggering law (etswarm.topology.laws)
    t_end: float
    agents: list[str]
    broadcasts: dict[str, int]
    total_broadcasts: int
    trigger_times: dict[str, list[float]]
    gains: dict[str, float]
    t_sf: float
    min_inter_event: dict[str, float | None]
    final_state: dict[str, list[float]]
    bipartition: dict[str, int]
    consensus_error: float
    links: list[LinkRow]
    crashed: dict[str, float]
    keepalives: dict[str, int]
    gauge_drift: float
    # `run` only (both networked clocks)
    recorded_broadcasts: NotRequired[int | None]
    processes: NotRequired[dict[str, int]]
    control_messages: NotRequired[int]
    recording: NotRequired[str | None]
    security: NotRequired[str]
    run_id: NotRequired[str]
    verification: NotRequired[Verification]
    rejected: NotRequired[dict[str, int]]
    wall_seconds: NotRequired[float]
    timing: NotRequired[Timing]
    max_rss_kb: NotRequired[dict[str, int | None]]
    rss_anon_kb: NotRequired[dict[str, int | None]]
    # the real-time clock only
    speed: NotRequired[float]
    psi_restarts: NotRequired[dict[str, int]]
    lateness_ms: NotRequired[Latency]
    delivery_delay_ms: NotRequired[Latency]


def consensus_error(topology: Topology, states: FloatArray, agents: Sequence[int] | None = None) -> float:
    """Leaderless: ``max_i ||sigma_i x_i - mean_j sigma_j x_j||``; leader-follower:
    ``max_i ||sigma_i x_i - w0||`` (w0 in the gauge of the +1 part). ``states``: (m, d), the
    rows of ``agents`` (indices; default all n)."""
    sigma = topology.sigma if agents is None else topology.sigma[list(agents)]
    gauged = sigma[:, None] * states
    target = topology.consensus_target()
    ref = gauged.mean(axis=0) if target is None else target
    return float(np.max(np.linalg.norm(gauged - ref, axis=1)))


def gauge_average(topology: Topology, states: FloatArray) -> FloatArray:
    """``(1/n) (1_n^T (x) I_d) D* x``, shape (d,): invariant once no input saturates."""
    return np.asarray((topology.sigma[:, None] * states).mean(axis=0), dtype=np.float64)


def gauge_drift(topology: Topology, reports: Sequence[AgentReport], t_sf: float) -> float:
    """``||g(t_end) - g(T_sf)||`` with g the gauge average over the agents alive at the horizon
    (docs/design.md): zero without faults on a leaderless network (the paper's Remark).
    ``reports`` in agent order."""
    alive = [i for i, r in enumerate(reports) if r.crashed is None]
    if not alive:
        return 0.0
    sigma = topology.sigma[alive][:, None]
    at_sf = np.array([state_at(reports[i], t_sf) for i in alive], dtype=np.float64)
    at_end = np.array([reports[i].final_state for i in alive], dtype=np.float64)
    return float(np.linalg.norm((sigma * at_end).mean(axis=0) - (sigma * at_sf).mean(axis=0)))


def build_summary(
    topology: Topology,
    clock: str,
    t_end: float,
    reports: Sequence[AgentReport],
    links: list[LinkRow] | None = None,
) -> Summary:
    """The summary of every clock (JSON-ready; floats stay exact under ``json``); ``run`` adds
    its own keys after these.

    The consensus error is over the agents alive at the horizon; ``links`` is the table of
    docs/design.md (one row per directed link).
    """
    agents = list(topology.agents)
    by_agent = {r.agent: r for r in reports}
    ordered = [by_agent[a] for a in agents]
    alive = [k for k, r in enumerate(ordered) if r.crashed is None]
    states = np.array([ordered[k].final_state for k in alive], dtype=np.float64).reshape(
        len(alive), topology.dimension
    )
    t_sf = max((r.saturated_until for r in ordered), default=0.0)
    summary: Summary = {
        "topology": topology.name,
        "clock": clock,
        "law": topology.law.as_dict(),
        "t_end": t_end,
        "agents": agents,
        "broadcasts": {r.agent: r.broadcasts for r in ordered},
        "total_broadcasts": sum(r.broadcasts for r in ordered),
        "trigger_times": {r.agent: list(r.trigger_times) for r in ordered},
        "gains": {a: float(g) for a, g in zip(agents, topology.gains, strict=True)},
        "t_sf": t_sf,
        "min_inter_event": {r.agent: r.min_inter_event for r in ordered},
        "final_state": {r.agent: list(r.final_state) for r in ordered},
        "bipartition": {a: int(s) for a, s in zip(agents, topology.sigma, strict=True)},
        "consensus_error": consensus_error(topology, states, alive) if alive else 0.0,
        "links": links or [],
        "crashed": {r.agent: r.crashed for r in ordered if r.crashed is not None},
        "keepalives": {r.agent: r.keepalives for r in ordered},
        "gauge_drift": gauge_drift(topology, ordered, t_sf),
    }
    return summary


def percentiles(values: Sequence[float]) -> Percentiles:
    """{p50, p99, max} of ``values`` (None for none), by nearest rank."""
    if not values:
        return {"p50": None, "p99": None, "max": None}
    v = sorted(values)
    return {"p50": v[(len(v) - 1) // 2], "p99": v[min(len(v) - 1, int(0.99 * len(v)))], "max": v[-1]}


def cross_check(report: Verdict, sent: Mapping[str, int], agents: Sequence[str]) -> None:
    """Hold the recorder's verification (``report``, changed in place) against the summaries
    the coordinator took (``sent``: agent -> broadcasts): it stays ok only if every agent's
    row is ok with the same count and the recorded total equals the total sent. Otherwise
    ``ok`` is false and ``disagreement`` names the members, in one line."""
    rows = report.get("agents") or {}
    why = [] if report.get("ok") is True else [str(report.get("disagreement") or "the recorder's verdict")]
    for a in agents:
        row = rows.get(a)
        row_sent = None if row is None else row.get("sent")
        if row_sent != sent.get(a):
            why.append(f"agent '{a}': the recorder verified {row_sent} sent, the coordinator took "
                       f"a summary of {sent.get(a)}")  # fmt: skip
        elif (row is None or row.get("ok") is not True) and report.get("ok") is True:
            why.append(f"agent '{a}': its row is not verified")
    total = sum(sent.get(a, 0) for a in agents)
    if report.get("recorded_broadcasts") != total:
        why.append(f"{report.get('recorded_broadcasts')} broadcasts recorded, {total} sent by the agents")
    if why:
        report["ok"] = False
        report["disagreement"] = "; ".join(dict.fromkeys(why))[:2000]
