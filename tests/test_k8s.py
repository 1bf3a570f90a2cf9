"""`etswarm deploy k8s` (issue 28): the manifests validate against the Kubernetes schemas (offline:
kubernetes-validate carries them), and every container's command, run here as its pod would run
it (the agents' Indexed Job pod by pod, JOB_COMPLETION_INDEX set), gives simulate's run bit for
bit through a router."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path
from typing import Any

import kubernetes_validate
import pytest
import yaml

from tests.helpers import exact_trigger_times, main_error
from tests.procs import CLI, end_group, fresh_endpoint

ROOT = Path(__file__).resolve().parents[1]


def _deploy(tmp_path: Path, *argv: str) -> list[dict[str, Any]]:
    """``etswarm deploy k8s ARGV`` in-process: the objects of the manifest file it wrote."""
    from etswarm.cli.main import main

    out = tmp_path / "k8s.yaml"
    assert main(["deploy", "k8s", *argv, "--out", str(out)]) == 0
    return [d for d in yaml.safe_load_all(out.read_text()) if d is not None]


@pytest.mark.pure
@pytest.mark.parametrize(("topology", "per_pod", "pods"), [("paper-g1", 2, 3), ("random-1000", 25, 40)])
def test_the_manifests_validate_against_the_kubernetes_schemas(
    topology: str, per_pod: int, pods: int, tmp_path: Path
) -> None:
    """5 and 1000 agents: every object valid (strict: no unknown field) for Kubernetes 1.30 and the
    newest schemas kubernetes-validate has; the agents an Indexed Job of ceil(n / M) pods."""
    docs = _deploy(tmp_path, topology, "--agents-per-pod", str(per_pod))
    kinds = [d["kind"] for d in docs]
    assert kinds == ["Service", "Deployment", "PersistentVolumeClaim", "Job", "Job"]
    for version in ("1.30.0", kubernetes_validate.utils.latest_version()):
        for d in docs:
            kubernetes_validate.validate(d, version, strict=True)
    agents = docs[-1]["spec"]
    assert agents["completionMode"] == "Indexed" and agents["completions"] == agents["parallelism"] == pods
    router = docs[1]["spec"]["template"]["spec"]["containers"][0]["args"]
    assert "--no-multicast-scouting" in router


@pytest.mark.pure
def test_a_topology_file_goes_in_a_config_map(tmp_path: Path) -> None:
    """A generated network: its text in a ConfigMap mounted where the coordinator reads it."""
    from etswarm.cli.main import main

    net = tmp_path / "net.yaml"
    assert main(["generate", "--agents", "12", "--seed", "3", "--out", str(net)]) == 0
    docs = _deploy(tmp_path, str(net), "--run-id", "net12")
    maps = [d for d in docs if d["kind"] == "ConfigMap"]
    assert len(maps) == 1 and maps[0]["data"]["net.yaml"] == net.read_text()
    for d in docs:
        kubernetes_validate.validate(d, kubernetes_validate.utils.latest_version(), strict=True)
    control = next(d for d in docs if d["metadata"]["name"] == "net12-control")
    assert "/topologies/net.yaml" in control["spec"]["template"]["spec"]["containers"][0]["command"]


@pytest.mark.pure
@pytest.mark.parametrize(("argv", "needle"), [(["--run-id", "Big_Run"], "Kubernetes names"),
                                              (["--agents-per-pod", "0"], "from 1 to 10000")])  # fmt: skip
def test_bad_options_are_one_line_and_exit_2(
    argv: list[str], needle: str, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    """A run id that cannot name Kubernetes objects, no agents a pod: one line, nothing written."""
    main_error(capsys, ["deploy", "k8s", "paper-g1", *argv, "--out", str(tmp_path / "k.yaml")], needle)
    assert not (tmp_path / "k.yaml").exists()


@pytest.mark.processes
@pytest.mark.slow
def test_every_container_runs_here_as_its_pod_would_and_gives_simulate_bit_for_bit(tmp_path: Path) -> None:
    """paper-g1, two agents a pod: the router (etswarm router standing in for the zenoh image), the
    control Job's coordinator and recorder, and each pod of the agents' Indexed Job with its
    JOB_COMPLETION_INDEX, their commands as the manifests give them, the Service's name and the
    claim's mount replaced by what they stand for here."""
    docs = _deploy(tmp_path, "paper-g1", "--agents-per-pod", "2", "--run-id", "k8s")
    endpoint = fresh_endpoint()
    (tmp_path / "k8s").mkdir()

    def here(cmd: list[str]) -> list[str]:
        return [c.replace("tcp/k8s-router:7447", endpoint).replace("/out/", f"{tmp_path}/") for c in cmd]

    control = docs[3]["spec"]["template"]["spec"]["containers"]
    agents = docs[4]["spec"]
    env = {**os.environ, "PATH": f"{Path(sys.executable).parent}:{os.environ['PATH']}"}
    router = subprocess.Popen([*CLI, "router", "--listen", endpoint], stderr=subprocess.DEVNULL,
                              process_group=0)  # fmt: skip
    procs: list[subprocess.Popen[bytes]] = []
    try:
        coordinator, recorder = (here(c["command"]) for c in control)
        assert coordinator[0] == recorder[0] == "etswarm"
        coord = subprocess.Popen([*CLI, *coordinator[1:]], stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                                 process_group=router.pid, cwd=tmp_path)  # fmt: skip
        procs.append(coord)
        procs.append(subprocess.Popen([*CLI, *recorder[1:]], stderr=subprocess.DEVNULL,
                                      process_group=router.pid))  # fmt: skip
        command = here(agents["template"]["spec"]["containers"][0]["command"])
        assert command[:2] == ["sh", "-c"]
        for k in range(agents["completions"]):  # the Indexed Job's pods
            procs.append(subprocess.Popen(command, env={**env, "JOB_COMPLETION_INDEX": str(k)}, cwd=tmp_path,
                                          stderr=subprocess.DEVNULL, process_group=router.pid))  # fmt: skip
        out, err = coord.communicate(timeout=180)
        assert coord.returncode == 0, err
        for p in procs[1:]:
            assert p.wait(timeout=60) == 0
    finally:
        end_group(router.pid, [router, *procs])
    summary = json.loads(out)
    assert summary["verification"]["ok"] and summary["recorded_broadcasts"] == summary["total_broadcasts"]
    assert summary["trigger_times"] == exact_trigger_times("paper-g1")
    assert (tmp_path / "k8s" / "recording.mcap").is_file()
