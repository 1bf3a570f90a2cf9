"""A swarm across (simulated) machines: network namespaces joined by one bridge.

The router in one namespace, the coordinator and the recorder in another, every agent in its
own with its own address; they meet only through the router's TCP endpoint, as on real
machines. The namespaces, veth pairs and the bridge (itself in a namespace of its own, so the
test touches none of the host's interfaces) are made and removed by the test; where they
cannot be made (no root, no `ip`), the test is skipped saying why.
"""

from __future__ import annotations

import contextlib
import json
import os
import shutil
import subprocess
from collections.abc import Iterator
from pathlib import Path

import pytest

from tests.helpers import exact_trigger_times
from tests.procs import CLI, end_group

pytestmark = [pytest.mark.processes, pytest.mark.slow]

AGENTS = ["1", "2", "3", "4", "5"]
SUBNET = "10.213.77"  # only inside the namespaces this test makes
ROUTER = f"{SUBNET}.1"


def _ip(*args: str) -> None:
    subprocess.run(["ip", *args], check=True, capture_output=True, text=True, timeout=10)


@contextlib.contextmanager
def _namespaces(tag: str, subnet: str, roles: dict[str, str]) -> Iterator[dict[str, str]]:
    """The namespaces ``roles`` {role: name}, each with eth0 at ``subnet``.k on one bridge (itself
    in a namespace of its own), removed on the way out; skip where they cannot be made."""
    if os.geteuid() != 0 or shutil.which("ip") is None:
        pytest.skip("network namespaces need root and iproute2's `ip`")
    bridge = f"{tag}-br"
    made: list[str] = []
    try:
        try:
            _ip("netns", "add", bridge)
        except subprocess.CalledProcessError as exc:
            pytest.skip(f"cannot make a network namespace here: {exc.stderr.strip()}")
        made.append(bridge)
        _ip("-n", bridge, "link", "add", "br0", "type", "bridge")
        _ip("-n", bridge, "link", "set", "br0", "up")
        for k, ns in enumerate(roles.values(), start=1):
            _ip("netns", "add", ns)
            made.append(ns)
            _ip("link", "add", f"v{k}", "netns", bridge, "type", "veth", "peer", "name", "eth0", "netns", ns)
            _ip("-n", bridge, "link", "set", f"v{k}", "master", "br0", "up")
            _ip("-n", ns, "addr", "add", f"{subnet}.{k}/24", "dev", "eth0")
            _ip("-n", ns, "link", "set", "eth0", "up")
            _ip("-n", ns, "link", "set", "lo", "up")
        yield roles
    finally:
        for ns in reversed(made):
            with contextlib.suppress(subprocess.CalledProcessError, subprocess.TimeoutExpired):
                _ip("netns", "del", ns)


@pytest.fixture
def hosts() -> Iterator[dict[str, str]]:
    """Namespaces {role: name}: router, control (coordinator and recorder), agent-<id>."""
    tag = f"ets{os.getpid() % 100000}"
    roles = {"router": f"{tag}-r", "control": f"{tag}-c", **{f"agent-{a}": f"{tag}-a{a}" for a in AGENTS}}
    with _namespaces(tag, SUBNET, roles) as made:
        yield made


def _in(ns: str, *argv: str) -> list[str]:
    return ["ip", "netns", "exec", ns, *CLI, *argv]


@pytest.mark.parametrize("clock", ["virtual", "realtime"])
def test_a_swarm_across_namespaces_runs_through_the_router(
    clock: str, hosts: dict[str, str], tmp_path: Path
) -> None:
    """paper-g1 with each agent on its own host: virtual matches simulate bit for bit; real time
    verifies every count and reaches consensus."""
    endpoint = f"tcp/{ROUTER}:7447"
    run_id = f"ns-{clock}"
    router = subprocess.Popen(
        _in(hosts["router"], "router", "--listen", endpoint), stderr=subprocess.DEVNULL, process_group=0
    )
    group = router.pid
    procs: list[subprocess.Popen[bytes]] = []
    try:
        coordinator = subprocess.Popen(
            _in(hosts["control"], "run", "paper-g1", "--x0-seed", "0", "--clock", clock, "--run-id", run_id,
                "--connect", endpoint, "--external", "--json", "--out", str(tmp_path / "out")),
            stdout=subprocess.PIPE, stderr=subprocess.PIPE, process_group=group,
        )  # fmt: skip
        procs.append(coordinator)
        record = _in(hosts["control"], "record", "--run", run_id, "--connect", endpoint,
                     "--out", str(tmp_path / "out" / "recording.mcap"), "--timeout", "60")  # fmt: skip
        procs.append(subprocess.Popen(record, stderr=subprocess.DEVNULL, process_group=group))
        for a in AGENTS:
            argv = _in(hosts[f"agent-{a}"], "agent", "--run", run_id, "--id", a, "--connect", endpoint,
                       "--timeout", "60")  # fmt: skip
            procs.append(subprocess.Popen(argv, stderr=subprocess.DEVNULL, process_group=group))
        out, err = coordinator.communicate(timeout=180)
        assert coordinator.returncode == 0, err
        for p in procs[1:]:
            assert p.wait(timeout=60) == 0
    finally:
        end_group(group, [router, *procs])
    summary = json.loads(out)
    assert summary["verification"]["ok"]
    assert summary["recorded_broadcasts"] == summary["total_broadcasts"]
    if clock == "virtual":
        assert summary["trigger_times"] == exact_trigger_times("paper-g1")
    else:
        assert summary["consensus_error"] < 1e-2
        assert summary["delivery_delay_ms"]["p50"] is not None


@pytest.fixture
def chain() -> Iterator[dict[str, str]]:
    """Namespaces for three routers in a chain: r1 (with the coordinator and recorder host
    `control`), r2 and r3, and an agent host per agent; one bridge joins them all."""
    tag = f"etc{os.getpid() % 100000}"
    roles = {"r1": f"{tag}-r1", "r2": f"{tag}-r2", "r3": f"{tag}-r3", "control": f"{tag}-c",
             **{f"agent-{a}": f"{tag}-a{a}" for a in AGENTS}}  # fmt: skip
    with _namespaces(tag, CHAIN_SUBNET, roles) as made:
        yield made


CHAIN_SUBNET = "10.213.78"  # only inside the namespaces the chain fixture makes
# agents 1 and 2 reach the swarm through r2, agents 3 to 5 through r3; r3 -> r2 -> r1
HOME_ROUTER = {"1": "r2", "2": "r2", "3": "r3", "4": "r3", "5": "r3"}


@pytest.mark.parametrize("clock", ["virtual", "realtime"])
def test_a_swarm_over_a_chain_of_three_routers(clock: str, chain: dict[str, str], tmp_path: Path) -> None:
    """Routers on three hosts linked in a chain (etswarm router --connect), the coordinator and
    recorder on r1's side, the agents on r2 and r3: the virtual run matches simulate bit for
    bit, the real-time run verifies every count."""
    address = {name: f"{CHAIN_SUBNET}.{k}" for k, name in enumerate(chain, start=1)}
    endpoint = {r: f"tcp/{address[r]}:7447" for r in ("r1", "r2", "r3")}
    run_id = f"chain-{clock}"
    first = subprocess.Popen(_in(chain["r1"], "router", "--listen", endpoint["r1"]),
                             stderr=subprocess.DEVNULL, process_group=0)  # fmt: skip
    group = first.pid
    procs: list[subprocess.Popen[bytes]] = []
    try:
        for r, upstream in (("r2", "r1"), ("r3", "r2")):
            argv = _in(chain[r], "router", "--listen", endpoint[r], "--connect", endpoint[upstream])
            procs.append(subprocess.Popen(argv, stderr=subprocess.DEVNULL, process_group=group))
        (tmp_path / "out").mkdir()
        coordinator = subprocess.Popen(
            _in(chain["control"], "run", "paper-g1", "--x0-seed", "0", "--clock", clock, "--run-id", run_id,
                "--connect", endpoint["r1"], "--external", "--json", "--out", str(tmp_path / "out")),
            stdout=subprocess.PIPE, stderr=subprocess.PIPE, process_group=group,
        )  # fmt: skip
        procs.append(coordinator)
        record = _in(chain["control"], "record", "--run-id", run_id, "--connect", endpoint["r1"],
                     "--out", str(tmp_path / "out" / "recording.mcap"), "--timeout", "60")  # fmt: skip
        procs.append(subprocess.Popen(record, stderr=subprocess.DEVNULL, process_group=group))
        for a in AGENTS:
            argv = _in(chain[f"agent-{a}"], "agent", "--run-id", run_id, "--id", a,
                       "--connect", endpoint[HOME_ROUTER[a]], "--timeout", "60")  # fmt: skip
            procs.append(subprocess.Popen(argv, stderr=subprocess.DEVNULL, process_group=group))
        out, err = coordinator.communicate(timeout=180)
        assert coordinator.returncode == 0, err
        for p in procs[3:]:
            assert p.wait(timeout=60) == 0
    finally:
        end_group(group, [first, *procs])
    summary = json.loads(out)
    assert summary["verification"]["ok"]
    assert summary["recorded_broadcasts"] == summary["total_broadcasts"]
    if clock == "virtual":
        assert summary["trigger_times"] == exact_trigger_times("paper-g1")
    else:
        assert summary["consensus_error"] < 1e-2


ROUNDS_SUBNET = "10.213.79"  # only inside the namespaces the rounds test makes


def test_rounds_of_several_events_over_a_chain_of_routers_are_bit_for_bit(tmp_path: Path) -> None:
    """random-60 to t = 0.3 over three hosts each behind its own router (r3 -> r2 -> r1), twenty
    agents a host (`etswarm agents --ids k/3`): the virtual clock's rounds hold several events
    (the dynamic law's lookahead) and the run is simulate's bit for bit."""
    tag = f"etr{os.getpid() % 100000}"
    roles = {"r1": f"{tag}-r1", "r2": f"{tag}-r2", "r3": f"{tag}-r3", "control": f"{tag}-c",
             "h1": f"{tag}-h1", "h2": f"{tag}-h2", "h3": f"{tag}-h3"}  # fmt: skip
    with _namespaces(tag, ROUNDS_SUBNET, roles) as ns:
        address = {name: f"{ROUNDS_SUBNET}.{k}" for k, name in enumerate(ns, start=1)}
        endpoint = {r: f"tcp/{address[r]}:7447" for r in ("r1", "r2", "r3")}
        first = subprocess.Popen(_in(ns["r1"], "router", "--listen", endpoint["r1"]),
                                 stderr=subprocess.DEVNULL, process_group=0)  # fmt: skip
        group = first.pid
        procs: list[subprocess.Popen[bytes]] = []
        try:
            for r, upstream in (("r2", "r1"), ("r3", "r2")):
                argv = _in(ns[r], "router", "--listen", endpoint[r], "--connect", endpoint[upstream])
                procs.append(subprocess.Popen(argv, stderr=subprocess.DEVNULL, process_group=group))
            (tmp_path / "out").mkdir()
            coordinator = subprocess.Popen(
                _in(ns["control"], "run", "random-60", "--x0-seed", "0", "--t-end", "0.3", "--run-id",
                    "rounds", "--connect", endpoint["r1"], "--external", "--json", "--out",
                    str(tmp_path / "out")),
                stdout=subprocess.PIPE, stderr=subprocess.PIPE, process_group=group,
            )  # fmt: skip
            procs.append(coordinator)
            record = _in(ns["control"], "record", "--run-id", "rounds", "--connect", endpoint["r1"],
                         "--out", str(tmp_path / "out" / "recording.mcap"), "--timeout", "60")  # fmt: skip
            procs.append(subprocess.Popen(record, stderr=subprocess.DEVNULL, process_group=group))
            for k, (host, router) in enumerate((("h1", "r1"), ("h2", "r2"), ("h3", "r3")), start=1):
                argv = _in(ns[host], "agents", "--run-id", "rounds", "--ids", f"{k}/3", "--connect",
                           endpoint[router], "--timeout", "60", "--logs",
                           str(tmp_path / f"logs{k}"))  # fmt: skip
                procs.append(subprocess.Popen(argv, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL,
                                              process_group=group))  # fmt: skip
            out, err = coordinator.communicate(timeout=300)
            assert coordinator.returncode == 0, err
            for p in procs[3:]:
                assert p.wait(timeout=60) == 0
        finally:
            end_group(group, [first, *procs])
    summary = json.loads(out)
    assert summary["verification"]["ok"]
    assert summary["trigger_times"] == exact_trigger_times("random-60", 0.3)
    timing = summary["timing"]
    assert timing["rounds"] < timing["events"] and timing["batch_p90"] >= 2  # rounds of several events
