"""docker-compose.yml cannot run here (no docker engine): Debian's docker-compose validates and
resolves it (`config`: interpolation, merges, replicas), and the test runs the commands its
services run, one process per container, through a router."""

from __future__ import annotations

import json
import os
import shutil
import subprocess
import time
from pathlib import Path
from typing import Any

import pytest
import yaml

from tests.helpers import exact_trigger_times
from tests.procs import CLI, end_group, fresh_endpoint

pytestmark = [pytest.mark.processes, pytest.mark.slow]
ROOT = Path(__file__).resolve().parents[1]


def _config(*files: str, **env: str) -> dict[str, Any]:
    """`docker-compose -f A [-f B] config` with ``env``: the services as compose resolves them."""
    compose = shutil.which("docker-compose")
    if compose is None:
        pytest.fail("docker-compose (Debian's package) is needed to validate the compose files")
    argv = [compose, *(a for f in files for a in ("-f", str(ROOT / f))), "config"]
    env = {**os.environ, **env}
    done = subprocess.run(argv, capture_output=True, text=True, timeout=60, env=env, cwd=ROOT)
    assert done.returncode == 0, done.stderr
    services: dict[str, Any] = yaml.safe_load(done.stdout)["services"]
    return services


def _containers(services: dict[str, Any], scale: int | None = None) -> list[str]:
    """The containers `docker compose up [--scale agent=N]` starts, as service names (a service
    with replicas R stands R times)."""
    names = []
    for name, spec in services.items():
        replicas = (spec.get("deploy") or {}).get("replicas", 1)
        if name == "agent" and scale is not None:
            replicas = scale
        names += [name] * int(replicas)
    return names


def _run_services(
    services: dict[str, Any], replace: dict[str, str], router: list[str], scale: int | None = None
) -> dict[str, Any]:
    """Start ``router``, then every container but the router with its service's command
    (``replace``: what compose's hosts and mounts stand for here); the run's summary."""
    def argv(name: str) -> list[str]:
        cmd = [str(c) for c in services[name]["command"]]
        for old, new in replace.items():
            cmd = [c.replace(old, new) for c in cmd]
        assert cmd[0] == "etswarm"
        return [*CLI, *cmd[1:]]

    router_proc = subprocess.Popen(router, stderr=subprocess.DEVNULL, process_group=0)
    procs: list[subprocess.Popen[bytes]] = []
    try:
        coordinator = subprocess.Popen(
            [*argv("coordinator"), "--json"], stdout=subprocess.PIPE, stderr=subprocess.PIPE,
            process_group=router_proc.pid,
        )  # fmt: skip
        procs.append(coordinator)
        for name in _containers(services, scale):
            if name not in ("router", "coordinator"):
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
    """Router, external coordinator, recorder and five agent replicas that claim their ids,
    joined only through the router, on the clock ETSWARM_CLOCK selects."""
    services = _config("docker-compose.yml", ETSWARM_CLOCK=clock)
    assert services["router"]["image"].startswith("eclipse/zenoh")
    assert _containers(services).count("agent") == 5 and "--claim" in services["agent"]["command"]
    endpoint = fresh_endpoint()
    (tmp_path / "compose").mkdir()
    replace = {"tcp/router:7447": endpoint, "/out": str(tmp_path)}
    # The eclipse/zenoh router stands in as `etswarm router` (same role: a plain zenoh router).
    summary = _run_services(services, replace, [*CLI, "router", "--listen", endpoint])
    assert summary["clock"] == clock
    if clock == "virtual":
        assert summary["trigger_times"] == exact_trigger_times("paper-g1")
    else:
        assert summary["consensus_error"] < 1e-2
    assert (tmp_path / "compose" / "recording.mcap").is_file()
    assert (tmp_path / "compose" / "summary.json").is_file()


def test_any_topology_runs_in_compose_by_its_file_and_a_scale(tmp_path: Path) -> None:
    """A generated 12-agent network in ./topologies, ETSWARM_TOPOLOGY naming it and
    `--scale agent=12`: no file edited, every agent claims one id, simulate's trigger times."""
    topologies = tmp_path / "topologies"
    topologies.mkdir()
    generate = [*CLI, "generate", "--agents", "12", "--seed", "3", "--out", str(topologies / "net.yaml")]
    made = subprocess.run(generate, capture_output=True, timeout=60)
    assert made.returncode == 0, made.stderr
    services = _config("docker-compose.yml", ETSWARM_TOPOLOGY="/topologies/net.yaml")
    assert any(str(v).endswith("/topologies:/topologies:ro") for v in services["coordinator"]["volumes"])
    endpoint = fresh_endpoint()
    (tmp_path / "compose").mkdir()
    replace = {"tcp/router:7447": endpoint, "/out": str(tmp_path), "/topologies": str(topologies)}
    summary = _run_services(services, replace, [*CLI, "router", "--listen", endpoint], scale=12)
    assert len(summary["agents"]) == 12 and summary["topology"] != "paper-g1"
    expected = subprocess.run([*CLI, "simulate", str(topologies / "net.yaml"), "--x0-seed", "0", "--json"],
                              capture_output=True, text=True, timeout=120)  # fmt: skip
    assert summary["trigger_times"] == json.loads(expected.stdout)["trigger_times"]


def test_the_secure_compose_variant_runs_over_mutual_tls(tmp_path: Path) -> None:
    """docker-compose.secure.yml (generated; test_compose_file.py): every link on tls/, each
    member by its certificate, its files as secrets (one service per agent, none claimed); the
    run verifies and matches simulate (zenohd -c router.json5 stands in as `etswarm router
    --credentials router.json5`)."""
    services = _config("docker-compose.secure.yml")
    assert "agent" not in _containers(services)  # no claiming agent joins a secure run
    secrets = tmp_path / "secrets"
    make = [*CLI, "credentials", "paper-g1", "--run-id", "compose", "--tls", "--router-host", "127.0.0.1"]
    make += ["--mount", str(secrets), "--out", str(secrets)]
    subprocess.run(make, check=True, capture_output=True, timeout=60)
    router_cmd = services["router"]["command"]
    assert router_cmd[:2] == ["-c", "/run/secrets/router.json5"] and "tls/0.0.0.0:7447" in router_cmd
    endpoint = "tls/" + fresh_endpoint()[len("tcp/") :]
    (tmp_path / "compose").mkdir()
    replace = {"tls/router:7447": endpoint, "/run/secrets": str(secrets), "/out": str(tmp_path)}
    for name, spec in services.items():  # each service gets only its own files
        if name != "router":
            own = {f"{name}.json5", f"{name}.pem", f"{name}.key", "ca.pem"}
            assert {s["source"] if isinstance(s, dict) else s for s in spec["secrets"]} == own, name
    router = [*CLI, "router", "--listen", endpoint, "--credentials", str(secrets / "router.json5")]
    summary = _run_services(services, replace, router)
    assert summary["security"] == "tls"
    assert summary["trigger_times"] == exact_trigger_times("paper-g1")


def _generate(tmp_path: Path, topology: str, *more: str) -> tuple[Path, float]:
    """`etswarm credentials TOPOLOGY --compose` into ``tmp_path``: the compose file and the seconds taken."""
    compose = tmp_path / "docker-compose.secure.yml"
    make = [*CLI, "credentials", topology, "--run-id", "compose", *more, "--out", str(tmp_path / "secrets")]
    start = time.monotonic()
    done = subprocess.run([*make, "--compose", str(compose)], capture_output=True, text=True, timeout=120)
    assert done.returncode == 0, done.stderr
    return compose, time.monotonic() - start


def test_a_generated_secure_compose_file_runs_a_12_agent_network_over_mutual_tls(tmp_path: Path) -> None:
    """`credentials net.yaml --tls --compose FILE` for a generated 12-agent network: it validates,
    each agent service has exactly its own secrets, and its commands complete a verified run
    that matches simulate."""
    topologies = tmp_path / "topologies"
    topologies.mkdir()
    net = topologies / "net.yaml"
    generate = [*CLI, "generate", "--agents", "12", "--seed", "5", "--out", str(net)]
    subprocess.run(generate, check=True, capture_output=True, timeout=60)
    compose, _ = _generate(tmp_path, str(net), "--tls")
    services = _config(str(compose))
    agents = [n for n in services if n.startswith("agent-")]
    assert len(agents) == 12 and len(services) == 15
    for name in agents:
        own = {f"{name}.json5", f"{name}.pem", f"{name}.key", "ca.pem"}
        assert {s["source"] if isinstance(s, dict) else s for s in services[name]["secrets"]} == own, name
    local = tmp_path / "local"  # the same members' files, naming where they are here
    make = [*CLI, "credentials", str(net), "--run-id", "compose", "--tls", "--router-host", "127.0.0.1"]
    make += ["--mount", str(local), "--out", str(local)]
    subprocess.run(make, check=True, capture_output=True, timeout=60)
    endpoint = "tls/" + fresh_endpoint()[len("tcp/") :]
    (tmp_path / "compose").mkdir()
    replace = {"tls/router:7447": endpoint, "/run/secrets": str(local), "/out": str(tmp_path),
               "/topologies": str(topologies)}  # fmt: skip
    router = [*CLI, "router", "--listen", endpoint, "--credentials", str(local / "router.json5")]
    summary = _run_services(services, replace, router)
    assert summary["security"] == "tls" and len(summary["agents"]) == 12
    expected = subprocess.run([*CLI, "simulate", str(net), "--x0-seed", "0", "--json"],
                              capture_output=True, text=True, timeout=120)  # fmt: skip
    assert summary["trigger_times"] == json.loads(expected.stdout)["trigger_times"]


def test_a_1000_agent_secure_compose_file_is_generated_in_bounded_time_and_validates(tmp_path: Path) -> None:
    """random-1000: the credentials and the compose file in under 30 s, and compose resolves
    all 1003 services."""
    compose, seconds = _generate(tmp_path, "random-1000")
    assert seconds < 30, seconds
    assert len(_config(str(compose))) == 1003
