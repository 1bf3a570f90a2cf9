"""Recordings that follow MCAP's conventions (docs/design.md, The recording): stable topics, log
time = sim time, publish time = receive time, derived x(t) channels, foxglove.Log, every message
matching its schema, read back by the mcap library with its CRCs validated."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import pytest
from mcap.reader import make_reader

from etswarm.coordinator.simulate import simulate
from etswarm.faults.parse import parse_fault_plan
from etswarm.recorder.live import fault_time
from etswarm.recorder.topics import sim_ns
from etswarm.topology import load_topology
from etswarm.topology.initial import initial_states
from tests.jsonschema_check import errors
from tests.swarm_threads import run_in_threads

pytestmark = pytest.mark.threads

PAPER = load_topology("paper-g1")
PLAN = {"seed": 4, "links": [{"from": "*", "to": "*", "drop": 0.2, "delay": {"uniform": [0.0, 0.1]}}],
        "agents": [{"agent": "4", "crash": 0.6}]}  # fmt: skip


def _messages(path: Path) -> tuple[Any, list[tuple[Any, Any, Any]]]:
    """The mcap library's summary and every message in file order, CRCs validated."""
    with path.open("rb") as f:
        reader = make_reader(f, validate_crcs=True)
        return reader.get_summary(), list(reader.iter_messages(log_time_order=False))


@pytest.fixture(scope="module")
def faulty(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, Any]:
    """paper-g1 to t = 1 with drops, delays (some stale) and a crash, recorded over a MemoryBus."""
    plan = parse_fault_plan(PLAN, agents=PAPER.agents, horizon=1.0, clock="virtual")
    path = tmp_path_factory.mktemp("faulty") / "rec.mcap"
    _, _, verification = run_in_threads(PAPER, initial_states(PAPER, 0), 1.0, path, run_id="f1", faults=plan)
    assert verification is not None and verification["ok"]
    return path, plan


def test_topics_hold_no_run_id_and_the_metadata_does(faulty: tuple[Path, Any]) -> None:
    """Every topic is one of the stable names; the run id is only in etswarm.run, as plain text."""
    path, _ = faulty
    summary, _ = _messages(path)
    topics = {c.topic for c in summary.channels.values()}
    assert not [t for t in topics if "f1" in t or t.startswith("etswarm")]
    per_agent = {f"/agent/{a}/{k}" for a in PAPER.agents for k in ("state", "plan", "summary", "timing", "x")}
    assert topics == per_agent | {"/coordinator/grant", "/coordinator/control", "/fault_records", "/faults",
                                  "/swarm", "/log"}  # fmt: skip
    with path.open("rb") as f:
        meta = {m.name: m.metadata for m in make_reader(f).iter_metadata()}
    assert meta["etswarm.run"]["run_id"] == "f1" and meta["etswarm.run"]["clock"] == "virtual"
    assert meta["etswarm.recording"]["format"] == "2"


def test_log_time_is_the_sim_time_and_publish_time_the_receive_time(faulty: tuple[Path, Any]) -> None:
    """Messages sit at their sim time in ns, publish times are wall times, the wire's in log-time order."""
    path, _ = faulty
    _, messages = _messages(path)
    by_kind: dict[str, list[tuple[Any, Any]]] = {}
    for _, channel, m in messages:
        by_kind.setdefault(channel.metadata["kind"], []).append((m, json.loads(m.data)))
    for kind in ("state", "clock", "swarm"):
        assert all(m.log_time == int(d["t"] * 1e9) for m, d in by_kind[kind]), kind
    faults = by_kind["fault"]
    assert {d["kind"] for _, d in faults} == {"drop", "delay", "stale", "crash"}
    assert all(m.log_time == sim_ns(fault_time(d["kind"], d["t"], d["t_apply"]), 1.0) for m, d in faults)
    ends = {d["crashed"] for m, d in by_kind["summary"] if m.log_time == int((d["crashed"] or 1.0) * 1e9)}
    assert ends == {None, 0.6} and len(by_kind["summary"]) == PAPER.n
    walls = [int(d["wall"] * 1e9) for _, d in by_kind["state"]]
    assert all(abs(m.publish_time - w) < 10**9 for (m, _), w in zip(by_kind["state"], walls, strict=True))
    wire = [m.log_time for _, c, m in messages if c.metadata["kind"] not in ("x", "log")]
    assert wire == sorted(wire)


def test_x_records_are_simulate_s_traces_bit_for_bit(faulty: tuple[Path, Any]) -> None:
    """/agent/<id>/x is simulate's (t, x, u_hat) trace bit for bit, then the agent's end and final state."""
    path, plan = faulty
    exact = simulate(PAPER, initial_states(PAPER, 0), 1.0, trace=True, faults=plan, crashes=plan.crashes)
    _, messages = _messages(path)
    for i, agent in enumerate(PAPER.agents):
        got = [json.loads(m.data) for _, c, m in messages if c.topic == f"/agent/{agent}/x"]
        trace = [(t, list(x), list(u)) for t, x, u in exact.traces[i]]
        assert [(d["t"], d["x"], d["u_hat"]) for d in got[:-1]] == trace
        report = exact.reports[i]
        assert (got[-1]["t"], got[-1]["x"]) == (report.finished_at, report.final_state)
        sigma = float(PAPER.sigma[i])
        assert all(d["sigma_x"] == [sigma * v for v in d["x"]] for d in got)
    x = [c for c in _messages(path)[0].channels.values() if c.topic.endswith("/x")]
    assert all(c.metadata["derived"].startswith("replayed") for c in x)


def test_every_message_matches_its_schema_and_the_log_is_foxglove_s(faulty: tuple[Path, Any]) -> None:
    """Each message validates against its channel's JSON schema; /log is foxglove.Log with the run's lines."""
    path, _ = faulty
    _, messages = _messages(path)
    for schema, channel, m in messages:
        assert schema is not None and schema.encoding == "jsonschema" and channel.message_encoding == "json"
        problems = errors(json.loads(m.data), json.loads(schema.data))
        assert not problems, (channel.topic, problems)
    logs = [(s, json.loads(m.data)) for s, c, m in messages if c.topic == "/log"]
    assert {s.name for s, _ in logs} == {"foxglove.Log"}
    text = [d["message"] for _, d in logs]
    assert any(line.startswith("verified: ") for line in text)
    assert "agent 4: crashed at t = 0.6; " in "\n".join(text)
    assert sum(line.startswith("agent ") for line in text) == PAPER.n
    assert any(line.startswith("x(t) of 5 agents:") for line in text)


def _layout_topics(node: Any) -> set[str]:
    """Every topic a Foxglove layout's panels read (plot paths and the log panel's topic)."""
    if isinstance(node, dict):
        found = {node["value"].split(".")[0]} if isinstance(node.get("value"), str) else set()
        found |= {node["topicToRender"]} if "topicToRender" in node else set()
        return found.union(*(_layout_topics(v) for v in node.values()))
    return set().union(*(_layout_topics(v) for v in node)) if isinstance(node, list) else set()


def test_one_foxglove_layout_reads_the_live_view_and_the_recording(faulty: tuple[Path, Any]) -> None:
    """The layout is the tool's output; its swarm tab reads topics live and file share, x(t) the file's."""
    import sys

    from etswarm.recorder.live import LiveView

    root = Path(__file__).resolve().parent.parent
    sys.path.insert(0, str(root / "tools"))
    try:
        import foxglove_layout
    finally:
        sys.path.remove(str(root / "tools"))
    text = (root / "docs" / "foxglove-layout.json").read_text()
    assert text == foxglove_layout.layout(list(PAPER.agents)).to_json() + "\n"
    swarm, x = json.loads(text)["content"]["tabs"]
    summary, _ = _messages(faulty[0])
    recorded = {c.topic for c in summary.channels.values()}
    live = set(LiveView(PAPER, 1.0).topics())
    assert _layout_topics(swarm) <= live & recorded and _layout_topics(x) <= recorded
    assert {"/swarm", "/faults", "/agent/1/state"} <= _layout_topics(swarm) and "/log" in _layout_topics(x)


def _log(path: Path) -> list[tuple[Any, dict[str, Any]]]:
    """Every /log message (the mcap record, its foxglove.Log fields), in file order."""
    return [(m, json.loads(m.data)) for _, c, m in _messages(path)[1] if c.topic == "/log"]


def _agents_own(path: Path, agent: str) -> list[tuple[Any, dict[str, Any]]]:
    """Agent ``agent``'s own lines on /log: named agent/<id>, without the recorder's end-of-run
    line made from its summary ("agent <id>: ...")."""
    return [(m, d) for m, d in _log(path) if d["name"] == f"agent/{agent}"
            and not d["message"].startswith(f"agent {agent}: ")]  # fmt: skip


def test_an_agents_refusal_is_on_log_as_its_own_line_with_its_reason(tmp_path: Path) -> None:
    """A state of the wrong dimension forged on agent 1's key mid-run: its neighbours 2 and 5
    refuse it, and each one's reason is on /log as its own line (name agent/<id>, WARNING, at its
    sim time, received then), as its log file has it; nobody else logs a line of its own."""
    from etswarm.recorder.schemas import WARNING
    from tests.test_integrity_members import KEYS, run_attacked

    forged = {"seq": 4, "t": 0.5, "x_hat": [9.0], "wall": 1.0}
    run = run_attacked(tmp_path, mid=lambda publish: publish(KEYS.state("1"), forged))
    assert run.verification["ok"]
    path = tmp_path / "rec.mcap"
    why = "rejected: state from 1: x_hat has 1 entries, the network has d = 3"
    for agent in ("2", "5"):
        (m, line), *more = _agents_own(path, agent)
        assert not more and (line["message"], line["level"]) == (why, WARNING)
        assert 0 < m.log_time <= 10**9 and line["timestamp"]["nsec"] == m.log_time % 10**9
        assert run.recording.first_publish_ns <= m.publish_time <= run.recording.last_publish_ns
    assert not [a for a in ("1", "3", "4") if _agents_own(path, a)]


def test_an_agent_sends_at_most_its_bound_of_lines_and_then_how_many_it_did_not(tmp_path: Path) -> None:
    """250 bad states forged on agent 1's key: agents 2 and 5 refuse each, and /log holds 200 of
    each one's lines and one "50 more lines not sent"; a forger's own flood on agent 1's log key
    is taken up to 201 lines, and a line of an agent not of the run, or out of its schema, is
    refused: all counted, nothing crashes."""
    from etswarm.bus.wire import MAX_LOG_LINES
    from tests.test_integrity_members import KEYS, run_attacked

    def flood(publish: Any) -> None:
        for k in range(250):
            publish(KEYS.state("1"), {"seq": 4 + k, "t": 0.5, "x_hat": [9.0], "wall": 1.0})
        for k in range(300):
            publish(KEYS.log("1"), {"t": 0.25, "level": "info", "text": f"forged {k}"})
        publish(KEYS.log("9"), {"t": 0.25, "level": "info", "text": "not an agent"})
        publish(KEYS.log("3"), {"t": 0.25, "level": "debug", "text": "not a level"})

    run = run_attacked(tmp_path, mid=flood)
    assert MAX_LOG_LINES == 200 and run.verification["ok"]
    path = tmp_path / "rec.mcap"
    for agent in ("2", "5"):
        lines = [d["message"] for _, d in _agents_own(path, agent)]
        assert len(lines) == 201 and lines[-1] == "50 more lines not sent", lines[-3:]
        assert all(line.startswith("rejected: state from 1: x_hat has 1 entries") for line in lines[:200])
    assert [d["message"] for _, d in _agents_own(path, "1")] == [f"forged {k}" for k in range(201)]
    assert run.rejected_on(KEYS.log("1")) == 99 and run.rejected_on(KEYS.log("3")) == 1
    assert run.rejected_on(KEYS.log("9")) == 1
    assert run.verification["rejected"] == 250 + 99 + 1 + 1
