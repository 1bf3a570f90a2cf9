"""Each law on the networked swarm: the virtual clock gives simulate's trigger times bit for bit
(as hex floats) under drops, delays and a crash, the recorder verifies every count, the recording
names the law and replays under it; the real-time clock stays within 15% of the exact counts; a
run past its event budget ends in one line naming the law (exit 1)."""

from __future__ import annotations

import json
import subprocess
from pathlib import Path
from typing import Any

import pytest

from tests.helpers import assert_one_line_error
from tests.procs import CLI, fresh_endpoint, run_cli, run_json

pytestmark = pytest.mark.processes

LAWS = ["static", "threshold:c0=0,c1=0.5,alpha=0.5", "periodic:h=0.05", "petc:h=0.01"]
FAULTS = """seed: 3
links:
  - {from: "*", to: "*", drop: 0.1, delay: {uniform: [0.0, 0.02]}}
agents:
  - {agent: "5", crash: 3.0}
"""


def _hex(summary: dict[str, Any]) -> dict[str, list[str]]:
    return {a: [float(t).hex() for t in times] for a, times in summary["trigger_times"].items()}


@pytest.mark.parametrize("law", LAWS)
def test_the_virtual_clock_runs_each_law_as_simulate_does_under_faults(law: str, tmp_path: Path) -> None:
    """paper-g1 with 10% drops, delays up to 20 ms and agent 5 crashing at t = 3: `run` (one process
    per agent) and `simulate` give the same trigger times to the bit, the same links and crash,
    every broadcast recorded and verified; inspect names the law; report replays it without a
    mismatch."""
    plan = tmp_path / "faults.yaml"
    plan.write_text(FAULTS)
    common = ["paper-g1", "--law", law, "--faults", str(plan)]
    exact = run_json(["simulate", *common])
    out = tmp_path / "run"
    summary = run_json(["run", *common, "--out", str(out), "--listen", fresh_endpoint()], timeout=180)
    assert summary["law"] == exact["law"] and summary["law"]["kind"] == law.split(":")[0]
    assert _hex(summary) == _hex(exact)
    assert summary["links"] == exact["links"] and summary["crashed"] == {"5": 3.0}
    assert summary["verification"]["ok"] and summary["recorded_broadcasts"] == summary["total_broadcasts"]
    assert sum(row["dropped"] for row in summary["links"]) > 0
    info = json.loads(run_cli(["inspect", str(out / "recording.mcap"), "--json"]).stdout)
    assert info["law"] == summary["law"] and info["verification_agrees"]
    if law.startswith("petc"):  # the replay of a grid law's instants (several firings at one t)
        report = subprocess.run([*CLI, "report", str(out / "recording.mcap"), "--out", str(tmp_path / "f")],
                                capture_output=True, text=True, timeout=120)  # fmt: skip
        assert report.returncode == 0 and "warning" not in report.stdout + report.stderr


@pytest.mark.slow
@pytest.mark.parametrize("law", ["petc:h=0.01"])
def test_the_realtime_clock_runs_a_grid_law_within_15_percent(law: str, tmp_path: Path) -> None:
    """Speed 1 on wall time: the broadcasts within 15% of the exact clock's, all verified (every law:
    bench/laws.py, which prints each law's deviation; a test per law would cost a minute)."""
    exact = run_json(["simulate", "paper-g1", "--law", law])
    summary = run_json(["run", "paper-g1", "--law", law, "--clock", "realtime", "--out", str(tmp_path / "rt"),
                        "--listen", fresh_endpoint()], timeout=180)  # fmt: skip
    assert summary["law"] == exact["law"]
    total = exact["total_broadcasts"]
    assert abs(summary["total_broadcasts"] - total) <= 0.15 * total
    assert summary["verification"]["ok"] and summary["recorded_broadcasts"] == summary["total_broadcasts"]


def test_a_run_past_its_event_budget_is_one_line_naming_the_law_and_exit_1(tmp_path: Path) -> None:
    """simulate and run (virtual clock) of the collapsing threshold with a small budget: exit 1,
    one line naming the law and the agent that fired most; no summary on stdout."""
    law = "threshold:c0=0,c1=0.5,alpha=5"
    sim = run_cli(["simulate", "paper-g1", "--law", law, "--max-events", "20000"])
    line = assert_one_line_error(sim, f"paper-g1: {law}: more than 20000 events", status=1)
    assert "agent '4' fired" in line and "half of them after t = " in line
    run = run_cli(["run", "paper-g1", "--law", law, "--max-events", "3000", "--out", str(tmp_path / "r"),
                   "--listen", fresh_endpoint()], timeout=180)  # fmt: skip
    line = assert_one_line_error(run, f"{law}: more than 3000 events", status=1)
    assert "agent '" in line and "Zeno" in line
