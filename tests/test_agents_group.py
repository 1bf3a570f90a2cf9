"""`etswarm agents` (coordinator/group.py): groups of agent processes on one host join a run."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
from pathlib import Path
from typing import Any

import pytest

from tests.helpers import exact_trigger_times, wait_until
from tests.procs import CLI, end_group, fresh_endpoint, processes_of_run

pytestmark = [pytest.mark.processes, pytest.mark.slow]

GROUP = [sys.executable, "-m", "etswarm.coordinator.group"]


class Host:
    """The processes of one test in one process group, ended together whatever happens."""

    def __init__(self, tmp: Path) -> None:
        self.tmp = tmp
        self.procs: list[subprocess.Popen[bytes]] = []
        self.files: list[Any] = []

    def start(self, name: str, argv: list[str], **kw: Any) -> subprocess.Popen[bytes]:
        log = (self.tmp / f"{name}.log").open("wb")
        self.files.append(log)
        group = self.procs[0].pid if self.procs else 0
        kw.setdefault("stdout", log)
        p = subprocess.Popen(argv, stdin=subprocess.DEVNULL, stderr=log, process_group=group, **kw)
        self.procs.append(p)
        return p

    def log(self, name: str) -> str:
        return (self.tmp / f"{name}.log").read_text()

    def close(self) -> None:
        if self.procs:
            end_group(self.procs[0].pid, self.procs)
        for f in self.files:
            f.close()


def _coordinator(host: Host, endpoint: str, run_id: str, *extra: str) -> subprocess.Popen[bytes]:
    out = host.tmp / "out"
    out.mkdir(exist_ok=True)  # the recorder writes its file there: a folder it must find
    return host.start("run", [*CLI, "run", "paper-g1", "--external", "--listen", endpoint, "--run-id", run_id,
                              "--out", str(out), "--json", *extra], stdout=subprocess.PIPE)  # fmt: skip


def _group(host: Host, name: str, endpoint: str, run_id: str, spec: str) -> subprocess.Popen[bytes]:
    return host.start(name, [*GROUP, "--run-id", run_id, "--connect", endpoint, "--ids", spec,
                             "--logs", str(host.tmp / f"{name}-logs")])  # fmt: skip


def test_two_hosts_each_start_a_shard_and_the_run_matches_simulate(tmp_path: Path) -> None:
    """Shards 1/2 and 2/2 as two groups: every agent joins once, both groups exit 0 and say so,
    and the virtual run gives simulate's trigger times bit for bit, verified."""
    import json

    endpoint, run_id = fresh_endpoint(), "groups"
    host = Host(tmp_path)
    try:
        run = _coordinator(host, endpoint, run_id)
        member = ["--run-id", run_id, "--connect", endpoint]
        host.start("recorder", [sys.executable, "-m", "etswarm.recorder.process", *member,
                                "--out", str(tmp_path / "out" / "recording.mcap")])  # fmt: skip
        first = _group(host, "host-1", endpoint, run_id, "1/2")
        second = _group(host, "host-2", endpoint, run_id, "2/2")
        text, _ = run.communicate(timeout=120)
        assert run.returncode == 0, host.log("run")
        assert first.wait(timeout=60) == 0 and second.wait(timeout=60) == 0
    finally:
        host.close()
    summary = json.loads(text)
    assert summary["trigger_times"] == exact_trigger_times("paper-g1")
    assert summary["verification"]["ok"] and summary["recorded_broadcasts"] == summary["total_broadcasts"]
    assert "2 of 2 agents exited 0" in host.log("host-1") and "3 of 3 agents exited 0" in host.log("host-2")
    assert sorted(os.listdir(tmp_path / "host-1-logs")) == ["agent-1.log", "agent-2.log"]


def test_an_agent_killed_in_a_group_is_reported_with_its_signal_and_fails_the_group(tmp_path: Path) -> None:
    """kill -9 of one agent mid-run (real-time clock): the group names it, with its pid and the
    signal, and exits 128 + 9; the run fails naming the agent; nothing is left running."""
    endpoint, run_id = fresh_endpoint(), "killed"
    host = Host(tmp_path)
    try:
        run = _coordinator(host, endpoint, run_id, "--clock", "realtime", "--t-end", "20")
        member = ["--run-id", run_id, "--connect", endpoint]
        host.start("recorder", [sys.executable, "-m", "etswarm.recorder.process", *member,
                                "--out", str(tmp_path / "out" / "recording.mcap")])  # fmt: skip
        group = _group(host, "host", endpoint, run_id, "1..5")
        wait_until(lambda: all(_pids_of(run_id, a) for a in "12345"), 60, "every agent process up")
        time.sleep(3.0)  # joined and started (t0 is 0.55 s after the last join)
        victim = _pids_of(run_id, "3")[0]
        os.kill(victim, signal.SIGKILL)
        assert group.wait(timeout=60) == 128 + signal.SIGKILL
        run.wait(timeout=60)
        assert run.returncode == 1
    finally:
        host.close()
    assert f"agent 3 (pid {victim}) was killed by signal 9" in host.log("host")
    assert "agent '3'" in host.log("run")
    assert processes_of_run(run_id) == []


def _pids_of(run_id: str, agent: str) -> list[int]:
    """The pids of agent ``agent``'s processes of run ``run_id`` (from /proc)."""
    found = []
    for pid in processes_of_run(run_id):
        try:
            cmd = Path(f"/proc/{pid}/cmdline").read_bytes().split(b"\0")
        except OSError:
            continue
        if b"etswarm.agents.process" in cmd and cmd[cmd.index(b"--id") + 1] == agent.encode():
            found.append(pid)
    return found


@pytest.mark.parametrize("sig", [signal.SIGINT, signal.SIGTERM])
def test_ctrl_c_or_sigterm_ends_the_whole_group(sig: int, tmp_path: Path) -> None:
    """A group waiting for a run that never starts (no recorder): SIGINT (130) or SIGTERM (143)
    ends it, and every agent process it started is gone."""
    endpoint, run_id = fresh_endpoint(), f"stop-{sig}"
    host = Host(tmp_path)
    try:
        _coordinator(host, endpoint, run_id)
        group = _group(host, "host", endpoint, run_id, "1..5")
        wait_until(lambda: all(_pids_of(run_id, a) for a in "12345"), 60, "the group's agents up")
        group.send_signal(sig)
        assert group.wait(timeout=30) == (130 if sig == signal.SIGINT else 143)
        wait_until(lambda: not any(_pids_of(run_id, a) for a in "12345"), 15, "the agents gone")
    finally:
        host.close()
    assert "stopped the 5 agent processes" in host.log("host")


def test_a_group_joins_a_secure_run_with_each_agent_on_its_own_credentials(tmp_path: Path) -> None:
    """`--credentials DIR` (a folder of `etswarm credentials`): each agent process gets only its
    own file, the run verifies; a range or a shard is refused in one line (only the coordinator
    may read the agent order on a secure router)."""
    import json

    endpoint, run_id = fresh_endpoint(), "secure-group"
    host = Host(tmp_path)
    creds = tmp_path / "creds"
    made = subprocess.run([*CLI, "credentials", "paper-g1", "--run-id", run_id, "--out", str(creds)],
                          capture_output=True, timeout=60)  # fmt: skip
    assert made.returncode == 0, made.stderr
    try:
        run = _coordinator(host, endpoint, run_id, "--secure", "--credentials", str(creds))
        member = ["--run-id", run_id, "--connect", endpoint]
        recorder = ["--credentials", str(creds / "recorder.json5")]
        recorder += ["--out", str(tmp_path / "out" / "recording.mcap")]
        host.start("recorder", [sys.executable, "-m", "etswarm.recorder.process", *member, *recorder])
        refused = subprocess.run([*GROUP, *member, "--ids", "1..5", "--credentials", str(creds)],
                                 capture_output=True, text=True, timeout=60)  # fmt: skip
        assert refused.returncode == 2 and "plain list of --ids" in refused.stderr
        group = host.start("host", [*GROUP, *member, "--ids", "1,2,3,4,5", "--credentials", str(creds),
                                    "--logs", str(tmp_path / "host-logs")])  # fmt: skip
        text, _ = run.communicate(timeout=120)
        assert run.returncode == 0, host.log("run")
        assert group.wait(timeout=60) == 0
    finally:
        host.close()
    summary = json.loads(text)
    assert summary["security"] == "usrpwd" and summary["verification"]["ok"]
    assert summary["trigger_times"] == exact_trigger_times("paper-g1")


def test_a_group_too_large_takes_no_claims_and_the_right_one_given_next_runs(tmp_path: Path) -> None:
    """`agents --count 6` on a 5-agent run is refused before anything starts (it used to claim all
    5 ids, fail, and keep them leased, so the right command was refused and the run died at its
    join timeout); `agents --count 5` given next claims one id per process and the run verifies."""
    import json

    endpoint, run_id = fresh_endpoint(), "counted"
    host = Host(tmp_path)
    try:
        run = _coordinator(host, endpoint, run_id)
        member = ["--run-id", run_id, "--connect", endpoint]
        host.start("recorder", [sys.executable, "-m", "etswarm.recorder.process", *member,
                                "--out", str(tmp_path / "out" / "recording.mcap")])  # fmt: skip
        count = [*GROUP, *member, "--logs", str(tmp_path / "group-logs"), "--count"]
        too_many = host.start("six", [*count, "6"])
        assert too_many.wait(timeout=60) == 2
        right = host.start("five", [*count, "5"])
        text, _ = run.communicate(timeout=120)
        assert run.returncode == 0, host.log("run")
        assert right.wait(timeout=60) == 0, host.log("five")
    finally:
        host.close()
    assert "--count 6: run 'counted' has 5 agents" in host.log("six")
    summary = json.loads(text)
    assert summary["trigger_times"] == exact_trigger_times("paper-g1")
    assert summary["verification"]["ok"]


def test_a_second_process_for_a_joined_id_is_refused_naming_both(tmp_path: Path) -> None:
    """Two `agent --id 1` on one run: the second is refused in one line naming the id and its own
    pid, and does not join (two processes would otherwise run as one agent)."""
    endpoint, run_id = fresh_endpoint(), "twice"
    host = Host(tmp_path)
    try:
        _coordinator(host, endpoint, run_id)
        agent = [*CLI, "agent", "--id", "1", "--run-id", run_id, "--connect", endpoint, "--timeout", "20"]
        host.start("first", agent)
        time.sleep(5)  # it has joined (its token is up) by now on any machine this suite runs on
        second = host.start("second", agent)
        assert second.wait(timeout=60) == 2
    finally:
        host.close()
    line = host.log("second").strip().splitlines()[-1]
    assert "agent '1' has joined run 'twice' already" in line
    assert f"this second process for it (pid {second.pid}) is refused" in line
