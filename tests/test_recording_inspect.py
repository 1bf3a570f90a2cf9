"""`etswarm inspect` like `mcap info` (file size, times, compression, per-topic counts, rates,
schemas and encodings) and compact at any size; the writer's log-time order; the bounds on /log
and on x(t); recordings made before the stable topics still read."""

from __future__ import annotations

import json
import os
from pathlib import Path
from typing import Any

import pytest
from mcap.reader import make_reader

from etswarm.bus.keys import KeyParts
from etswarm.bus.messages import PlanMsg, SummaryMsg
from etswarm.bus.wire import Grant, State
from etswarm.recorder.derived import XInputs
from etswarm.recorder.mcap_io import (
    RECORDING_FORMAT,
    RECORDING_METADATA,
    RUN_METADATA,
    VERIFICATION_METADATA,
    RecordingWriter,
    metadata_text,
    read_recording,
)
from etswarm.recorder.mcap_records import Msg, records
from etswarm.recorder.timeline import Timeline
from etswarm.recorder.verify import verify_counts
from tests.helpers import main_json

pytestmark = pytest.mark.pure

# The keys `inspect --json` had before the stable topics: all kept.
OLD_KEYS = {"recording", "run_id", "topology", "clock", "t_end", "duration_s", "messages", "topics",
            "broadcasts", "total_broadcasts", "control_messages", "rejected", "truncated", "verification",
            "recount", "verification_agrees", "security", "faults", "links"}  # fmt: skip


def _run_document(name: str, t_end: float = 1.0) -> tuple[Any, dict[str, Any]]:
    from etswarm.coordinator.launch import make_run_document
    from etswarm.topology.initial import initial_states
    from etswarm.topology.load import load_document, load_topology

    t = load_topology(name)
    document, _ = load_document(name)
    return t, make_run_document("r", document, t, initial_states(t, 0), t_end)


def _summary(d: int = 3) -> SummaryMsg:
    return SummaryMsg(pid=1, broadcasts=1, trigger_times=[0.0], final_state=[0.0] * d, psi=0.5,
                      saturated_until=0.0, rejected=0, received=0, received_from={}, lateness=[],
                      max_rss_kb=0, rss_anon_kb=0, wall=1.0)  # fmt: skip


def _synthetic_run(path: Path, name: str) -> Path:
    """A recording of a run of ``name`` where every agent broadcast once, answered one grant and
    reported, written through the recorder's own timeline (derived channels included)."""
    topology, run = _run_document(name)
    writer = RecordingWriter(path)
    writer.metadata(RUN_METADATA, {k: metadata_text(v) for k, v in run.items()})
    writer.metadata(RECORDING_METADATA, RECORDING_FORMAT)
    timeline = Timeline(writer, run, topology)
    x0 = run["x0"]
    for k, agent in enumerate(topology.agents):
        timeline.state(agent, State(seq=1, t=0.0, x_hat=x0[agent], wall=1.0), 10**18 + k, 0)
    for k, agent in enumerate(topology.agents):
        grant = Grant(step=k, agent=agent, kind="fire", t=0.5, seq=2, sender=None, wall=1.0)
        timeline.grant(agent, grant, 10**18 + 10**6 + k)
        plan = PlanMsg(cause="state", cause_agent=agent, cause_seq=1, t_next=0.7, wall=1.0)
        timeline.plan(agent, plan.model_dump(), 10**18 + 10**6 + k)
    timeline.rejected(KeyParts("plan", topology.agents[0]), "agent/x/plan", "a bad plan", b"\x00", 10**18)
    for k, agent in enumerate(topology.agents):
        timeline.summary(agent, _summary(), 10**18 + 2 * 10**6 + k)
    agents = topology.agents
    verification = verify_counts(agents, {a: [1] for a in agents}, dict.fromkeys(agents, 1))
    verification.update(rejected=1, complete=True)
    writer.metadata(VERIFICATION_METADATA, {k: metadata_text(v) for k, v in verification.items()
                                            if k != "disagreement"})  # fmt: skip
    timeline.verified(verification, [])
    timeline.derive(None)
    writer.close()
    return path


@pytest.fixture(scope="module")
def big(tmp_path_factory: pytest.TempPathFactory) -> Path:
    return _synthetic_run(tmp_path_factory.mktemp("big") / "rec.mcap", "random-1000")


def test_inspect_of_a_thousand_agents_is_short_with_the_verification_first(
    big: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    """At n = 1000: under 40 lines, the verification first, per-agent topics grouped; --verbose lists all."""
    from etswarm.cli.main import main

    assert main(["inspect", str(big)]) == 0
    lines = capsys.readouterr().out.splitlines()
    assert len(lines) < 40 and max(len(line) for line in lines) < 160, lines
    assert lines[0] == "verification: ok (1000 recorded, 1000 sent), as the messages give"
    assert any(line.strip().startswith("/agent/*/state: 1000 topics") for line in lines)
    summary = "broadcasts: 1000 from 1000 agents; per agent min 1, median 1, max 1"
    assert any(line.startswith(summary) for line in lines)
    assert main(["inspect", str(big), "--verbose"]) == 0
    verbose = capsys.readouterr().out.splitlines()
    assert sum(line.strip().startswith("/agent/") for line in verbose) >= 5000


def test_inspect_json_says_what_mcap_info_says_of_the_file(
    big: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    """Size, compression, counts, times, schemas, encodings as os.stat and mcap summary say; old keys kept."""
    info = main_json(capsys, ["inspect", str(big), "--json"])
    assert set(info) >= OLD_KEYS
    with big.open("rb") as f:
        summary = make_reader(f, validate_crcs=True).get_summary()
    assert info["file_bytes"] == os.stat(big).st_size
    chunks = summary.chunk_indexes
    assert info["compression"] == {"zstd": {
        "chunks": len(chunks), "compressed_bytes": sum(c.compressed_size for c in chunks),
        "uncompressed_bytes": sum(c.uncompressed_size for c in chunks)}}  # fmt: skip
    stats = summary.statistics
    assert info["messages"] == stats.message_count
    assert info["sim_start_s"] == stats.message_start_time / 1e9 and info["sim_end_s"] == 1.0
    assert info["duration_s"] == (stats.message_end_time - stats.message_start_time) / 1e9
    for channel in summary.channels.values():
        row = info["channels"][channel.topic]
        schema = summary.schemas[channel.schema_id]
        assert row["messages"] == stats.channel_message_counts[channel.id]
        assert (row["schema"], row["schema_encoding"], row["message_encoding"]) == (
            schema.name, schema.encoding, channel.message_encoding)
        assert row["rate_hz"] == pytest.approx(row["messages"] / info["duration_s"])
    group = info["topic_groups"]["/agent/*/state"]
    assert group["topics"] == 1000 and group["messages"] == 1000 and group["schema"] == "etswarm.StateMsg"
    assert info["x_records"] > 0 and info["log"]["warning"] == 1 and info["stable_topics"]


def test_the_writer_orders_each_chunk_by_log_time(tmp_path: Path) -> None:
    """Sorted out (ties as added); a full flush writes all held, a partial one keeps the newest time."""
    path = tmp_path / "w.mcap"
    writer = RecordingWriter(path)
    for k, log in enumerate([5, 3, 3, 9, 1]):
        writer.add("/t", "rejected", {"error": str(k), "size": 0, "head_hex": ""}, log, k, 0)
    writer.flush()
    flushed = path.read_bytes()
    writer.add("/t", "rejected", {"error": "late", "size": 0, "head_hex": ""}, 0, 9, 0)
    writer.close()
    with path.open("rb") as f:
        read = make_reader(f).iter_messages(log_time_order=False)
        got = [(m.log_time, json.loads(m.data)["error"]) for _, _, m in read]
    assert got == [(1, "4"), (3, "1"), (3, "2"), (5, "0"), (9, "3"), (0, "late")]
    cut = tmp_path / "cut.mcap"
    cut.write_bytes(flushed)  # the file as a crash just after the flush leaves it: no footer
    assert sum(isinstance(r, Msg) for r in records(cut)) == 5
    partial = RecordingWriter(tmp_path / "p.mcap")
    for k, log in enumerate([7, 2, 7]):
        partial.add("/t", "rejected", {"error": str(k), "size": 0, "head_hex": ""}, log, k, 0)
    partial.flush(full=False)  # the newest time (7) waits for the next chunk: a late 5 still fits
    partial.add("/t", "rejected", {"error": "late", "size": 0, "head_hex": ""}, 5, 3, 0)
    partial.close()
    logs = [r.log_time for r in records(tmp_path / "p.mcap") if isinstance(r, Msg)]
    assert logs == [2, 5, 7, 7]


def test_refusals_on_the_log_are_bounded_and_each_is_on_its_channel(tmp_path: Path) -> None:
    """150 refusals: all on /agent/1/state/rejected, the first 100 on /log, then one line for the rest."""
    _, run = _run_document("paper-g1")
    writer = RecordingWriter(tmp_path / "r.mcap")
    timeline = Timeline(writer, run, None, "not wanted here")
    for k in range(150):
        timeline.rejected(KeyParts("state", "1"), "agent/1/state", f"bad {k}", b"xy", 10**18)
    writer.close()
    rec = read_recording(tmp_path / "r.mcap")
    assert rec.topic_counts["/agent/1/state/rejected"] == 150 and rec.rejected == 150
    assert rec.log_levels == {2: 1, 3: 1 + 100 + 1}  # the start; no topology; 100 refusals; the rest


def test_x_t_is_bounded_and_the_log_says_why_when_it_is_not_written() -> None:
    """Past its limit the replay's inputs are dropped and no x(t) is derived; one line says why."""
    from etswarm.topology import load_topology

    inputs = XInputs(load_topology("paper-g1"), realtime=False, limit=10)
    for seq in range(1, 12):
        inputs.state("1", seq, 0.01 * seq, [0.0, 0.0, 0.0])
    result = inputs.derive(1.0, None)
    assert not result.ok and not result.records and not inputs.states
    assert result.line == "x(t) not derived: more than 10 broadcasts, fault records and applied copies to " \
                          "replay, over the limit of 10"


def test_a_recording_made_before_the_stable_topics_still_reads(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    """Run id in every topic, JSON metadata, receive log times: inspect verifies it and says it is older."""
    topology, run = _run_document("paper-g1")
    path = tmp_path / "old.mcap"
    writer = RecordingWriter(path)
    writer.metadata(RUN_METADATA, {k: json.dumps(v) for k, v in run.items()})
    for k, agent in enumerate(topology.agents):
        msg = {"seq": 1, "t": 0.0, "x_hat": run["x0"][agent], "wall": 1.0}
        writer.add(f"etswarm/r/agent/{agent}/state", "state", msg, 10**18 + k, 10**18, 1)
        summary = _summary().model_dump()
        writer.add(f"etswarm/r/agent/{agent}/summary", "summary", summary, 2 * 10**18, 10**18, 0)
    crash = {"receiver": "2", "kind": "crash", "sender": None, "seq": 0, "t": 0.5, "wall": 1.0}
    writer.add("etswarm/r/faults", "fault", crash, 2 * 10**18, 10**18, 0)
    ok = {"ok": True, "recorded_broadcasts": 5, "sent_broadcasts": 5}
    writer.metadata(VERIFICATION_METADATA, {k: json.dumps(v) for k, v in ok.items()})
    writer.close()
    info = main_json(capsys, ["inspect", str(path), "--json"])
    assert info["verification_agrees"] and info["total_broadcasts"] == 5 and info["faults"]["crash"] == 1
    assert not info["stable_topics"] and info["sim_start_s"] is None and info["duration_s"] == 10**9
    from etswarm.cli.main import main

    assert main(["inspect", str(path)]) == 0
    out = capsys.readouterr().out
    assert out.startswith("verification: ok (5 recorded, 5 sent)") and "an older recording" in out
