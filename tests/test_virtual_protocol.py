"""The virtual-clock protocol over an in-memory bus: same event log as the exact clock."""

from __future__ import annotations

from pathlib import Path

import pytest

from coordinator.simulate import initial_states, simulate
from recorder.mcap_io import read_recording
from tests.swarm_threads import run_in_threads
from topology import load_topology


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
