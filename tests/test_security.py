"""Secure runs (issue 10): authenticated members and per-key access control on the router.

Each test is a real run over zenoh on loopback, attacked during the run by an outside client
with no credentials, a wrong password, an agent's credentials used on another agent's key, and
the recorder's used to grant or stop; and the same attacks on a run without --secure, to show
the threat model's other column.
"""

from __future__ import annotations

import json
import subprocess
import time
from pathlib import Path
from typing import Any

import msgpack
import pytest

from etswarm.bus.keys import RunKeys
from etswarm.bus.messages import ControlMsg, GrantMsg, StateMsg, encode
from etswarm.bus.session import RouterUnreachable, connect_bus
from etswarm.security.credentials import read_member
from tests.helpers import assert_one_line_error, exact_trigger_times, wait_until
from tests.procs import CLI, end_group, fresh_endpoint, run_cli, start_run

pytestmark = [pytest.mark.processes, pytest.mark.slow]

# A forgery every receiver's acceptance rule lets through with the sender's next seq: a stamp ahead
# of any receiver's time (the run is somewhere before t = 29 when it arrives) and within the horizon
# (30); its seq of 10^6 (far ahead) is refused off the wire, so a test gives it the next one.
FORGED = StateMsg(seq=10**6, t=29.0, x_hat=[9.0, 9.0, 9.0], wall=0.0)


def _started(endpoint: str, run_id: str, credentials: Any) -> Any:
    """A bus that has seen agent 1 broadcast after t = 0 (the run is stepping)."""
    bus = connect_bus(endpoint, 10.0, credentials)
    seen: list[int] = []
    try:
        bus.subscribe(RunKeys(run_id).state("1"), lambda k, p: seen.append(msgpack.unpackb(p)["seq"]))
        wait_until(lambda: any(s >= 2 for s in seen), 60, "the run to start stepping")
    except BaseException:
        bus.close()
        raise
    return bus


@pytest.mark.parametrize("mode", ["--secure", "--tls"])
def test_a_secure_run_refuses_outsiders_and_drops_what_members_may_not_send(
    mode: str, tmp_path: Path
) -> None:
    """--secure (passwords) or --tls (certificates): no credentials or wrong ones cannot join;
    agent 3 forging agent 2's state and the recorder granting or stopping are dropped by the
    router: the run equals simulate."""
    listen, run_id, out = fresh_endpoint(), "secure1", tmp_path / "run"
    tls = mode == "--tls"
    endpoint = "tls/" + listen[len("tcp/") :] if tls else listen  # a TLS run listens on tls/
    proc = start_run(["paper-g1", mode, "--x0-seed", "0", "--t-end", "30", "--json", "--listen",
                      listen, "--run-id", run_id], out)  # fmt: skip
    keys = RunKeys(run_id)
    folder = out / "credentials"
    try:
        wait_until(lambda: (folder / "recorder.json5").exists(), 30, "the credentials")
        watcher = _started(endpoint, run_id, read_member(folder / "recorder.json5"))
        agent3 = connect_bus(endpoint, 5.0, read_member(folder / "agent-3.json5"))
        agent3.publish(keys.state("2"), encode(FORGED))  # (c) on another agent's key
        grant = GrantMsg(step=1, agent="1", kind="fire", t=0.1, seq=2, wall=0.0)
        watcher.publish(keys.clock("1"), encode(grant))  # (d) the recorder granting, stopping
        watcher.publish(keys.control, encode(ControlMsg(kind="stop", t_end=30.0, wall=0.0)))
        with pytest.raises(RouterUnreachable):  # (a) no credentials
            connect_bus(endpoint, 0.5)
        if tls:  # (b) a certificate of another run's CA
            other = [*CLI, "credentials", "paper-g1", "--run-id", run_id, "--tls"]
            other += ["--out", str(tmp_path / "o")]
            subprocess.run(other, check=True, capture_output=True, timeout=60)
            wrong = read_member(tmp_path / "o" / "agent-3.json5")
        else:  # (b) a wrong password
            wrong = read_member(folder / "agent-3.json5")
            wrong["transport"]["auth"]["usrpwd"]["password"] = "not-the-password"
        with pytest.raises(RouterUnreachable, match="refused the credentials of 'agent-3'"):
            connect_bus(endpoint, 0.5, wrong)
        assert proc.poll() is None  # the run was still going: the router refused them
        stdout, stderr = proc.communicate(timeout=120)
        agent3.close()
        watcher.close()
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.communicate()
    assert proc.returncode == 0, stderr
    summary = json.loads(stdout)
    assert summary["security"] == ("tls" if tls else "usrpwd") and summary["verification"]["ok"]
    assert summary["recorded_broadcasts"] == summary["total_broadcasts"]
    # nothing the attacks sent got through
    assert summary["trigger_times"] == exact_trigger_times("paper-g1", 30.0)
    assert sum(summary["rejected"].values()) == 0  # not even to be refused: the router dropped it
    for f in folder.iterdir():
        assert f.stat().st_mode & 0o777 == 0o600
    assert folder.stat().st_mode & 0o777 == 0o700
    passwords = _secrets(folder)
    written = [p for p in out.rglob("*") if p.is_file() and p.parent != folder]
    for p in written:  # summary, recording, figures, logs
        data = p.read_bytes()
        assert not any(pw.encode() in data for pw in passwords), p
    assert not any(any(pw in a for a in _cmdlines(run_id)) for pw in passwords)


def _secrets(folder: Path) -> list[str]:
    """Every password, or every private key's body, in a credentials folder."""
    if (folder / "users.txt").exists():
        return [line.split(":", 1)[1] for line in (folder / "users.txt").read_text().splitlines()]
    return [k.read_text().splitlines()[1] for k in folder.glob("*.key")]


def _cmdlines(run_id: str) -> list[str]:
    """Command lines of the run's live processes (there should be none by now)."""
    found = []
    for entry in Path("/proc").iterdir():
        if entry.name.isdigit():
            try:
                cmd = (entry / "cmdline").read_bytes().replace(b"\0", b" ").decode(errors="replace")
            except OSError:
                continue
            if run_id in cmd:
                found.append(cmd)
    return found


def test_without_secure_anyone_joins_and_a_forged_state_silences_an_agent(tmp_path: Path) -> None:
    """The other column: no credentials are needed, and a state forged on agent 2's key with the
    next seq (one that skips ahead is refused) is accepted by its neighbours, which jump to its
    time and refuse what the run sends them next: the run stalls and fails (exit 1)."""
    endpoint, run_id = fresh_endpoint(), "open1"
    proc = start_run(["paper-g1", "--x0-seed", "0", "--t-end", "30", "--json", "--listen", endpoint,
                      "--run-id", run_id, "--step-timeout", "3"], tmp_path / "run")  # fmt: skip
    try:
        outsider = _started(endpoint, run_id, None)  # (a) joins with no credentials at all
        seen: list[int] = []
        outsider.subscribe(RunKeys(run_id).state("2"), lambda k, p: seen.append(msgpack.unpackb(p)["seq"]))
        wait_until(lambda: bool(seen), 30, "a broadcast of agent 2")
        last = max(seen)  # the next few seqs: one of them is agent 2's next whatever it sent meanwhile
        for seq in range(last + 1, last + 4):
            outsider.publish(RunKeys(run_id).state("2"), encode(FORGED.model_copy(update={"seq": seq})))
        time.sleep(0.2)
        _, stderr = proc.communicate(timeout=120)
        outsider.close()
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.communicate()
    assert proc.returncode == 1
    assert "no answer within 3 s" in stderr


@pytest.mark.parametrize(
    ("argv", "needle"),
    [
        (["run", "paper-g1", "--secure", "--credentials", "{tmp}/none"], "not a folder"),
        (["run", "paper-g1", "--credentials", "{tmp}/none"], "only a --secure run uses credentials"),
        (["run", "paper-g1", "--secure", "--credentials", "{tmp}/other"], "made for another run id"),
        (["agent", "--run", "r", "--id", "1", "--connect", "tcp/127.0.0.1:9", "--credentials",
          "{tmp}/b.json5"], "not JSON5"),
        (["record", "--run", "r", "--connect", "tcp/127.0.0.1:9", "--out", "{tmp}/r.mcap", "--credentials",
          "{tmp}/none"], "cannot read"),
        (["agent", "--run", "r", "--id", "1", "--connect", "tls/127.0.0.1:9", "--credentials",
          "{tmp}/tls/agent-1.json5"], "agent-1.pem cannot be read"),
        (["router", "--listen", "tls/127.0.0.1:9", "--credentials", "{tmp}/tls/router.json5"],
         "router.key cannot be read"),
    ],
)
def test_bad_credentials_are_one_line_and_exit_2(argv: list[str], needle: str, tmp_path: Path) -> None:
    """A missing or foreign credentials folder, a file that is not one: one line, exit 2."""
    (tmp_path / "b.json5").write_text("{not json")
    other = [*CLI, "credentials", "paper-g1", "--run-id", "someone-else", "--out", str(tmp_path / "other")]
    subprocess.run(other, check=True, capture_output=True, timeout=60)
    tls = [*CLI, "credentials", "paper-g1", "--run-id", "r", "--tls", "--out", str(tmp_path / "tls")]
    subprocess.run(tls, check=True, capture_output=True, timeout=60)
    (tmp_path / "tls" / "agent-1.pem").unlink()  # an unreadable certificate, a missing key
    (tmp_path / "tls" / "router.key").unlink()
    args = [a.replace("{tmp}", str(tmp_path)) for a in argv]
    if args[0] == "run":
        args += ["--run-id", "mine", "--out", str(tmp_path / "o")]
    assert_one_line_error(run_cli(args), needle)


def test_a_secure_run_is_router_1_of_a_chain_and_its_members_join_at_router_2(tmp_path: Path) -> None:
    """`etswarm run --tls --credentials` of `credentials --tls --routers 2` embeds router 1; an
    `etswarm router` with router-2.json5 links to it over mutual TLS, and the recorder and every
    agent join at router 2 only: the run verifies and equals simulate (on loopback, no namespaces;
    tests/test_netns_secure.py runs and attacks a chain of three across hosts)."""
    run_id, creds = "linked2", tmp_path / "creds"
    subprocess.run([*CLI, "credentials", "paper-g1", "--run-id", run_id, "--tls", "--routers", "2",
                    "--out", str(creds)], check=True, capture_output=True, timeout=60)  # fmt: skip
    first, second = ("tls/" + fresh_endpoint()[len("tcp/") :] for _ in range(2))
    run = [*CLI, "run", "paper-g1", "--tls", "--credentials", str(creds), "--x0-seed", "0", "--json",
           "--listen", first, "--run-id", run_id, "--external", "--out", str(tmp_path / "run")]  # fmt: skip
    proc = subprocess.Popen(run, stdout=subprocess.PIPE, stderr=subprocess.PIPE, process_group=0)
    members: list[subprocess.Popen[bytes]] = []

    def join(*argv: str) -> None:
        members.append(subprocess.Popen([*CLI, *argv], stderr=subprocess.DEVNULL, process_group=proc.pid))

    try:
        join("router", "--listen", second, "--connect", first, "--credentials", str(creds / "router-2.json5"))
        wait = ["--connect", second, "--timeout", "60"]
        join("record", "--run-id", run_id, "--credentials", str(creds / "recorder.json5"),
             "--out", str(tmp_path / "r.mcap"), *wait)  # fmt: skip
        for a in ["1", "2", "3", "4", "5"]:
            join("agent", "--run-id", run_id, "--id", a, "--credentials", str(creds / f"agent-{a}.json5"),
                 *wait)  # fmt: skip
        stdout, stderr = proc.communicate(timeout=120)
        assert proc.returncode == 0, stderr
        for p in members[1:]:
            assert p.wait(timeout=60) == 0
    finally:
        end_group(proc.pid, [proc, *members])
    summary = json.loads(stdout)
    assert summary["security"] == "tls" and summary["verification"]["ok"]
    assert summary["recorded_broadcasts"] == summary["total_broadcasts"]
    assert summary["trigger_times"] == exact_trigger_times("paper-g1")
