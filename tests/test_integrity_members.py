"""One member lying on its own keys, in-process (coordinator, agents and recorder over a
MemoryBus): every forgery is refused and counted, or detected, or stays in the liar's own rows.

The forger is a node of the bus publishing on agent 1's keys (what agent 1's credentials allow
in a secure run). It subscribes before the agents do, so at ``control`` stop its forgery is
delivered before agent 1's own summary.
"""

from __future__ import annotations

import json
import threading
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import msgpack
import pytest
from mcap.reader import make_reader

from etswarm.agents.node import AgentNode, CoordinatorLost
from etswarm.bus.keys import RunKeys
from etswarm.bus.transport import MemoryBus
from etswarm.coordinator.launch import make_run_document
from etswarm.coordinator.realtime import RealtimeCoordinator
from etswarm.coordinator.request import RunRequest
from etswarm.coordinator.simulate import simulate
from etswarm.coordinator.spec import CoordinatorOutcome, Waits
from etswarm.coordinator.virtual import VirtualCoordinator
from etswarm.faults.plan import FaultPlan
from etswarm.recorder.mcap_io import Recording, read_recording
from etswarm.recorder.node import RecorderNode
from etswarm.recorder.replay import replay
from etswarm.recorder.topics import rejected_topic
from etswarm.topology import load_topology
from etswarm.topology.initial import initial_states
from etswarm.topology.load import effective_document, load_document

pytestmark = pytest.mark.threads

PAPER = load_topology("paper-g1")
X0 = initial_states(PAPER, 0)
RUN = "attacked"
KEYS = RunKeys(RUN)
Publish = Callable[[str, Any], None]  # (key, message as a dict): msgpack'd onto the bus


@dataclass
class Attacked:
    outcome: CoordinatorOutcome
    verification: dict[str, Any]
    recording: Recording
    states_of_1: list[int] = field(default_factory=list)

    def rejected_on(self, key: str) -> int:
        """Messages refused on ``key`` (on its topic's ``/rejected`` channel)."""
        parts = KEYS.parse(key)
        assert parts is not None, key
        return self.recording.topic_counts[rejected_topic(parts)]


def _summary(broadcasts: int, d: int = 3, **extra: Any) -> dict[str, Any]:
    """A summary in its schema and the network's dimension, claiming ``broadcasts`` (with as many
    trigger times, up to a thousand)."""
    times = [0.001 * k for k in range(min(broadcasts, 1000))]
    return {"pid": 1, "broadcasts": broadcasts, "trigger_times": times,
            "final_state": [9.0] * d, "psi": 0.5, "saturated_until": 0.0, "rejected": 0, "received": 0,
            "received_from": {}, "lateness": [], "max_rss_kb": 1, "rss_anon_kb": 1, "wall": 1.0,
            **extra}  # fmt: skip


def run_attacked(
    tmp_path: Path,
    *,
    mid: Callable[[Publish], None] | None = None,
    at_stop: Callable[[Publish, int], None] | None = None,
    t_end: float = 1.0,
    faults: FaultPlan | None = None,
    realtime: bool = False,
    mid_seq: int = 3,
) -> Attacked:
    """A run of paper-g1 with forgeries on agent 1's keys: ``mid`` once agent 1 broadcast seq
    ``mid_seq``, ``at_stop`` on ``control`` stop (with agent 1's broadcasts so far)."""
    broker = MemoryBus()
    document, _ = load_document(PAPER.source)
    clock = "realtime" if realtime else "virtual"
    doc = make_run_document(RUN, effective_document(document, {"horizon": t_end}), PAPER, X0, t_end, faults,
                            clock=clock)  # type: ignore[arg-type]  # fmt: skip
    coord_node = broker.node()
    spec = RunRequest(RUN, PAPER, X0, t_end, faults, None, doc)
    waits = Waits(join=10, step=10)
    coord = (RealtimeCoordinator(coord_node, spec, waits=waits, expect_recorder=True) if realtime
             else VirtualCoordinator(coord_node, spec, waits=waits, expect_recorder=True))  # fmt: skip
    coord.serve()
    forger = broker.node()
    seen: list[int] = []

    def publish(key: str, msg: Any) -> None:
        forger.publish(key, msgpack.packb(msg))

    def on_state(key: str, payload: bytes) -> None:
        seen.append(msgpack.unpackb(payload)["seq"])
        if mid is not None and seen[-1] == mid_seq:
            mid(publish)

    def on_control(key: str, payload: bytes) -> None:
        if at_stop is not None and msgpack.unpackb(payload)["kind"] == "stop":
            at_stop(publish, len(seen))

    forger.subscribe(KEYS.state("1"), on_state)
    forger.subscribe(KEYS.control, on_control)
    errors: list[BaseException] = []
    verification: dict[str, Any] = {}
    path = tmp_path / "rec.mcap"

    def agent_main(a: str) -> None:
        node = broker.node()
        try:
            AgentNode(node, RUN, a, config_timeout=5, kill=node.close).run()
        except BaseException as exc:
            errors.append(exc)
        finally:
            node.close()

    def recorder_main() -> None:
        try:
            verification.update(RecorderNode(broker.node(), RUN, path, finish_timeout=5).run())
        except BaseException as exc:
            errors.append(exc)

    threads = [threading.Thread(target=agent_main, args=(a,), daemon=True) for a in PAPER.agents]
    threads.append(threading.Thread(target=recorder_main, daemon=True))
    for th in threads:
        th.start()
    try:
        outcome = coord.run()
    finally:
        coord_node.close()
        for th in threads:
            th.join(timeout=10)
    assert not [e for e in errors if not isinstance(e, CoordinatorLost)], errors
    return Attacked(outcome, verification, read_recording(path), seen)


def _exact(t_end: float = 1.0, faults: FaultPlan | None = None) -> dict[str, list[float]]:
    crashes = faults.crashes if faults is not None else ()
    r = simulate(PAPER, X0, t_end, faults=faults, crashes=crashes)
    return {rep.agent: rep.trigger_times for rep in r.reports}


def _verified(run: Attacked) -> None:
    """The run verified, by the recorder and against the coordinator's summaries."""
    report = run.outcome.recorder_report
    assert report is not None and report["ok"] and report["disagreement"] is None, report
    total = sum(s.broadcasts for s in run.outcome.summaries.values())
    assert report["recorded_broadcasts"] == report["sent_broadcasts"] == total
    assert run.recording.verification is not None and run.recording.verification["ok"]


@pytest.mark.parametrize("wall", [1e300, -1.0, 2e10])
def test_a_wall_time_outside_mcap_is_refused_and_counted_never_recorded(wall: float, tmp_path: Path) -> None:
    """A plan, fault, state and summary message stamped with ``wall`` 1e300, -1 or 2e10 (they
    killed the recorder: int(wall * 1e9) into MCAP's unsigned 64 bits): refused and counted."""

    def forge(publish: Publish) -> None:
        plan = {"cause": "state", "cause_agent": "1", "cause_seq": 3, "t_next": 0.5, "wall": wall}
        publish(KEYS.plan("1"), plan)
        publish(KEYS.fault("1"), {"kind": "drop", "sender": "2", "seq": 2, "t": 0.1, "wall": wall})
        publish(KEYS.state("1"), {"seq": 4, "t": 0.3, "x_hat": [0.0, 0.0, 0.0], "wall": wall})
        publish(KEYS.summary("1"), _summary(3, wall=wall))

    run = run_attacked(tmp_path, mid=forge)
    _verified(run)
    assert run.outcome.reports and {r.agent: r.trigger_times for r in run.outcome.reports} == _exact()
    for kind in ("plan", "fault", "state", "summary"):
        assert run.rejected_on(f"etswarm/{RUN}/agent/1/{kind}") == 1, kind
    assert run.verification["rejected"] == 4 and not run.recording.faults


def test_a_summary_forged_mid_run_is_refused_by_coordinator_and_recorder_alike(tmp_path: Path) -> None:
    """The reviewer's attack: a well-formed summary of 384 broadcasts in the middle of the run.
    Neither takes it (a summary before the stop); both take agent 1's own: verified."""
    run = run_attacked(tmp_path, mid=lambda publish: publish(KEYS.summary("1"), _summary(384)))
    _verified(run)
    assert run.outcome.summaries["1"].broadcasts == len(_exact()["1"]) == run.recording.broadcasts["1"]
    assert run.rejected_on(KEYS.summary("1")) == 1
    assert run.recording.summaries["1"]["broadcasts"] == run.outcome.summaries["1"].broadcasts


@pytest.mark.parametrize(
    "forged",
    [
        _summary(2**32 - 1),  # a count no trigger times back (it made the recorder build 1..N)
        _summary(13, d=2),  # the wrong dimension (it crashed the launcher with a numpy error)
        _summary(13) | {"since_saturation": [[0.5, 1.0]]},
        _summary(13) | {"crashed": 0.5},  # a crash nobody planned
    ],
    ids=["2**32-1", "dimension", "since_saturation", "crash"],
)
def test_a_summary_out_of_shape_at_the_stop_is_refused_and_the_agents_own_taken(
    forged: dict[str, Any], tmp_path: Path
) -> None:
    """Delivered before agent 1's own summary, at the stop: refused at the edge by both."""
    run = run_attacked(tmp_path, at_stop=lambda publish, _n: publish(KEYS.summary("1"), forged))
    _verified(run)
    assert run.outcome.summaries["1"].final_state != [9.0] * 3
    assert run.rejected_on(KEYS.summary("1")) == 1 and not run.outcome.crashed


@pytest.mark.parametrize("same_count", [False, True])
def test_a_well_formed_lie_after_the_stop_is_detected_or_stays_in_its_own_rows(
    same_count: bool, tmp_path: Path
) -> None:
    """Agent 1's forged summary arrives first after the stop, so both take it. A wrong count
    fails the verification naming agent 1; the right count with a made-up final state is a
    faulty agent: only agent 1's row says so, every other agent's is the run's."""

    def forge(publish: Publish, broadcasts: int) -> None:
        publish(KEYS.summary("1"), _summary(broadcasts if same_count else broadcasts + 371))

    run = run_attacked(tmp_path, at_stop=forge)
    taken = run.outcome.summaries["1"]
    assert taken.final_state == [9.0] * 3 and run.recording.summaries["1"]["final_state"] == [9.0] * 3
    assert run.rejected_on(KEYS.summary("1")) == 1  # agent 1's own, second: refused by both
    exact = simulate(PAPER, X0, 1.0)
    for rep in exact.reports[1:]:
        assert run.outcome.summaries[rep.agent].final_state == rep.final_state
    if same_count:
        _verified(run)
        return
    report = run.outcome.recorder_report
    assert report is not None and report["ok"] is False and not run.verification["ok"]
    n = len(exact.reports[0].trigger_times)
    assert report["disagreement"].startswith(f"agent '1': {n} recorded, {n + 371} sent (371 missing); ")
    assert report["recorded_broadcasts"] != sum(s.broadcasts for s in run.outcome.summaries.values())


def test_a_state_beyond_the_horizon_is_refused_by_the_recorder_as_by_the_receivers(tmp_path: Path) -> None:
    """t = 1e300 with a high seq: the neighbours refuse it (beyond the horizon), and now the
    recorder too, so agent 1's next genuine broadcasts are still counted: verified."""
    forged = {"seq": 10**6, "t": 1e300, "x_hat": [9.0, 9.0, 9.0], "wall": 1.0}
    run = run_attacked(tmp_path, mid=lambda publish: publish(KEYS.state("1"), forged))
    _verified(run)
    assert {r.agent: r.trigger_times for r in run.outcome.reports} == _exact()
    assert run.rejected_on(KEYS.state("1")) == 1
    assert run.outcome.summaries["2"].rejected == run.outcome.summaries["5"].rejected == 1


def test_twenty_thousand_forged_fault_records_claim_at_most_one_per_copy(tmp_path: Path) -> None:
    """Agent 1 floods its own fault key: drops of copies from 2 and 5 with seqs up to 10,000,
    each twice, and a crash. The recording keeps at most one drop per copy its neighbours
    really sent; the rest are refused and counted; the verification is untouched."""

    def flood(publish: Publish) -> None:
        for k in range(20_000):
            sender, seq = ("2", "5")[k % 2], 2 + (k // 2) % 10_000
            publish(KEYS.fault("1"), {"kind": "drop", "sender": sender, "seq": seq, "t": 0.2, "wall": 1.0})
        publish(KEYS.fault("1"), {"kind": "crash", "sender": None, "seq": 0, "t": 0.5, "wall": 1.0})

    run = run_attacked(tmp_path, mid=flood)
    _verified(run)
    drops = [(m["receiver"], m["sender"], m["seq"]) for m in run.recording.faults]
    assert len(drops) == len(set(drops)) and all(r == "1" for r, _, _ in drops)
    for sender in ("2", "5"):
        seqs = {q for _, s, q in drops if s == sender}
        assert seqs and seqs <= set(range(2, run.recording.broadcasts[sender] + 1))
    assert run.rejected_on(KEYS.fault("1")) == 20_001 - len(drops)
    assert run.verification["rejected"] == 20_001 - len(drops)
    # The lies stay in agent 1's rows: replaying the recording, only agent 1's broadcasts disagree.
    rep = replay(PAPER, run.recording.states, 1.0, run.recording.faults)
    assert rep.mismatches <= run.recording.broadcasts["1"] - 1
    for mine, theirs in zip(rep.reports[1:], run.outcome.reports[1:], strict=True):
        assert mine.final_state == theirs.final_state
    meta = _faults_metadata(tmp_path / "rec.mcap")  # the recording says what fault records are
    assert "claims of the receiver" in meta["note"] and meta["refused"] == 20_001 - len(drops)
    n2 = len({q for _, s, q in drops if s == "2"})
    assert f"2 -> 1: {n2} drop records, its summary says 0 dropped" in meta["unlike_summaries"]


def _faults_metadata(path: Path) -> dict[str, Any]:
    with path.open("rb") as f:
        meta = {m.name: m.metadata for m in make_reader(f).iter_metadata()}
    return {k: v if k == "note" else json.loads(v) for k, v in meta["etswarm.faults"].items()}  # note: plain


def test_an_honest_run_with_faults_keeps_every_fault_record_and_they_agree_with_the_summaries(
    tmp_path: Path,
) -> None:
    """Drops, delays (some overtaken: stale) and a crash: no record refused, none held back."""
    from etswarm.faults.parse import parse_fault_plan

    doc = {"seed": 4, "links": [{"from": "*", "to": "*", "drop": 0.2, "delay": {"uniform": [0.0, 0.1]}}],
           "agents": [{"agent": "4", "crash": 0.6}]}  # fmt: skip
    plan = parse_fault_plan(doc, agents=PAPER.agents, horizon=1.0, clock="virtual")
    run = run_attacked(tmp_path, faults=plan)
    _verified(run)
    kinds = {m["kind"] for m in run.recording.faults}
    assert kinds == {"drop", "delay", "stale", "crash"} and run.verification["rejected"] == 0
    meta = _faults_metadata(tmp_path / "rec.mcap")
    assert meta["refused"] == 0 and meta["recorded"] == len(run.recording.faults)
    assert meta["unlike_summaries"] == []


def test_a_crash_summary_before_its_crash_is_refused_and_the_real_one_taken(tmp_path: Path) -> None:
    """Agent 5 crashes at 0.5 by the plan. Its crash summary, forged at agent 1's third
    broadcast (t = 0.16), is refused by both (its crash is not granted yet); the one it sends
    at its crash is taken. (The forgery is on agent 5's key: a member forging its own crash.)"""
    plan = FaultPlan(crashes=(("5", 0.5),))
    forged = _summary(3, crashed=0.5)
    run = run_attacked(tmp_path, faults=plan, mid=lambda publish: publish(KEYS.summary("5"), forged))
    _verified(run)
    assert run.outcome.crashed == {"5": 0.5}
    assert {r.agent: r.trigger_times for r in run.outcome.reports} == _exact(faults=plan)
    assert run.rejected_on(KEYS.summary("5")) == 1
    assert [m["kind"] for m in run.recording.faults] == ["crash"]


def test_on_the_real_time_clock_a_summary_before_the_horizon_is_refused(tmp_path: Path) -> None:
    """Real time, where agents report at their own horizon: a forged summary at agent 1's
    third broadcast (far from the horizon) is refused by both; the run verifies."""
    run = run_attacked(tmp_path, realtime=True, t_end=2.0,
                       mid=lambda publish: publish(KEYS.summary("1"), _summary(384)))  # fmt: skip
    _verified(run)
    assert run.rejected_on(KEYS.summary("1")) == 1
    assert run.outcome.summaries["1"].broadcasts == run.recording.broadcasts["1"] != 384


@pytest.mark.parametrize("seq", [10**6, 5, 2, 0], ids=["far-ahead", "skips-one", "goes-back", "zero"])
def test_a_state_whose_seq_is_not_the_next_is_agent_1s_violation_and_stalls_nobody(
    seq: int, tmp_path: Path
) -> None:
    """A state on agent 1's key whose seq skips ahead (10^6, or 5 after 3) or goes back (2, 0),
    within the horizon and ahead of every receiver's time: refused and counted by the receivers
    and the recorder as agent 1's, and the run goes on as if it had never been sent (it used
    to stall with "no answer ... from agent(s) 2, 5", the honest ones)."""
    forged = {"seq": seq, "t": 0.95, "x_hat": [9.0, 9.0, 9.0], "wall": 1.0}
    run = run_attacked(tmp_path, mid=lambda publish: publish(KEYS.state("1"), forged))
    _verified(run)
    assert {r.agent: r.trigger_times for r in run.outcome.reports} == _exact()
    assert run.rejected_on(KEYS.state("1")) == 1
    assert run.outcome.summaries["2"].rejected == run.outcome.summaries["5"].rejected == 1
