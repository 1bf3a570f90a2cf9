"""docker-compose.yml cannot run here (no docker engine): run the commands its services run."""

from __future__ import annotations

import json
import subprocess
from pathlib import Path
from typing import Any

import pytest
import yaml

from tests.helpers import exact_trigger_times
from tests.procs import CLI, end_group, fresh_endpoint

pytestmark = [pytest.mark.processes, pytest.mark.slow]
ROOT = Path(__file__).resolve().parents[1]


def _services(*files: str) -> dict[str, Any]:
    """The services of compose files merged as `docker compose -f A -f B` does for commands."""
    services: dict[str, Any] = {}
    for name in files:
        for service, spec in yaml.safe_load((ROOT / name).read_text())["services"].items():
            services.setdefault(service, {}).update(spec)
    return services


def _run_services(services: dict[str, Any], replace: dict[str, str], router: list[str]) -> dict[str, Any]:
    """Start ``router``, then the coordinator, recorder and agents with their compose commands
    (``replace``: what compose's hosts, mounts and interpolation stand for here); the summary."""
    def argv(name: str) -> list[str]:
        cmd = list(services[name]["command"])
        for old, new in replace.items():
            cmd = [c.replace(old, new) for c in cmd]
        assert cmd[0] == "etswarm"
        return [*CLI, *cmd[1:]]

    router_proc = subprocess.Popen(router, stderr=subprocess.DEVNULL, process_group=0)
    procs: list[subprocess.Popen[bytes]] = []
    try:
        others = [n for n in services if n not in ("router", "coordinator")]
        assert sorted(others) == ["agent-1", "agent-2", "agent-3", "agent-4", "agent-5", "recorder"]
        coordinator = subprocess.Popen(
            [*argv("coordinator"), "--json"], stdout=subprocess.PIPE, stderr=subprocess.PIPE,
            process_group=router_proc.pid,
        )  # fmt: skip
        procs.append(coordinator)
        for name in others:
            p = subprocess.Popen(argv(name), stderr=subprocess.DEVNULL, process_group=router_proc.pid)
            procs.append(p)
        out, err = coordinator.communicate(timeout=180)
        assert coordinator.returncode == 0, err
        for p in procs[1:]:
            assert p.wait(timeout=60) == 0
    finally:
        end_group(router_proc.pid, [router_proc, *procs])
    summary: dict[str, Any] = json.loads(out)
    assert summary["verification"]["ok"]
    assert summary["recorded_broadcasts"] == summary["total_broadcasts"]
    return summary


@pytest.mark.parametrize("clock", ["virtual", "realtime"])
def test_compose_services_run_the_swarm_through_a_router(clock: str, tmp_path: Path) -> None:
    """Router, external coordinator, recorder and five agents joined only through the router,
    on the clock ETSWARM_CLOCK selects (compose's ${VAR:-default} interpolation done here)."""
    services = _services("docker-compose.yml")
    assert services["router"]["image"].startswith("eclipse/zenoh")
    endpoint = fresh_endpoint()
    replace = {"tcp/router:7447": endpoint, "/out": str(tmp_path), "${ETSWARM_CLOCK:-virtual}": clock}
    # The eclipse/zenoh router stands in as `etswarm router` (same role: a plain zenoh router).
    summary = _run_services(services, replace, [*CLI, "router", "--listen", endpoint])
    assert summary["clock"] == clock
    if clock == "virtual":
        assert summary["trigger_times"] == exact_trigger_times("paper-g1")
    else:
        assert summary["consensus_error"] < 1e-2
    assert (tmp_path / "compose" / "recording.mcap").is_file()
    assert (tmp_path / "compose" / "summary.json").is_file()


def test_the_secure_compose_variant_runs_over_mutual_tls(tmp_path: Path) -> None:
    """docker-compose.secure.yml: every link on tls/, each member by its certificate, its files
    as secrets; the run verifies and matches simulate (zenohd -c router.json5 stands in as
    `etswarm router --credentials router.json5`)."""
    services = _services("docker-compose.yml", "docker-compose.secure.yml")
    secrets = tmp_path / "secrets"
    make = [*CLI, "credentials", "paper-g1", "--run-id", "compose", "--tls", "--router-host", "127.0.0.1"]
    make += ["--mount", str(secrets), "--out", str(secrets)]
    subprocess.run(make, check=True, capture_output=True, timeout=60)
    router_cmd = services["router"]["command"]
    assert router_cmd[:2] == ["-c", "/run/secrets/router.json5"] and "tls/0.0.0.0:7447" in router_cmd
    endpoint = "tls/" + fresh_endpoint()[len("tcp/") :]
    replace = {"tls/router:7447": endpoint, "/run/secrets": str(secrets), "/out": str(tmp_path),
               "${ETSWARM_CLOCK:-virtual}": "virtual"}  # fmt: skip
    for name, spec in services.items():  # each service gets only its own files
        if name != "router":
            own = {f"{name}.json5", f"{name}.pem", f"{name}.key", "ca.pem"}
            assert set(spec["secrets"]) == own, name
    router = [*CLI, "router", "--listen", endpoint, "--credentials", str(secrets / "router.json5")]
    summary = _run_services(services, replace, router)
    assert summary["security"] == "tls"
    assert summary["trigger_times"] == exact_trigger_times("paper-g1")
