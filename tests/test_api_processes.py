"""The public API's networked swarm (etswarm.run) against the exact clock, and a recording read back
(etswarm.Recording); what `import etswarm` costs a process."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

import etswarm

pytestmark = pytest.mark.processes

PAPER = etswarm.Topology.load("paper-g1")


def _children() -> list[int]:
    """The processes this one started that are still alive (their parent is us)."""
    mine = []
    for entry in Path("/proc").iterdir():
        if entry.name.isdigit():
            try:
                stat = (entry / "stat").read_text()
            except OSError:
                continue
            if int(stat.rsplit(")", 1)[1].split()[1]) == os.getpid():
                mine.append(int(entry.name))
    return mine


def test_import_etswarm_imports_nothing_else() -> None:
    """`import etswarm` loads no part of the project (an agent process imports it first)."""
    code = "import sys, etswarm; print(sorted(m for m in sys.modules if m.startswith('etswarm')))"
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=60, check=True)
    assert out.stdout.strip() == "['etswarm']"


def test_run_on_the_virtual_clock_is_simulate_bit_for_bit(tmp_path: Path) -> None:
    """etswarm.run (one OS process per agent over zenoh): simulate's events, traces and states,
    the recorder's verification, and no process left when it returns."""
    exact = etswarm.simulate(PAPER, x0_seed=0)
    swarm = etswarm.run(PAPER, x0_seed=0, out=tmp_path / "run")
    assert swarm.clock == "virtual" and swarm.total_broadcasts == 479
    assert swarm.events.tobytes() == exact.events.tobytes()
    assert swarm.traces == exact.traces
    ts = np.linspace(0.0, 6.0, 601)
    assert swarm.states(ts).tobytes() == exact.states(ts).tobytes()
    assert swarm.verification == {"ok": True, "rejected": 0, "disagreement": None}
    assert swarm.recording == tmp_path / "run" / "recording.mcap"
    assert (tmp_path / "run" / "summary.json").is_file()
    assert _children() == []
    rec = etswarm.Recording.open(swarm.recording)
    assert rec.verification is not None and rec.verification["ok"] is True
    assert rec.counts == exact.counts and not rec.truncated
    assert rec.states(ts).tobytes() == exact.states(ts).tobytes()
    times, x = rec.x_records()["1"]
    assert times[-1] == 6.0 and x[-1].tolist() == exact.summary["final_state"]["1"]
    assert rec.x_hat.shape == (479, 3)


def test_ten_percent_drops_as_processes_are_simulates(tmp_path: Path) -> None:
    """drop=0.1 on both clocks: the same fates, the same counts and links."""
    exact = etswarm.simulate(PAPER, x0_seed=0, t_end=2.0, drop=0.1)
    swarm = etswarm.run(PAPER, x0_seed=0, t_end=2.0, drop=0.1, out=tmp_path / "drops")
    assert swarm.events.tobytes() == exact.events.tobytes()
    assert swarm.summary["links"] == exact.summary["links"]
    assert sum(row["dropped"] for row in exact.summary["links"]) > 0


def test_a_run_that_cannot_start_raises_and_leaves_no_process(tmp_path: Path) -> None:
    """Bad input raises its own error before any process starts."""
    with pytest.raises(etswarm.FaultPlanError, match="pause"):
        etswarm.run(PAPER, faults={"agents": [{"agent": "1", "pause": [1.0, 0.5]}]}, out=tmp_path / "p")
    with pytest.raises(ValueError, match="run takes 'virtual' or 'realtime'"):
        etswarm.run(PAPER, clock="exact")
    assert _children() == []
