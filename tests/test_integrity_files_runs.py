"""Whole runs against files and folders (issue 14): a listen port of 0, a folder replaced with
--force, a full disk under a run, credentials copied with loose permissions. Each is a real run
of paper-g1 over zenoh, so the module is slow."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from tests.helpers import assert_one_line_error
from tests.procs import run_cli
from tests.test_integrity_files_support import recording, state, tmpfs

pytestmark = [pytest.mark.processes, pytest.mark.slow]

SHORT = ["--x0-seed", "0", "--t-end", "0.5"]


def test_listen_on_port_0_tells_the_members_a_real_port(tmp_path: Path) -> None:
    """--listen tcp/127.0.0.1:0: the run gets a free port, the members join it, it verifies."""
    proc = run_cli(["run", "paper-g1", *SHORT, "--listen", "tcp/127.0.0.1:0", "--out", str(tmp_path / "o"),
                    "--json"], timeout=120)  # fmt: skip
    assert proc.returncode == 0, proc.stderr
    summary = json.loads(proc.stdout)
    assert summary["verification"]["ok"] and summary["recorded_broadcasts"] == summary["total_broadcasts"]


def test_force_replaces_a_previous_run_whole(tmp_path: Path) -> None:
    """A folder holding a simulate run (events.jsonl) and a stale recording: refused without
    --force; with it the new run's files replace the old ones and nothing of the old is left."""
    out = tmp_path / "o"
    recording(out / "recording.mcap", states=[(a, state()) for a in "12345"])
    (out / "events.jsonl").write_text("{}\n")
    (out / "summary.json").write_text(json.dumps({"clock": "exact"}) + "\n")
    assert_one_line_error(run_cli(["run", "paper-g1", *SHORT, "--out", str(out)]), "already holds a run")
    proc = run_cli(["run", "paper-g1", *SHORT, "--out", str(out), "--force", "--json"], timeout=120)
    assert proc.returncode == 0, proc.stderr
    assert not (out / "events.jsonl").exists()  # a simulate's file, not this run's
    assert json.loads((out / "summary.json").read_text())["clock"] == "virtual"
    names = {p.name for p in out.iterdir()}
    assert {"summary.json", "recording.mcap", "logs", "trajectories.png"} <= names
    assert not [n for n in names if n.startswith(".")]  # no staging folder left


def test_a_full_disk_under_a_run_fails_in_one_line_and_leaves_no_summary(tmp_path: Path) -> None:
    """A run onto a 64 KiB tmpfs: exit 1 in one line, and no summary.json or figures beside the
    partial recording (a folder never holds a summary of a run that did not finish).

    The line names the real cause, the recorder's "No space left on device" and its file: the
    recorder stays until the coordinator has heard its report, and the coordinator gives a
    vanished recorder's report a second to arrive (it used to lose that race one run in three)."""
    with tmpfs(tmp_path / "full", "size=64k") as full:
        argv = ["run", "paper-g1", "--x0-seed", "0", "--t-end", "6", "--out", str(full / "o")]
        proc = run_cli(argv, timeout=180)
        line = assert_one_line_error(proc, status=1)
        assert "No space left on device" in line and "recording.mcap" in line, line
        left = {p.name for p in (full / "o").iterdir()}
        assert not left & {"summary.json", "trajectories.png", "inputs.png", "triggers.png"}, left
        assert not [n for n in left if n.startswith(".etswarm-staging")]


def test_credentials_copied_with_loose_permissions_warn_in_one_line(tmp_path: Path) -> None:
    """A credentials folder copied with 0755/0644: the run warns once on stderr (one line naming
    the files) and runs."""
    folder = tmp_path / "creds"
    made = run_cli(["credentials", "paper-g1", "--run-id", "loose", "--out", str(folder)])
    assert made.returncode == 0, made.stderr
    folder.chmod(0o755)
    for f in folder.iterdir():
        f.chmod(0o644)
    proc = run_cli(["run", "paper-g1", *SHORT, "--secure", "--credentials", str(folder), "--run-id", "loose",
                    "--out", str(tmp_path / "o"), "--json"], timeout=180)  # fmt: skip
    assert proc.returncode == 0, proc.stderr
    lines = proc.stderr.splitlines()
    assert len(lines) == 1 and lines[0].startswith("etswarm: warning: --credentials"), lines
    assert "router.json5 (0644)" in lines[0] and "chmod 600" in lines[0]
    assert json.loads(proc.stdout)["security"] == "usrpwd"
