"""The shells with time injected: their bounded waits end on a jumping clock, without sleeping."""

from __future__ import annotations

import threading
import time

import pytest

from agents.node import AgentNode, AgentOutcome
from bus.clock import ManualClock
from bus.keys import RunKeys
from bus.messages import ControlMsg, encode
from bus.transport import MemoryBus
from coordinator.lifecycle import RunFailed
from coordinator.simulate import initial_states
from coordinator.virtual import VirtualCoordinator
from topology import load_topology

PAPER = load_topology("paper-g1")


def test_a_coordinator_nobody_joins_fails_after_its_join_timeout_without_waiting_for_it() -> None:
    """join_timeout 600 s on a ManualClock: RunFailed names the missing agents at once."""
    clock = ManualClock()
    coord = VirtualCoordinator(
        MemoryBus().node(), "r", PAPER, initial_states(PAPER, 0), 1.0, join_timeout=600.0, clock=clock
    )
    coord.serve()
    started = time.monotonic()
    with pytest.raises(RunFailed, match=r"did not join within 600 s \(missing: 1, 2, 3, 4, 5\)"):
        coord.run()
    assert time.monotonic() - started < 5.0 and clock.now >= 1_600.0


def test_an_agent_whose_coordinator_never_says_done_leaves_after_its_release_timeout() -> None:
    """After stop the agent waits for done at most release_timeout (here 1000 s, jumped over)."""
    broker = MemoryBus()
    coord_node = broker.node()
    coord = VirtualCoordinator(coord_node, "r", PAPER, initial_states(PAPER, 0), 1.0)
    coord.serve()  # serves config/<id>; nothing drives the run
    clock = ManualClock()
    node = AgentNode(broker.node(), "r", "1", config_timeout=5.0, release_timeout=1000.0, clock=clock)
    keys = RunKeys("r")
    outcome: list[AgentOutcome] = []
    worker = threading.Thread(target=lambda: outcome.append(node.run()), daemon=True)
    worker.start()
    deadline = time.monotonic() + 5.0
    while "etswarm/r/alive/agent/1" not in broker._tokens and time.monotonic() < deadline:
        time.sleep(0.01)
    for kind in ("start", "stop"):
        coord_node.publish(keys.control, encode(ControlMsg(kind=kind, t_end=1.0, wall=0.0)))  # type: ignore[arg-type]
    worker.join(timeout=5.0)
    assert not worker.is_alive() and outcome[0].report.broadcasts == 1  # x(0), then the stop
    assert clock.now >= 2_000.0
