"""Faults (DESIGN section 7) on the exact clock and on the virtual clock over an in-memory bus."""

from __future__ import annotations

import itertools
import math
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings

from etswarm.coordinator.simulate import SimulationResult, simulate
from etswarm.coordinator.summary import build_summary, consensus_error
from etswarm.faults.parse import parse_fault_plan
from etswarm.faults.plan import FaultPlan
from etswarm.recorder.mcap_io import read_recording
from etswarm.recorder.replay import replay
from etswarm.topology import Topology, load_topology
from etswarm.topology.initial import initial_states
from tests.helpers import main_error
from tests.strategies import idle_fault_plans
from tests.swarm_threads import run_in_threads

pytestmark = pytest.mark.threads

PAPER = load_topology("paper-g1")


def _plan(doc: dict[str, Any], t: Topology = PAPER, clock: str = "exact") -> FaultPlan:
    return parse_fault_plan(doc, agents=t.agents, horizon=t.horizon, clock=clock)


def _simulate(t: Topology, plan: FaultPlan, t_end: float, **kw: Any) -> SimulationResult:
    return simulate(t, initial_states(t, 0), t_end, faults=plan, crashes=plan.crashes, **kw)


def _summary(t: Topology, r: SimulationResult) -> dict[str, Any]:
    return build_summary(t, "exact", r.t_end, r.reports, links=r.links)


def _link(summary: dict[str, Any], frm: str, to: str) -> dict[str, int]:
    return next(row for row in summary["links"] if row["from"] == frm and row["to"] == to)


def _virtual(t: Topology, plan: FaultPlan, t_end: float, tmp_path: Path, **kw: Any) -> dict[str, Any]:
    outcome, _, verification = run_in_threads(
        t, initial_states(t, 0), t_end, tmp_path / "rec.mcap", faults=plan, **kw
    )
    from etswarm.coordinator.launch import links_of

    assert verification is not None and verification["ok"]
    return build_summary(t, "virtual", t_end, outcome.reports, links=links_of(t, outcome))


def _same_run(a: dict[str, Any], b: dict[str, Any]) -> None:
    for key in ("trigger_times", "final_state", "links", "crashed", "keepalives", "broadcasts"):
        assert a[key] == b[key], key


def test_a_partition_from_t1_cuts_the_link_and_nothing_else(tmp_path: Path) -> None:
    """drop 1.0 on 1 -> 2 from t = 1: 2 applies none of 1's later copies; both clocks agree."""
    plan = _plan({"links": [{"from": "1", "to": "2", "drop": 1.0, "window": [1.0, 3.0]}]})
    r = _simulate(PAPER, plan, 3.0)
    summary = _summary(PAPER, r)
    times_1 = summary["trigger_times"]["1"]
    row = _link(summary, "1", "2")
    assert row["sent"] == len(times_1)
    assert row["delivered"] == sum(t < 1.0 for t in times_1)
    assert row["dropped"] == sum(t >= 1.0 for t in times_1) > 0
    others = [x for x in summary["links"] if (x["from"], x["to"]) != ("1", "2")]
    assert all(x["delivered"] == x["sent"] and x["dropped"] == 0 for x in others)
    virtual = _virtual(PAPER, plan, 3.0, tmp_path)
    _same_run(virtual, summary)
    rec = read_recording(tmp_path / "rec.mcap")
    assert rec.broadcasts["1"] == len(times_1)  # the recorder still counts every broadcast of 1
    drops = [m for m in rec.faults if m["kind"] == "drop"]
    assert len(drops) == row["dropped"] and {(m["sender"], m["receiver"]) for m in drops} == {("1", "2")}


def test_seeded_drops_and_delays_repeat_exactly_and_the_virtual_clock_agrees(tmp_path: Path) -> None:
    """30% drops with uniform delays: two runs are identical, and the virtual run equals simulate."""
    rule = {"from": "*", "to": "*", "drop": 0.3, "delay": {"uniform": [0, 0.05]}}
    plan = _plan({"seed": 3, "links": [rule]})
    first = _summary(PAPER, _simulate(PAPER, plan, 2.0))
    again = _summary(PAPER, _simulate(PAPER, plan, 2.0))
    assert first == again
    assert sum(x["dropped"] for x in first["links"]) > 0 and sum(x["delayed"] for x in first["links"]) > 0
    _same_run(_virtual(PAPER, plan, 2.0, tmp_path), first)


def test_report_replays_what_each_receiver_applied(tmp_path: Path) -> None:
    """The recording's broadcasts and fault records, replayed, give every final state exactly."""
    rule = {"from": "*", "to": "*", "drop": 0.3, "delay": {"exponential": 0.05}}
    plan = _plan({"seed": 4, "links": [rule], "agents": [{"agent": "2", "crash": 1.0}]})
    summary = _virtual(PAPER, plan, 2.0, tmp_path)
    rec = read_recording(tmp_path / "rec.mcap")
    t = load_topology("paper-g1", {"horizon": 2.0})
    rep = replay(t, rec.states, 2.0, rec.faults)
    assert rep.mismatches == 0
    assert {r.agent: r.final_state for r in rep.reports} == summary["final_state"]
    assert {r.agent: r.crashed for r in rep.reports if r.crashed is not None} == {"2": 1.0}
    assert sum(m["kind"] == "stale" for m in rec.faults) == sum(x["stale"] for x in summary["links"]) > 0


def test_a_constant_delay_applies_every_copy_at_its_stamp_plus_the_delay(tmp_path: Path) -> None:
    """--delay d: every copy after set-up is applied at exactly stamp + d, on both clocks."""
    d = 0.01
    plan = _plan({"links": [{"from": "*", "to": "*", "delay": {"constant": d}}]})
    r = _simulate(PAPER, plan, 1.5)
    stamp = {(b.agent, b.seq): b.t for b in r.broadcasts}
    assert r.delayed_applied and not r.stale
    assert all(t_apply == stamp[(s, q)] + d for t_apply, _, s, q in r.delayed_applied)
    summary = _summary(PAPER, r)
    assert all(x["delayed"] == x["sent"] - 1 for x in summary["links"])  # all but the initial one
    _same_run(_virtual(PAPER, plan, 1.5, tmp_path), summary)
    rec = read_recording(tmp_path / "rec.mcap")
    delays = [m for m in rec.faults if m["kind"] == "delay"]
    assert len(delays) == sum(x["delayed"] for x in summary["links"])
    assert all(m["t_apply"] == m["t"] + d for m in delays)


def test_a_delay_that_reorders_copies_makes_the_older_one_stale() -> None:
    """Exponential delays overtake each other: an older copy arriving after a newer one is discarded."""
    plan = _plan({"seed": 1, "links": [{"from": "*", "to": "*", "delay": {"exponential": 0.1}}]})
    r = _simulate(PAPER, plan, 3.0)
    summary = _summary(PAPER, r)
    assert sum(x["stale"] for x in summary["links"]) == len(r.stale) > 0
    applied: dict[tuple[str, str], list[tuple[float, int]]] = {}
    for t_apply, receiver, sender, seq in r.delayed_applied:
        applied.setdefault((receiver, sender), []).append((t_apply, seq))
    for t_stale, receiver, sender, seq in r.stale:  # a newer copy of that sender came first
        assert any(t <= t_stale and q > seq for t, q in applied[(receiver, sender)])
    for rows in applied.values():  # and what was applied never goes back in seq
        seqs = [q for _, q in sorted(rows)]
        assert seqs == sorted(seqs)


def test_a_crash_freezes_the_agent_and_the_run_goes_on(tmp_path: Path) -> None:
    """Agent 5 crashes at t = 2: it broadcasts nothing after, neighbours keep its last copy."""
    plan = _plan({"agents": [{"agent": "5", "crash": 2.0}]}, clock="virtual")
    r = _simulate(PAPER, plan, 4.0)
    summary = _summary(PAPER, r)
    assert summary["crashed"] == {"5": 2.0}
    assert max(summary["trigger_times"]["5"]) < 2.0
    assert max(summary["trigger_times"]["1"]) > 3.0  # the others go on
    survivors = [a for a in PAPER.agents if a != "5"]
    states = np.array([summary["final_state"][a] for a in survivors])
    alive = [PAPER.index(a) for a in survivors]
    assert summary["consensus_error"] == consensus_error(PAPER, states, alive)
    assert _link(summary, "5", "1")["delivered"] == len(summary["trigger_times"]["5"])
    _same_run(_virtual(PAPER, plan, 4.0, tmp_path), summary)


def test_keepalives_bound_the_silence_and_are_counted(tmp_path: Path) -> None:
    """--max-silence T: no agent is silent longer than T, keepalives counted apart; clocks agree."""
    plan = _plan({"links": [{"from": "*", "to": "*", "drop": 0.5}]})
    r = _simulate(PAPER, plan, 3.0, max_silence=0.2)
    summary = _summary(PAPER, r)
    for a in PAPER.agents:
        times = summary["trigger_times"][a]
        gaps = [b - a_ for a_, b in itertools.pairwise(times)]
        assert max(gaps) <= 0.2 + 1e-12 and 3.0 - times[-1] <= 0.2 + 1e-12
    # A keepalive fires exactly max_silence after the broadcast before it (a law trigger landing on
    # that very float would count as a trigger; none does here).
    by_gap = {a: sum(b == a_ + 0.2 for a_, b in itertools.pairwise(summary["trigger_times"][a]))
              for a in PAPER.agents}  # fmt: skip
    assert summary["keepalives"] == by_gap and sum(by_gap.values()) > 0
    _same_run(_virtual(PAPER, plan, 3.0, tmp_path, max_silence=0.2), summary)


def test_without_faults_the_gauge_average_does_not_drift() -> None:
    """The paper's Remark: on a leaderless network the gauge average is invariant after T_sf."""
    summary = _summary(PAPER, simulate(PAPER, initial_states(PAPER, 0)))
    assert summary["t_sf"] > 0 and summary["gauge_drift"] < 1e-12
    half = _plan({"links": [{"from": "*", "to": "*", "drop": 0.5}]})
    dropped = _summary(PAPER, _simulate(PAPER, half, 6.0))
    assert dropped["gauge_drift"] > 1e-6  # faults break the symmetry


@settings(max_examples=25, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(idle_fault_plans(PAPER.agents, PAPER.horizon))
def test_a_plan_of_idle_rules_changes_nothing(doc: dict[str, Any]) -> None:
    """Rules with drop 0 and no delay: the fault path gives the plan-free run, bit for bit."""
    plain = simulate(PAPER, initial_states(PAPER, 0), 1.0)
    faulty = _simulate(PAPER, _plan(doc), 1.0)
    assert [b for b in faulty.broadcasts] == plain.broadcasts
    assert [r.final_state for r in faulty.reports] == [r.final_state for r in plain.reports]
    assert faulty.links == plain.links


@pytest.mark.parametrize(
    ("argv", "needle"),
    [
        (["--drop", "1.5"], "--drop: 1.5 is outside [0, 1]"),
        (["--delay", "-1"], "--delay: -1.0 is negative"),
        (["--max-silence", "0"], "argument --max-silence: must be a positive number of sim seconds, got '0'"),
        (["--max-silence", "nan"], "got 'nan'"),
        (["--faults", "{dir}/unknown.yaml"], "unknown agent '9'"),
        (["--faults", "{dir}/pause.yaml"], "pausing needs the realtime clock"),
        (["--faults", "{dir}/window.yaml"], "outside the run"),
        (["--faults", "{dir}/inverted.yaml"], "inverted"),
        (["--faults", "{dir}/crash.yaml"], "unknown agent 'x'"),
        (["--faults", "{dir}/notyaml.yaml"], "not valid YAML"),
        (["--faults", "{dir}/missing.yaml"], "missing.yaml"),
    ],
)
@pytest.mark.parametrize("command", ["simulate", "run"])
def test_bad_fault_plans_are_one_line_and_exit_2(
    command: str, argv: list[str], needle: str, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    """Each bad plan or flag: one line on stderr naming it, exit 2, nothing started or written."""
    files = {
        "unknown.yaml": "links: [{from: '9', to: '*', drop: 0.5}]\n",
        "pause.yaml": "agents: [{agent: '3', pause: [1.0, 0.5]}]\n",
        "window.yaml": "links: [{from: '*', to: '*', drop: 0.5, window: [1.0, 60.0]}]\n",
        "inverted.yaml": "links: [{from: '*', to: '*', delay: {uniform: [0.2, 0.1]}}]\n",
        "crash.yaml": "agents: [{agent: x, crash: 1.0}]\n",
        "notyaml.yaml": "links: [{from: \n",
    }
    for name, text in files.items():
        (tmp_path / name).write_text(text)
    args = [a.replace("{dir}", str(tmp_path)) for a in argv]
    out = tmp_path / "out"
    main_error(capsys, [command, "paper-g1", *args, "--out", str(out)], needle)
    assert not out.exists()


def test_the_fault_line_says_what_happened(capsys: pytest.CaptureFixture[str]) -> None:
    """simulate with a plan prints dropped, delayed, stale and crashed counts on one line."""
    from etswarm.cli.main import main

    assert main(["simulate", "paper-g1", "--drop", "0.2", "--delay", "0.01", "--t-end", "2"]) == 0
    line = next(x for x in capsys.readouterr().out.splitlines() if x.startswith("faults:"))
    assert "dropped" in line and "delayed" in line and "stale" in line and "crashed: none" in line
    assert not math.isnan(float(line.rsplit(" ", 1)[1]))
