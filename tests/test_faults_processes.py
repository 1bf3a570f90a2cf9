"""Faults with real processes over zenoh: the virtual clock matches simulate under one plan."""

from __future__ import annotations

import os
from pathlib import Path
from typing import Any

import pytest

from etswarm.coordinator.simulate import simulate
from etswarm.coordinator.summary import build_summary
from etswarm.faults.parse import parse_fault_plan
from etswarm.topology import load_topology
from etswarm.topology.initial import initial_states
from tests.procs import fresh_endpoint, processes_of_run, run_json

pytestmark = [pytest.mark.processes, pytest.mark.slow]

PLAN = """\
seed: 5
links:
  - {from: "1", to: "2", drop: 1.0, window: [1.0, 4.0]}
  - {from: "*", to: "*", drop: 0.2, delay: {uniform: [0.0, 0.03]}}
agents:
  - {agent: "4", crash: 2.0}
"""


def _exact(plan_text: str, t_end: float) -> dict[str, Any]:
    import yaml

    t = load_topology("paper-g1", {"horizon": t_end})
    plan = parse_fault_plan(yaml.safe_load(plan_text), agents=t.agents, horizon=t_end, clock="virtual")
    r = simulate(t, initial_states(t, 0), faults=plan, crashes=plan.crashes)
    return build_summary(t, "exact", r.t_end, r.reports, links=r.links)


def test_a_faulty_networked_run_matches_simulate_and_its_crash_is_real(tmp_path: Path) -> None:
    """Partition, drops, delays and a crash at t = 2: processes give simulate's run bit for bit;
    the crashed process is gone (SIGKILL), the run exits 0, everything is on the record."""
    plan_file = tmp_path / "plan.yaml"
    plan_file.write_text(PLAN)
    out = tmp_path / "run"
    summary = run_json(["run", "paper-g1", "--x0-seed", "0", "--t-end", "4", "--faults", str(plan_file),
                        "--out", str(out), "--listen", fresh_endpoint(), "--run-id", "faulty1"])  # fmt: skip
    exact = _exact(PLAN, 4.0)
    for key in ("trigger_times", "final_state", "links", "crashed", "consensus_error", "gauge_drift"):
        assert summary[key] == exact[key], key
    assert summary["crashed"] == {"4": 2.0}
    assert max(summary["trigger_times"]["4"]) < 2.0
    assert all(max(summary["trigger_times"][a]) > 3.0 for a in ("1", "2", "3", "5"))  # the others go on
    pid = summary["processes"]["4"]
    assert not os.path.exists(f"/proc/{pid}") or "Z" in Path(f"/proc/{pid}/stat").read_text().split()[2]
    row = next(x for x in summary["links"] if x["from"] == "1" and x["to"] == "2")
    assert row["dropped"] > 0 and summary["verification"]["ok"]
    assert summary["recorded_broadcasts"] == summary["total_broadcasts"]
    info = run_json(["inspect", summary["recording"]], timeout=60)
    faults = info["faults"]
    assert faults["drop"] == sum(x["dropped"] for x in summary["links"])
    assert faults["delay"] == sum(x["delayed"] for x in summary["links"])
    assert faults["stale"] == sum(x["stale"] for x in summary["links"])
    assert faults["crash"] == 1
    assert info["links"] == summary["links"]
    assert not processes_of_run("faulty1")
