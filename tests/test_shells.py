"""The shells with time injected: their bounded waits end on a jumping clock, without sleeping."""

from __future__ import annotations

import contextlib
import threading
import time
from pathlib import Path

import pytest

from etswarm.agents.node import AgentNode, AgentOutcome
from etswarm.bus.clock import ManualClock
from etswarm.bus.keys import RunKeys
from etswarm.bus.messages import ControlMsg, encode
from etswarm.bus.transport import MemoryBus
from etswarm.coordinator.request import RunRequest
from etswarm.coordinator.spec import RunFailed, Waits
from etswarm.coordinator.virtual import VirtualCoordinator
from etswarm.topology import load_topology
from etswarm.topology.initial import initial_states
from tests.helpers import wait_until

pytestmark = pytest.mark.threads

PAPER = load_topology("paper-g1")


def test_a_coordinator_nobody_joins_fails_after_its_join_timeout_without_waiting_for_it() -> None:
    """join_timeout 600 s on a ManualClock: RunFailed names the missing agents at once."""
    clock = ManualClock()
    spec = RunRequest("r", PAPER, initial_states(PAPER, 0), 1.0)
    coord = VirtualCoordinator(MemoryBus().node(), spec, waits=Waits(join=600.0), clock=clock)
    coord.serve()
    started = time.monotonic()
    with pytest.raises(RunFailed, match=r"did not join within 600 s \(missing: 1, 2, 3, 4, 5\)"):
        coord.run()
    assert time.monotonic() - started < 5.0 and clock.now >= 1_600.0


def test_an_agent_whose_coordinator_never_says_done_leaves_after_its_release_timeout() -> None:
    """After stop the agent waits for done at most release_timeout (here 1000 s, jumped over)."""
    broker = MemoryBus()
    coord_node = broker.node()
    coord = VirtualCoordinator(coord_node, RunRequest("r", PAPER, initial_states(PAPER, 0), 1.0))
    coord.serve()  # serves config/<id>; nothing drives the run
    clock = ManualClock()
    node = AgentNode(broker.node(), "r", "1", config_timeout=5.0, release_timeout=1000.0, clock=clock)
    keys = RunKeys("r")
    outcome: list[AgentOutcome] = []
    worker = threading.Thread(target=lambda: outcome.append(node.run()), daemon=True)
    worker.start()
    wait_until(lambda: "etswarm/r/alive/agent/1" in broker._tokens, 5.0, "agent 1's token", every=0.01)
    for kind in ("start", "stop"):
        coord_node.publish(keys.control, encode(ControlMsg(kind=kind, t_end=1.0, wall=0.0)))  # type: ignore[arg-type]
    worker.join(timeout=5.0)
    assert not worker.is_alive() and outcome[0].report.broadcasts == 1  # x(0), then the stop
    assert clock.now >= 2_000.0


def test_a_recorder_whose_coordinator_vanishes_closes_its_file_and_says_so(tmp_path: Path) -> None:
    """The coordinator killed mid-run: the recorder stops waiting, writes the footer, names the cause."""
    from etswarm.recorder.mcap_io import read_recording
    from etswarm.recorder.node import RecorderFailed, RecorderNode

    broker = MemoryBus()
    coord_node = broker.node()
    from etswarm.coordinator.launch import make_run_document
    from etswarm.topology.load import load_document

    x0 = initial_states(PAPER, 0)
    document = make_run_document("r", load_document("paper-g1")[0], PAPER, x0, 1.0)
    coord = VirtualCoordinator(coord_node, RunRequest("r", PAPER, x0, 1.0, run_document=document))
    coord.serve()
    failure: list[BaseException] = []

    def record() -> None:
        try:
            RecorderNode(broker.node(), "r", tmp_path / "rec.mcap", finish_timeout=600.0).run()
        except RecorderFailed as exc:
            failure.append(exc)

    worker = threading.Thread(target=record, daemon=True)
    worker.start()
    wait_until(lambda: "etswarm/r/alive/recorder/r" in broker._tokens, 5.0, "the recorder", every=0.01)
    coord_node.close()  # as a kill -9 of the launcher looks to the others
    worker.join(timeout=10.0)
    assert not worker.is_alive() and failure
    assert "coordinator of run 'r' left before the run was done" in str(failure[0])
    assert not read_recording(tmp_path / "rec.mcap").truncated  # closed properly: it has a footer


def test_a_full_disk_under_the_recording_fails_the_run_naming_the_disk_and_the_file(tmp_path: Path) -> None:
    """Recording onto a full file system (a real 64 KiB tmpfs, filled; a device such as /dev/full is
    refused as no regular file): the run fails with 'No space left on device' and the path."""
    from etswarm.recorder.node import RecorderFailed
    from tests.swarm_threads import run_in_threads
    from tests.test_integrity_files_support import tmpfs

    with tmpfs(tmp_path / "full", "size=64k") as full:
        with (full / "filler").open("wb") as f, contextlib.suppress(OSError):
            f.write(b"\0" * (64 << 10))
        path = full / "r.mcap"
        with pytest.raises(RecorderFailed, match=rf"cannot write {path}: No space left on device"):
            run_in_threads(PAPER, initial_states(PAPER, 0), 1.0, path)
