"""The `etswarm` CLI: check, simulate, generate; bad input is one line and exit status 2."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from etswarm.cli.main import main
from tests.helpers import assert_one_line_error, dump, main_error, main_json, paper_doc
from tests.procs import run_cli

pytestmark = pytest.mark.processes

SUMMARY_KEYS = {
    "topology", "clock", "law", "t_end", "agents", "broadcasts", "total_broadcasts", "trigger_times",
    "gains", "t_sf", "min_inter_event", "final_state", "bipartition", "consensus_error",
    "links", "crashed", "keepalives", "gauge_drift",
}  # fmt: skip


def test_check_json_shares_names_with_the_summary(capsys: pytest.CaptureFixture[str]) -> None:
    """check --json prints agents, gains, bipartition, edges with signs and eigenvalues."""
    rep = main_json(capsys, ["check", "paper-g1", "--json"])
    assert rep["agents"] == ["1", "2", "3", "4", "5"]
    assert rep["bipartition"] == {"1": 1, "2": 1, "3": -1, "4": -1, "5": 1}
    assert round(rep["gains"]["2"]) == 10208
    assert {e["sign"] for e in rep["edges"]} == {1, -1}
    assert all(len(e["eigenvalues"]) == 3 for e in rep["edges"])
    assert rep["assumption1"]["holds"]


def test_check_prints_a_readable_table(capsys: pytest.CaptureFixture[str]) -> None:
    """The human-readable check names the bipartition, the gain symbol and input edges."""
    assert main(["check", "paper-g1-leader"]) == 0
    out = capsys.readouterr().out
    assert "V1 = {1, 2, 5}, V2 = {3, 4}" in out and "omega" in out and "w1->1" in out


def test_simulate_json_is_the_run_summary(capsys: pytest.CaptureFixture[str]) -> None:
    """simulate --json prints only the summary, with every key of DESIGN sections 3 and 7."""
    summary = main_json(capsys, ["simulate", "paper-g1", "--x0-seed", "0", "--json"])
    assert set(summary) == SUMMARY_KEYS
    assert summary["clock"] == "exact"
    assert summary["total_broadcasts"] == sum(summary["broadcasts"].values())
    assert all(summary["trigger_times"][a][0] == 0.0 for a in summary["agents"])


def test_simulate_out_writes_summary_events_and_figures(tmp_path: Path) -> None:
    """--out DIR holds summary.json, the event log and the three figures."""
    out = tmp_path / "run"
    assert main(["simulate", "paper-g1", "--t-end", "1.0", "--out", str(out)]) == 0
    summary = json.loads((out / "summary.json").read_text())
    events = [json.loads(line) for line in (out / "events.jsonl").read_text().splitlines()]
    assert len(events) == summary["total_broadcasts"]
    assert summary["t_end"] == 1.0
    for name in ("trajectories.png", "inputs.png", "triggers.png"):
        assert (out / name).read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_x0_file_is_used(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    """--x0 FILE sets the initial states, and the first broadcast of each agent is x(0)."""
    x0 = {str(k): [0.1 * k, -0.1 * k, 0.05] for k in range(1, 6)}
    path = tmp_path / "x0.json"
    path.write_text(json.dumps(x0))
    assert (
        main(["simulate", "paper-g1", "--x0", str(path), "--t-end", "0.5", "--out", str(tmp_path / "o")]) == 0
    )
    capsys.readouterr()
    first = {}
    for line in (tmp_path / "o" / "events.jsonl").read_text().splitlines():
        e = json.loads(line)
        first.setdefault(e["agent"], e["x_hat"])
    assert first == x0


def test_protocol_overrides_apply(capsys: pytest.CaptureFixture[str]) -> None:
    """--theta and --gain change the run; the summary reports the local gains."""
    summary = main_json(capsys, ["simulate", "paper-g1", "--gain", "local", "--theta", "0.8", "--json"])
    assert round(summary["gains"]["1"]) == 4416


@pytest.mark.parametrize(
    ("mutate", "expected"),
    [
        (lambda d: d["edges"][0].update(weight=[[1, 0], [0, 1]]), "edge 1-2: weight must be 3x3"),
        (lambda d: d["edges"][0]["weight"][0].__setitem__(1, 9.0), "edge 1-2: weight is not symmetric"),
        (lambda d: d["edges"][0].update(between=["1", "1"]), "edge 1-1: self-loop"),
        (lambda d: d["edges"][0].update(between=["1", "7"]), "unknown agent '7'"),
        (lambda d: d["agents"].append("6"), "network is disconnected"),
        (lambda d: d["protocol"].update(theta=0.0, delta=0.5), "protocol.theta = 0 must exceed"),
        (lambda d: d["protocol"].update(rho=1.0), "protocol.rho = 1 must be in [0, 1)"),
    ],
)
def test_bad_topology_files_exit_2_with_one_line(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], mutate: object, expected: str
) -> None:
    """check and simulate both refuse a bad file: exit 2, one stderr line naming file and item."""
    doc = paper_doc()
    mutate(doc)  # type: ignore[operator]
    path = tmp_path / "bad.yaml"
    path.write_text(dump(doc))
    for command in (["check", str(path)], ["simulate", str(path), "--json"]):
        line = main_error(capsys, command, expected)
        assert str(path) in line


@pytest.mark.parametrize(
    ("argv", "expected"),
    [
        (["simulate", "paper-g1", "--rho", "1.5"], "protocol.rho = 1.5"),
        (["simulate", "paper-g1", "--t-end", "-1"], "horizon"),
        (["simulate", "paper-g1", "--gain", "fancy"], "invalid choice"),
        (["simulate", "nowhere.yaml"], "nowhere.yaml: no such file"),
        (["simulate", "paper-g1", "--x0-seed", "1", "--x0", "f.json"], "not allowed with"),
        (["frobnicate"], "invalid choice"),
    ],
)
def test_bad_arguments_exit_2_with_one_line(
    capsys: pytest.CaptureFixture[str], argv: list[str], expected: str
) -> None:
    """Bad flags and overrides: exit 2, one stderr line, nothing on stdout."""
    main_error(capsys, argv, expected)


@pytest.mark.parametrize(
    ("content", "expected"),
    [
        ("{not json", "not valid JSON"),
        ('{"1": [0, 0, 0]}', "no initial state for agent '2'"),
        (json.dumps({str(k): [0, 0] for k in range(1, 6)}), "agent '1' needs 3 finite numbers"),
        (json.dumps({**{str(k): [0, 0, 0] for k in range(1, 6)}, "9": [0, 0, 0]}), "unknown agent '9'"),
    ],
)
def test_bad_x0_files_exit_2(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], content: str, expected: str
) -> None:
    """A bad --x0 file is named on one line with exit 2, and nothing is written."""
    path = tmp_path / "x0.json"
    path.write_text(content)
    out = tmp_path / "out"
    main_error(capsys, ["simulate", "paper-g1", "--x0", str(path), "--out", str(out)], expected)
    assert not out.exists()  # nothing half-written


def test_generate_writes_a_loadable_network(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    """generate writes YAML that check then accepts with the requested size."""
    path = tmp_path / "net.yaml"
    assert main(["generate", "--agents", "12", "--seed", "4", "--out", str(path)]) == 0
    capsys.readouterr()
    assert len(main_json(capsys, ["check", str(path), "--json"])["agents"]) == 12


def test_console_script_prints_no_traceback(tmp_path: Path) -> None:
    """The installed entry point: exit 2, one stderr line, nothing on stdout."""
    path = tmp_path / "bad.yaml"
    path.write_text("agents: [1, 2\n")
    assert_one_line_error(run_cli(["check", str(path)]), str(path))
