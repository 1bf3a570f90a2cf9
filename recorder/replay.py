"""Rebuild every agent's trajectory from the recording alone (for `etswarm report`).

Each broadcast fixes x_hat; between them every agent flows with the law. Replaying the
recorded broadcasts through the same agent cores, each receiver applying what its fault
layer says it applied (the ``faults`` channel: a dropped copy never, a delayed one at its
apply time, a stale one never; a crashed agent nothing from its crash on), recovers the
traces exactly, and checks the recording against the law: every replayed broadcast must
equal the recorded one.

Order: the events sorted by sim time; at one time crashes, then deliveries (by receiver,
sender, seq), then firings in the order the recorder received them (a firing can cause
another at the same instant).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

from etswarm.agents.config import agent_config
from etswarm.agents.core import AgentCore, TracePoint
from etswarm.agents.report import AgentReport
from etswarm.recorder.records import FaultRecord, StateRecord
from etswarm.topology.model import Topology

if TYPE_CHECKING:
    from etswarm.recorder.mcap_io import Recording


@dataclass
class Replay:
    reports: list[AgentReport]
    traces: list[list[TracePoint]]
    mismatches: int


def replay(
    topology: Topology,
    states: Sequence[tuple[str, StateRecord]],
    t_end: float,
    faults: Sequence[FaultRecord] = (),
    max_silence: float | None = None,
) -> Replay:
    """Replay ``(agent, state message)`` pairs and the fault records; initial broadcasts are seq 1."""
    index = {a: i for i, a in enumerate(topology.agents)}
    cores = [
        AgentCore(agent_config(topology, i, t_end), max_silence=max_silence, trace=True)
        for i in range(topology.n)
    ]
    nbrs = [[j for j, _ in topology.neighbours(i)] for i in range(topology.n)]
    not_now: set[tuple[str, str, int]] = set()  # (receiver, sender, seq) not applied at the stamp
    events: list[tuple[Any, ...]] = []
    stale = {(m["receiver"], m["sender"], m["seq"]) for m in faults if m.get("kind") == "stale"}
    x_hat_of = {(a, m["seq"]): m["x_hat"] for a, m in states}
    for m in faults:
        kind, receiver = m.get("kind"), m.get("receiver")
        if receiver not in index:
            continue
        if kind == "crash":
            events.append((m["t"], 0, index[receiver]))
        elif kind in ("drop", "delay") and (sender := m.get("sender")) is not None and sender in index:
            copy = (receiver, sender, m["seq"])
            not_now.add(copy)
            x_hat = x_hat_of.get((sender, m["seq"]))
            t_apply = m.get("t_apply")
            due = t_apply is not None and t_apply <= t_end
            if kind == "delay" and copy not in stale and x_hat is not None and due:
                events.append((t_apply, 1, index[receiver], index[sender], m["seq"], x_hat))
    initial = {a: m for a, m in states if m["seq"] == 1 and a in index}
    for a in topology.agents:
        if a not in initial:
            raise ValueError(f"the recording has no initial broadcast of agent {a}")
    for a in topology.agents:
        cores[index[a]].start(initial[a]["x_hat"])
    for a in topology.agents:
        for j in nbrs[index[a]]:
            cores[j].receive(0.0, a, 1, initial[a]["x_hat"])
    for core in cores:
        core.begin()
    events += [(m["t"], 2, k, a, m) for k, (a, m) in enumerate(states) if a in index and m["seq"] != 1]
    events.sort(key=lambda e: e[:5] if e[1] == 1 else e[:3])
    crashed: dict[int, float] = {}
    mismatches = 0
    for ev in events:
        t, kind = ev[0], ev[1]
        if kind == 0:
            crashed[ev[2]] = t
            continue
        if kind == 1:
            receiver, sender, seq, x_hat = ev[2], ev[3], ev[4], ev[5]
            if receiver not in crashed:
                cores[receiver].receive(t, topology.agents[sender], seq, x_hat)
            continue
        a, m = ev[3], ev[4]
        i = index[a]
        if i in crashed:
            continue
        b = cores[i].fire(t)
        if list(b.x_hat) != m["x_hat"] or b.seq != m["seq"]:
            mismatches += 1
        for j in nbrs[i]:
            if j not in crashed and (topology.agents[j], a, m["seq"]) not in not_now:
                cores[j].receive(t, a, m["seq"], m["x_hat"])
    reports = []
    for i, core in enumerate(cores):
        end = crashed.get(i, t_end)
        report = core.finish(max(end, core.t_ref))
        report.crashed = crashed.get(i)
        reports.append(report)
    return Replay(reports, [core.trace or [] for core in cores], mismatches)


def replay_applied(
    topology: Topology,
    states: Sequence[tuple[str, StateRecord]],
    applied: dict[str, list[tuple[str, int, float]]],
    t_end: float,
    crashed: dict[str, float] | None = None,
    max_silence: float | None = None,
) -> Replay:
    """Replay a real-time run: each agent on its own, its broadcasts at their stamps and every
    copy it applied at the sim time it applied it (``applied``: its summary's log). An agent's
    state depends only on its own sequence of events, so no order across agents is needed."""
    index = {a: i for i, a in enumerate(topology.agents)}
    x_hat_of = {(a, m["seq"]): m["x_hat"] for a, m in states if a in index}
    crashed = crashed or {}
    reports, traces, mismatches = [], [], 0
    for i, a in enumerate(topology.agents):
        if (a, 1) not in x_hat_of:
            raise ValueError(f"the recording has no initial broadcast of agent {a}")
        core = AgentCore(agent_config(topology, i, t_end), max_silence=max_silence, trace=True)
        core.start(x_hat_of[(a, 1)])
        events: list[tuple[float, int, str, int]] = [(t, 0, s, q) for s, q, t in applied.get(a, [])]
        events += [(m["t"], 1, a, m["seq"]) for b, m in states if b == a and m["seq"] != 1]
        for t, kind, who, seq in sorted(events):
            if kind == 0:
                x_hat = x_hat_of.get((who, seq))
                if x_hat is not None:
                    core.receive(t, who, seq, x_hat)
                if not core.running and core.ready:
                    core.begin()
            elif core.running:
                b = core.fire(t)
                mismatches += list(b.x_hat) != x_hat_of[(a, seq)] or b.seq != seq
                if core.restart_due():  # as the real-time driver does (core rule 9)
                    core.restart_psi()
        end = crashed.get(a, t_end)
        report = core.finish(max(end, core.t_ref))
        report.crashed = crashed.get(a)
        reports.append(report)
        traces.append(core.trace or [])
    return Replay(reports, traces, mismatches)


def replay_recording(rec: Recording, label: str) -> tuple[Topology, float, Replay]:
    """A recording's topology, horizon and replay (the virtual clock's broadcasts and fault
    records, or each real-time agent's applied copies): ValueError or ProtocolViolation for
    broadcasts no run of the law can give, or a recording cut before every initial broadcast;
    TopologyError (naming ``label``) for a recorded topology that is not one."""
    from etswarm.topology.load import topology_from_document

    topology = topology_from_document(rec.run["topology"], label)
    t_end = float(rec.run["t_end"])
    silence = rec.run.get("max_silence")
    max_silence = None if silence is None else float(silence)
    if rec.run["clock"] == "realtime":
        sums = rec.summaries
        applied = {a: [(str(r[0]), int(r[1]), float(r[2])) for r in s["applied"]] for a, s in sums.items()}
        crashed = {a: float(s["crashed"]) for a, s in sums.items() if s["crashed"] is not None}
        rep = replay_applied(topology, rec.states, applied, t_end, crashed, max_silence)
    else:
        rep = replay(topology, rec.states, t_end, rec.faults, max_silence)
    idle = [a for a, trace in zip(topology.agents, rep.traces, strict=True) if not trace]
    if idle:  # e.g. a real-time summary that never applied a neighbour's initial broadcast
        raise ValueError(f"agent {idle[0]} never began to move")
    return topology, t_end, rep
