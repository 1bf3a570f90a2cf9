"""``bench/floor.py`` measures the floor under a run's CPU: its swarm sends a virtual-clock run's
very messages (issue 17). If it sent fewer, its "messages alone" figure would flatter zenoh."""

from __future__ import annotations

import sys
from collections import Counter
from pathlib import Path

import pytest
from mcap.reader import make_reader

from tests.procs import fresh_endpoint, run_json

pytestmark = pytest.mark.processes
BENCH = Path(__file__).resolve().parents[1] / "bench"


def _kinds_in_steps(recording: Path) -> Counter[str]:
    """The states, plans and grants a recording holds, the start's (seq 1, the initial plans) left out."""
    kinds: Counter[str] = Counter()
    with recording.open("rb") as f:
        for _, channel, message in make_reader(f).iter_messages():
            topic = channel.topic
            if topic.startswith("/agent/") and topic.endswith("/state") and b'"seq": 1,' not in message.data:
                kinds["state"] += 1
            elif topic.endswith("/plan") and b'"cause": "start"' not in message.data:
                kinds["plan"] += 1
            elif channel.metadata.get("kind") == "clock":
                kinds["grant"] += 1
    return kinds


def test_the_floor_sends_the_real_runs_messages(tmp_path: Path) -> None:
    """random-10 to t = 1: the floor's recorder takes as many messages as the real run's records
    of the steps (a grant, a broadcast and a plan per replanner, per event), for as many events."""
    real = run_json(["run", "random-10", "--x0-seed", "0", "--t-end", "1", "--out", str(tmp_path / "o"),
                     "--listen", fresh_endpoint()])  # fmt: skip
    kinds = _kinds_in_steps(tmp_path / "o" / "recording.mcap")
    sys.path.insert(0, str(BENCH))  # bench/ is not a package: its scripts import one another by name
    import floor

    figures = floor.floor_run("random-10", 1.0)
    assert figures["events"] == real["timing"]["events"] == kinds["grant"] == kinds["state"]
    assert figures["recorded"] == sum(kinds.values())
    assert figures["cpu_per_event_ms"] > 0 and figures["handler_us"] > 0
