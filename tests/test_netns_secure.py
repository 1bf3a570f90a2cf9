"""A secure swarm over a chain of linked routers (issue 15): mutual TLS on every link, the
members' access control holding on every router.

The namespaces of tests/test_netns.py's chain (r1 - r2 - r3, the coordinator and recorder on
r1's side, agents 1 and 2 on r2, 3 to 5 on r3) and one more host, an attacker's. The routers run
``etswarm router --credentials router-<n>.json5`` of ``etswarm credentials --tls --routers 3``
and link over tls/; every member joins with its own certificate. The attacker
(tests/netns_attacker.py) sits on r3, the far router: holding agent 3's valid certificate it
forges agent 2's state, holding the recorder's it grants and stops, and with no certificate or
one of another CA it tries to join at r3 and at r2.
"""

from __future__ import annotations

import json
import os
import subprocess
from collections.abc import Iterator
from pathlib import Path

import pytest

from tests.helpers import exact_trigger_times
from tests.procs import CLI, end_group
from tests.test_netns import AGENTS, HOME_ROUTER, _in, _namespaces

pytestmark = [pytest.mark.processes, pytest.mark.slow]

SUBNET = "10.213.79"  # only inside the namespaces the fixture makes
ROOT = Path(__file__).resolve().parent.parent


@pytest.fixture
def chain() -> Iterator[dict[str, str]]:
    """Namespaces {role: name}: r1, r2, r3, control, attacker and an agent host per agent."""
    tag = f"esc{os.getpid() % 100000}"  # not the names of tests/test_netns.py's fixtures
    roles = {"r1": f"{tag}-r1", "r2": f"{tag}-r2", "r3": f"{tag}-r3", "control": f"{tag}-c",
             "attacker": f"{tag}-x", **{f"agent-{a}": f"{tag}-a{a}" for a in AGENTS}}  # fmt: skip
    with _namespaces(tag, SUBNET, roles) as made:
        yield made


def _credentials(folder: Path, run_id: str, address: dict[str, str]) -> None:
    """``etswarm credentials paper-g1 --tls --routers 3`` into ``folder``, each router's
    certificate naming its own address."""
    hosts = [f"--router-host={n}={address[f'r{n}']}" for n in (1, 2, 3)]
    argv = [*CLI, "credentials", "paper-g1", "--run-id", run_id, "--tls", "--routers", "3", *hosts]
    subprocess.run([*argv, "--out", str(folder)], check=True, capture_output=True, timeout=60)


@pytest.mark.parametrize("clock", ["virtual", "realtime"])
def test_a_secure_swarm_over_a_chain_of_three_routers(
    clock: str, chain: dict[str, str], tmp_path: Path
) -> None:
    """Three routers linked over mutual TLS: the virtual run matches simulate bit for bit, the
    real-time run verifies every count, both as secure runs; on the virtual run the attacker's
    forgeries at r3 are dropped (nobody receives them, the trigger times are simulate's), and at
    r3 and r2 no certificate or one of another CA cannot join."""
    address = {name: f"{SUBNET}.{k}" for k, name in enumerate(chain, start=1)}
    endpoint = {r: f"tls/{address[r]}:7447" for r in ("r1", "r2", "r3")}
    run_id = f"schain-{clock}"
    creds, foreign = tmp_path / "creds", tmp_path / "foreign"
    _credentials(creds, run_id, address)
    _credentials(foreign, run_id, address)  # the same names and run, another CA
    t_end = ["--t-end", "30"] if clock == "virtual" else []  # room for the attacks (FORGED is at t = 29)

    def router(r: str, *link: str) -> list[str]:
        own = str(creds / f"router-{r[1]}.json5")
        return _in(chain[r], "router", "--listen", endpoint[r], "--credentials", own, *link)

    first = subprocess.Popen(router("r1"), stderr=subprocess.DEVNULL, process_group=0)
    group = first.pid
    procs: list[subprocess.Popen[bytes]] = []
    try:
        for r, upstream in (("r2", "r1"), ("r3", "r2")):
            argv = router(r, "--connect", endpoint[upstream])
            procs.append(subprocess.Popen(argv, stderr=subprocess.DEVNULL, process_group=group))
        (tmp_path / "out").mkdir()
        coordinator = subprocess.Popen(
            _in(chain["control"], "run", "paper-g1", "--x0-seed", "0", "--clock", clock, *t_end,
                "--run-id", run_id, "--tls", "--credentials", str(creds), "--connect", endpoint["r1"],
                "--external", "--json", "--out", str(tmp_path / "out")),
            stdout=subprocess.PIPE, stderr=subprocess.PIPE, process_group=group,
        )  # fmt: skip
        procs.append(coordinator)
        record = _in(chain["control"], "record", "--run-id", run_id, "--connect", endpoint["r1"],
                     "--credentials", str(creds / "recorder.json5"),
                     "--out", str(tmp_path / "out" / "recording.mcap"), "--timeout", "60")  # fmt: skip
        procs.append(subprocess.Popen(record, stderr=subprocess.DEVNULL, process_group=group))
        for a in AGENTS:
            argv = _in(chain[f"agent-{a}"], "agent", "--run-id", run_id, "--id", a, "--connect",
                       endpoint[HOME_ROUTER[a]], "--credentials", str(creds / f"agent-{a}.json5"),
                       "--timeout", "60")  # fmt: skip
            procs.append(subprocess.Popen(argv, stderr=subprocess.DEVNULL, process_group=group))
        attack = ["ip", "netns", "exec", chain["attacker"], CLI[0], "-m", "tests.netns_attacker",
                  endpoint["r3"], endpoint["r2"], run_id, str(creds), str(foreign),
                  *(["--forge"] if clock == "virtual" else [])]  # fmt: skip
        attacker = subprocess.Popen(attack, stdout=subprocess.PIPE, stderr=subprocess.PIPE, cwd=ROOT,
                                    process_group=group)  # fmt: skip
        procs.append(attacker)
        found, why = attacker.communicate(timeout=120)
        assert attacker.returncode == 0, why
        out, err = coordinator.communicate(timeout=180)
        assert coordinator.returncode == 0, err
        for p in procs[3:-1]:  # the recorder and the agents
            assert p.wait(timeout=60) == 0
    finally:
        end_group(group, [first, *procs])
    attacked = json.loads(found)
    assert all(attacked["refused"].values()), attacked["refused"]  # at r3 and r2
    assert attacked["own_certificate_joins"]  # where agent 3's own certificate does
    summary = json.loads(out)
    assert summary["security"] == "tls" and summary["verification"]["ok"]
    assert summary["recorded_broadcasts"] == summary["total_broadcasts"]
    assert sum(summary["rejected"].values()) == 0  # nothing forged reached anyone, not even to be refused
    if clock == "virtual":
        assert attacked["t_at_forgery"] < 29.0 and attacked["agent1_after"] > 0  # mid-run, ahead of it
        assert attacked["agent2_seqs"] and 10**6 not in attacked["agent2_seqs"]  # agent 2's own only
        assert summary["trigger_times"] == exact_trigger_times("paper-g1", 30.0)
    else:
        assert summary["consensus_error"] < 1e-2
