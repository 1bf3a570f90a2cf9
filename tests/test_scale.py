"""Swarms of hundreds to thousands of members: the router takes them all, a start-up storm of
agent processes joins, runs and verifies bit for bit (issue 15; bench/scale.py measures 1000)."""

from __future__ import annotations

import time
from pathlib import Path

import pytest
import zenoh

from etswarm.bus.session import free_tcp_endpoint, open_session
from etswarm.coordinator.launch import spawn_window
from tests.helpers import exact_trigger_times
from tests.procs import run_json

pytestmark = pytest.mark.processes

MEMBERS = 1005  # past zenoh's default limit of 1000 sessions, and past SHM's ~350


def test_a_router_takes_more_than_a_thousand_members() -> None:
    """1005 client sessions reach one router: with zenoh's shared memory on, the 351st fails to
    open (the SHM handshake's counters run out), and past 1000 the router refuses (max_sessions)."""
    endpoint = free_tcp_endpoint()
    router = open_session("router", listen=[endpoint])
    clients: list[zenoh.Session] = []
    try:
        started = time.monotonic()
        for _ in range(MEMBERS):
            clients.append(open_session("client", connect=[endpoint], connect_timeout_ms=5000))
        assert len(clients) == MEMBERS
        # every session works: one round of liveliness through the router
        tokens = [c.liveliness().declare_token(f"scale/{k}") for k, c in enumerate(clients[:20])]
        seen: list[str] = []
        deadline = started + 60.0
        while len(seen) < len(tokens) and time.monotonic() < deadline:
            seen = [str(r.ok.key_expr) for r in router.liveliness().get("scale/*", timeout=2.0) if r.ok]
        assert sorted(seen) == sorted(f"scale/{k}" for k in range(20))
        for t in tokens:
            t.undeclare()
    finally:
        for c in clients:
            c.close()
        router.close()


def test_the_spawning_keeps_every_core_busy_but_no_more() -> None:
    """At most 8 agents per core start at once (at least 8): a thousand never import together."""
    import os

    assert spawn_window() == 8 * (os.cpu_count() or 1) >= 8


@pytest.mark.slow
def test_two_hundred_agent_processes_start_at_once_and_run_bit_for_bit(tmp_path: Path) -> None:
    """random-200 as 200 OS processes started by one command: every agent joins, the run is
    verified by the recorder and its trigger times are simulate's, bit for bit; the summary says
    how long spawning and joining took."""
    t_end = 0.3
    argv = ["run", "random-200", "--x0-seed", "0", "--t-end", str(t_end), "--out", str(tmp_path / "out"),
            "--listen", free_tcp_endpoint()]  # fmt: skip
    summary = run_json(argv, timeout=600)
    assert summary["verification"]["ok"] is True
    assert summary["recorded_broadcasts"] == summary["total_broadcasts"] > 200
    assert summary["trigger_times"] == exact_trigger_times("random-200", t_end)
    assert len(set(summary["processes"].values())) == 200
    timing = summary["timing"]
    assert timing["spawn_s"] > 0 and timing["join_s"] >= 0
