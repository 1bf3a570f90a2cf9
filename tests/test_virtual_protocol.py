"""The virtual-clock protocol over an in-memory bus: same event log as the exact clock."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import pytest

from etswarm.coordinator.simulate import simulate
from etswarm.recorder.mcap_io import RecordingWriter, read_recording
from etswarm.recorder.replay import replay
from etswarm.topology import load_topology
from etswarm.topology.initial import initial_states
from tests.helpers import main_error, main_json
from tests.swarm_threads import run_in_threads

pytestmark = pytest.mark.processes


@pytest.mark.parametrize("name", ["paper-g1", "paper-g1-leader", "random-12-3"])
def test_virtual_clock_gives_the_exact_event_log(name: str, tmp_path: Path) -> None:
    """Coordinator, agents and recorder joined by a MemoryBus reproduce simulate bit for bit."""
    t = load_topology(name)
    x0 = initial_states(t, 0)
    t_end = 1.0
    exact = simulate(t, x0, t_end)
    result, _outcomes, verification = run_in_threads(t, x0, t_end, tmp_path / "rec.mcap")
    for rep_exact, rep in zip(exact.reports, result.reports, strict=True):
        assert rep.trigger_times == rep_exact.trigger_times
        assert rep.final_state == rep_exact.final_state
        assert rep.psi == rep_exact.psi
    total = sum(r.broadcasts for r in result.reports)
    assert verification is not None and verification["ok"]
    assert verification["recorded_broadcasts"] == total == len(exact.broadcasts)
    assert result.grants == total - t.n
    rec = read_recording(tmp_path / "rec.mcap")
    assert sum(rec.broadcasts.values()) == total
    assert rec.verification is not None and rec.verification["ok"]


def test_report_and_inspect_work_from_the_recording_alone(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    """`etswarm report` redraws the figures from the MCAP file; `inspect` counts what is in it."""
    from etswarm.cli.main import main

    t = load_topology("paper-g1-leader")
    rec_path = tmp_path / "rec.mcap"
    result, _, _ = run_in_threads(t, initial_states(t, 2), 1.5, rec_path)
    assert main(["report", str(rec_path), "--out", str(tmp_path / "fig")]) == 0
    out = capsys.readouterr().out
    assert "warning" not in out  # the replay agreed with every recorded broadcast
    for name in ("trajectories.png", "inputs.png", "triggers.png"):
        assert (tmp_path / "fig" / name).read_bytes()[:4] == b"\x89PNG"
    info = main_json(capsys, ["inspect", str(rec_path), "--json"])
    assert info["total_broadcasts"] == sum(r.broadcasts for r in result.reports)
    assert info["broadcasts"] == {r.agent: r.broadcasts for r in result.reports}
    assert info["control_messages"] > 0 and info["verification"]["ok"]
    assert info["topology"] == "paper-g1-leader" and info["clock"] == "virtual"


def test_replay_of_a_recording_reproduces_the_run() -> None:
    """The broadcasts alone, replayed through the law, give every agent's final state exactly."""
    t = load_topology("paper-g1")
    exact = simulate(t, initial_states(t, 0), 1.0)
    states = [(b.agent, {"seq": b.seq, "t": b.t, "x_hat": list(b.x_hat)}) for b in exact.broadcasts]
    rep = replay(t, states, 1.0)
    assert rep.mismatches == 0
    assert [r.final_state for r in rep.reports] == [r.final_state for r in exact.reports]


def test_a_recording_cut_short_keeps_every_flushed_message(tmp_path: Path) -> None:
    """A crash after a flush loses nothing before it: the unfinished file still reads."""
    path = tmp_path / "crash.mcap"
    writer = RecordingWriter(path, chunk_size=1 << 20)
    for k in range(1, 51):
        msg = {"seq": k, "t": 0.01 * k, "x_hat": [0.0, 1.0, 2.0], "wall": 0.0}
        writer.add("/agent/1/state", "state", msg, k, k, k)
    writer.flush()
    writer.add(
        "/agent/1/state", "state", {"seq": 51, "t": 1.0, "x_hat": [0, 0, 0], "wall": 0}, 51, 51, 51
    )
    crashed = tmp_path / "copy.mcap"
    crashed.write_bytes(path.read_bytes())  # the file as a crash would leave it: no footer
    writer.close()
    rec = read_recording(crashed)
    assert rec.truncated
    assert [m["seq"] for _, m in rec.states] == list(range(1, 51))
    assert rec.verification is None


def test_an_agent_reports_its_own_peak_memory_not_its_parents() -> None:
    """Peak RSS in a summary is the agent image's own, even when a big process spawned it."""
    ballast = b"\x01" * (400 << 20)  # a 400 MiB parent; ru_maxrss would pass it to the child
    probe = "from etswarm.agents.node import process_memory_kb; print(*process_memory_kb())"
    out = subprocess.run(
        [sys.executable, "-c", probe], capture_output=True, text=True, check=True, timeout=60
    ).stdout
    del ballast
    peak_kb, anon_kb = map(int, out.split())
    assert 0 < anon_kb <= peak_kb < (200 << 10)


def test_report_of_a_recording_without_every_initial_broadcast_is_a_one_line_error(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    """A recording cut before some agent's first broadcast: exit 2 naming file and agent, no figures."""
    from etswarm.coordinator.launch import make_run_document
    from etswarm.recorder.mcap_io import RUN_METADATA
    from etswarm.topology.load import load_document

    t = load_topology("paper-g1")
    document, _ = load_document(t.source)
    run = make_run_document("r", document, t, initial_states(t, 0), 1.0)
    path = tmp_path / "cut.mcap"
    writer = RecordingWriter(path)
    writer.metadata(RUN_METADATA, {k: json.dumps(v) for k, v in run.items()})
    first = {"seq": 1, "t": 0.0, "x_hat": [0.0, 0.0, 0.0], "wall": 0.0}
    writer.add("/agent/1/state", "state", first, 1, 1, 1)
    writer.close()
    line = main_error(
        capsys, ["report", str(path), "--out", str(tmp_path / "fig")], "initial broadcast of agent 2"
    )
    assert str(path) in line
    assert not list((tmp_path / "fig").glob("*.png"))
