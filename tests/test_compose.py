"""docker-compose.yml cannot run here (no docker engine): run the commands its services run."""

from __future__ import annotations

import contextlib
import json
import os
import signal
import subprocess
from pathlib import Path

import pytest
import yaml

from coordinator.simulate import initial_states, simulate
from tests.procs import CLI, fresh_endpoint
from topology import load_topology

pytestmark = pytest.mark.slow
ROOT = Path(__file__).resolve().parents[1]


@pytest.mark.parametrize("clock", ["virtual", "realtime"])
def test_compose_services_run_the_swarm_through_a_router(clock: str, tmp_path: Path) -> None:
    """Router, external coordinator, recorder and five agents joined only through the router,
    on the clock ETSWARM_CLOCK selects (compose's ${VAR:-default} interpolation done here)."""
    compose = yaml.safe_load((ROOT / "docker-compose.yml").read_text())
    services = compose["services"]
    assert services["router"]["image"].startswith("eclipse/zenoh")
    endpoint = fresh_endpoint()

    def argv(name: str) -> list[str]:
        cmd = [
            c.replace("tcp/router:7447", endpoint).replace("/out", str(tmp_path))
            .replace("${ETSWARM_CLOCK:-virtual}", clock)
            for c in services[name]["command"]
        ]  # fmt: skip
        assert cmd[0] == "etswarm"
        return [*CLI, *cmd[1:]]

    # The eclipse/zenoh router stands in as `etswarm router` (same role: a plain zenoh router).
    router = subprocess.Popen(
        [*CLI, "router", "--listen", endpoint], stderr=subprocess.DEVNULL, process_group=0
    )
    procs: list[subprocess.Popen[bytes]] = []
    try:
        others = [n for n in services if n not in ("router", "coordinator")]
        assert sorted(others) == ["agent-1", "agent-2", "agent-3", "agent-4", "agent-5", "recorder"]
        coordinator = subprocess.Popen(
            [*argv("coordinator"), "--json"], stdout=subprocess.PIPE, stderr=subprocess.PIPE,
            process_group=router.pid,
        )  # fmt: skip
        procs.append(coordinator)
        for name in others:
            procs.append(subprocess.Popen(argv(name), stderr=subprocess.DEVNULL, process_group=router.pid))
        out, err = coordinator.communicate(timeout=180)
        assert coordinator.returncode == 0, err
        for p in procs[1:]:
            assert p.wait(timeout=60) == 0
    finally:
        with contextlib.suppress(ProcessLookupError):
            os.killpg(router.pid, signal.SIGTERM)
        for p in [router, *procs]:
            try:
                p.wait(timeout=10)
            except subprocess.TimeoutExpired:
                p.kill()
    summary = json.loads(out)
    assert summary["verification"]["ok"]
    assert summary["recorded_broadcasts"] == summary["total_broadcasts"]
    t = load_topology("paper-g1")
    exact = simulate(t, initial_states(t, 0))
    assert summary["clock"] == clock
    if clock == "virtual":
        assert summary["trigger_times"] == {r.agent: r.trigger_times for r in exact.reports}
    else:
        assert summary["consensus_error"] < 1e-2
    assert (tmp_path / "compose" / "recording.mcap").is_file()
    assert (tmp_path / "compose" / "summary.json").is_file()
