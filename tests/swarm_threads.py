"""Run a whole virtual-clock swarm in one process over a MemoryBus (threads, no zenoh)."""

from __future__ import annotations

import threading
from pathlib import Path
from typing import Any

from etswarm.agents.node import AgentNode, AgentOutcome, CoordinatorLost
from etswarm.bus.transport import MemoryBus
from etswarm.coordinator.launch import make_run_document
from etswarm.coordinator.request import RunRequest
from etswarm.coordinator.spec import CoordinatorOutcome, Waits
from etswarm.coordinator.virtual import VirtualCoordinator
from etswarm.recorder.node import RecorderNode
from etswarm.topology import Topology
from etswarm.topology.load import effective_document, load_document
from etswarm.topology.model import FloatArray


def run_in_threads(
    topology: Topology, x0: FloatArray, t_end: float, recording: Path | None = None, run_id: str = "t1",
    faults: Any = None, max_silence: float | None = None,
) -> tuple[CoordinatorOutcome, dict[str, AgentOutcome], dict[str, Any] | None]:
    """A crashed agent's node stops handling messages and closes (its thread cannot SIGKILL)."""
    broker = MemoryBus()
    document, _ = load_document(topology.source)
    doc = make_run_document(
        run_id, effective_document(document, {"horizon": t_end}), topology, x0, t_end, faults, max_silence
    )
    coord_node = broker.node()
    spec = RunRequest(run_id, topology, x0, t_end, faults, max_silence, doc)
    coord = VirtualCoordinator(
        coord_node, spec, expect_recorder=recording is not None, waits=Waits(join=10, step=10)
    )
    coord.serve()
    outcomes: dict[str, AgentOutcome] = {}
    errors: list[BaseException] = []
    verification: dict[str, Any] = {}

    def agent_main(a: str) -> None:
        node = broker.node()
        try:
            outcomes[a] = AgentNode(node, run_id, a, config_timeout=5, kill=node.close).run()
        except BaseException as exc:  # surfaced by the caller
            errors.append(exc)
        finally:
            node.close()

    def recorder_main() -> None:
        assert recording is not None
        try:
            verification.update(RecorderNode(broker.node(), run_id, recording, finish_timeout=5).run())
        except BaseException as exc:
            errors.append(exc)

    threads = [threading.Thread(target=agent_main, args=(a,), daemon=True) for a in topology.agents]
    if recording is not None:
        threads.append(threading.Thread(target=recorder_main, daemon=True))
    for th in threads:
        th.start()
    try:
        result = coord.run()
    except BaseException as exc:
        coord_node.close()  # the others see the coordinator leave, as they would over zenoh
        for th in threads:
            th.join(timeout=10)
        causes = [e for e in errors if not isinstance(e, CoordinatorLost)]
        raise causes[0] if causes else exc from None  # the cause, not the coordinator's view of it
    for th in threads:
        th.join(timeout=10)
    if errors:
        raise errors[0]
    return result, outcomes, (verification or None)
