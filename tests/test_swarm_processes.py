"""The networked swarm with real processes over zenoh on loopback (fresh port per test)."""

from __future__ import annotations

import contextlib
import json
import os
import signal
import subprocess
import time
from pathlib import Path

import msgpack
import pytest

from etswarm.bus.keys import RunKeys
from etswarm.bus.session import open_session
from etswarm.bus.transport import ZenohBus
from etswarm.coordinator.simulate import simulate
from etswarm.coordinator.summary import build_summary
from etswarm.topology import load_topology
from etswarm.topology.initial import initial_states
from tests.helpers import assert_one_line_error, exact_trigger_times, wait_until
from tests.procs import CLI, fresh_endpoint, pid_of_agent, processes_of_run, run_cli, run_json, start_run

pytestmark = [pytest.mark.processes, pytest.mark.slow]


@pytest.mark.parametrize("name", ["paper-g1", "paper-g1-leader", "random-20"])
def test_networked_run_matches_simulate_bit_for_bit(name: str, tmp_path: Path) -> None:
    """Processes over zenoh give simulate's trigger times exactly, and every message counted."""
    out = tmp_path / "run"
    summary = run_json(["run", name, "--x0-seed", "0", "--out", str(out), "--listen", fresh_endpoint()])
    t = load_topology(name)
    exact = simulate(t, initial_states(t, 0))
    expected = build_summary(t, "exact", exact.t_end, exact.reports)
    assert summary["clock"] == "virtual"
    assert summary["trigger_times"] == expected["trigger_times"]
    assert summary["final_state"] == expected["final_state"]
    sent = sum(summary["broadcasts"].values())
    assert summary["recorded_broadcasts"] == summary["total_broadcasts"] == sent
    assert summary["verification"]["ok"]
    pids = list(summary["processes"].values())
    assert len(pids) == t.n and len(set(pids)) == t.n
    assert summary["control_messages"] > sent
    assert all(link["delivered"] == link["sent"] for link in summary["links"])
    assert len(summary["links"]) == 2 * len(t.edges)
    assert summary["timing"]["events"] == sent - t.n  # one grant per broadcast after t = 0
    assert summary["timing"]["agent_handler_cpu_mean_s"] > 0
    assert summary["timing"]["swarm_cpu_per_event_s"] > 0
    timing = summary["timing"]  # the start (initial broadcasts and plans) apart from the events
    assert timing["start_s"] > 0 and timing["start_cpu_s"] >= 0  # /proc counts CPU in 10 ms ticks
    assert timing["join_s"] + timing["start_s"] + timing["steps_s"] <= summary["wall_seconds"]
    assert all(0 < summary["rss_anon_kb"][a] <= summary["max_rss_kb"][a] for a in t.agents)
    assert json.loads((out / "summary.json").read_text()) == summary
    for fig in ("trajectories.png", "inputs.png", "triggers.png"):
        assert (out / fig).stat().st_size > 1000
    info = run_json(["inspect", summary["recording"]], timeout=60)
    assert info["total_broadcasts"] == sent and info["verification"]["ok"]
    assert info["control_messages"] == summary["control_messages"]  # the file holds every message
    assert not processes_of_run(summary["run_id"])


def test_bad_messages_on_a_state_key_are_rejected_and_counted(tmp_path: Path) -> None:
    """Garbage, wrong schema, NaN, wrong dimension, old seq, time back: refused, run unharmed."""
    endpoint, run_id = fresh_endpoint(), "inject1"
    proc = start_run(["paper-g1", "--x0-seed", "0", "--t-end", "4", "--json", "--listen", endpoint,
                      "--run-id", run_id], tmp_path / "run")  # fmt: skip
    keys = RunKeys(run_id)
    bus = ZenohBus(open_session("client", connect=[endpoint]))
    seen: list[int] = []
    try:
        bus.subscribe(keys.state("1"), lambda k, p: seen.append(msgpack.unpackb(p)["seq"]))
        wait_until(lambda: len(seen) >= 3, 60, "agent 1's third broadcast")
        good = {"seq": 1, "t": 0.0, "x_hat": [0.0, 0.0, 0.0], "wall": 0.0}
        bad = [
            b"\xff\x00garbage",
            msgpack.packb([1, 2, 3]),
            msgpack.packb({"seq": "one", "t": 0.1}),
            msgpack.packb({**good, "seq": 10**6, "x_hat": [float("nan"), 0.0, 0.0]}),
            msgpack.packb({**good, "seq": 10**6, "x_hat": [0.0, 0.0]}),
            msgpack.packb({**good, "seq": 1, "t": 0.5}),  # an old seq
            msgpack.packb({**good, "seq": 10**6, "t": 0.0}),  # sim time gone back
        ]
        for payload in bad:
            bus.publish(keys.state("1"), payload)
        out, err = proc.communicate(timeout=120)
    finally:
        bus.close()
        if proc.poll() is None:
            proc.kill()
    assert proc.returncode == 0, err
    summary = json.loads(out)
    assert summary["rejected"] == {"1": 0, "2": len(bad), "3": 0, "4": 0, "5": len(bad)}
    assert summary["verification"] == {"ok": True, "rejected": len(bad), "disagreement": None}
    assert summary["trigger_times"] == exact_trigger_times("paper-g1", 4.0)


def _wait_for_agents(endpoint: str, run_id: str, n: int) -> ZenohBus:
    bus = ZenohBus(open_session("client", connect=[endpoint]))
    alive: set[str] = set()
    try:
        bus.watch_tokens(
            RunKeys(run_id).alive("agent", "*"), lambda k, a: alive.add(k) if a else alive.discard(k)
        )
        wait_until(lambda: len(alive) == n, 60, f"{n} agents to join")
    except BaseException:
        bus.close()
        raise
    return bus


def test_wrong_agent_id_exits_2_with_a_clear_message(tmp_path: Path) -> None:
    """An id not in the topology is told so by the coordinator: exit 2, one line."""
    endpoint, run_id = fresh_endpoint(), "wrongid"
    proc = start_run(["paper-g1", "--t-end", "600", "--listen", endpoint, "--run-id", run_id], tmp_path / "r")
    try:
        _wait_for_agents(endpoint, run_id, 5).close()
        agent = run_cli(["agent", "--run", run_id, "--id", "99", "--connect", endpoint])
    finally:
        proc.send_signal(signal.SIGINT)
        proc.communicate(timeout=60)
    assert assert_one_line_error(agent) == (
        "etswarm: error: agent 99: agent '99' is not in topology 'paper-g1' (agents: 1, 2, 3, 4, 5)"
    )


def test_agent_without_coordinator_exits_2_after_its_timeout() -> None:
    """A router but no coordinator: the agent gives up after --timeout with exit 2."""
    endpoint = fresh_endpoint()
    router = subprocess.Popen([*CLI, "router", "--listen", endpoint], stderr=subprocess.PIPE, text=True)
    try:
        time.sleep(0.5)
        started = time.monotonic()
        agent = run_cli(["agent", "--run", "nobody", "--id", "1", "--connect", endpoint, "--timeout", "2"])
        elapsed = time.monotonic() - started
    finally:
        router.send_signal(signal.SIGINT)
        router.communicate(timeout=30)
    assert elapsed < 30
    assert_one_line_error(agent, "no coordinator for run 'nobody' answered within 2 s")


def test_agent_without_router_exits_2() -> None:
    """No router at the endpoint: the agent exits 2 naming the endpoint."""
    agent = subprocess.run([*CLI, "agent", "--run", "r", "--id", "1", "--connect", fresh_endpoint(),
                            "--timeout", "1"], capture_output=True, text=True, timeout=60)  # fmt: skip
    assert agent.returncode == 2
    assert "cannot reach a router at tcp/127.0.0.1:" in agent.stderr


def test_a_killed_agent_ends_the_run_with_a_clear_error(tmp_path: Path) -> None:
    """SIGKILL one agent mid-run: the run stops within seconds, names it, leaves no process."""
    endpoint, run_id = fresh_endpoint(), "killed1"
    proc = start_run(["paper-g1", "--t-end", "600", "--listen", endpoint, "--run-id", run_id], tmp_path / "r")
    try:
        _wait_for_agents(endpoint, run_id, 5).close()
        time.sleep(0.5)
        victim = pid_of_agent(run_id, "3")
        assert victim is not None
        killed_at = time.monotonic()
        subprocess.run(["kill", "-KILL", str(victim)], check=True)
        _, err = proc.communicate(timeout=30)
        elapsed = time.monotonic() - killed_at
    finally:
        if proc.poll() is None:
            proc.kill()
    assert proc.returncode == 1
    assert elapsed < 10
    assert_one_line_error(err, f"agent '3' (pid {victim}) left the run")
    wait_until(lambda: not processes_of_run(run_id), 10, "every process of the run to end")


@pytest.mark.parametrize(
    ("sig", "status", "said"),
    [(signal.SIGINT, 130, "interrupted"), (signal.SIGTERM, 143, "terminated (SIGTERM)")],
)
def test_ctrl_c_or_sigterm_stops_every_process(
    sig: signal.Signals, status: int, said: str, tmp_path: Path
) -> None:
    """SIGINT (a terminal's Ctrl-C) or SIGTERM (a container stop) to `etswarm run` ends it and
    all it started, exit 130 or 128 + 15."""
    endpoint, run_id = fresh_endpoint(), f"sig{int(sig)}"
    proc = start_run(["paper-g1", "--t-end", "600", "--listen", endpoint, "--run-id", run_id], tmp_path / "r")
    try:
        _wait_for_agents(endpoint, run_id, 5).close()
        assert len(processes_of_run(run_id)) >= 6  # the run, the recorder, five agents
        proc.send_signal(sig)
        _, err = proc.communicate(timeout=30)
    finally:
        if proc.poll() is None:
            proc.kill()
    assert proc.returncode == status
    assert f"{said}: stopped every process of run {run_id}" in err
    wait_until(lambda: not processes_of_run(run_id), 10, "every process of the run to end")


def test_a_taken_port_is_a_one_line_error_and_writes_nothing(tmp_path: Path) -> None:
    """--listen on a port in use: exit 2, one line naming the endpoint, no output directory."""
    endpoint = fresh_endpoint()
    router = subprocess.Popen([*CLI, "router", "--listen", endpoint], stderr=subprocess.DEVNULL)
    try:
        time.sleep(0.5)
        proc = run_cli(["run", "paper-g1", "--listen", endpoint, "--out", str(tmp_path / "o")])
    finally:
        router.send_signal(signal.SIGINT)
        router.wait(timeout=30)
    assert "Address already in use" in assert_one_line_error(proc, f"--listen {endpoint}: cannot listen")
    assert not (tmp_path / "o").exists()


def test_run_through_an_existing_router_launches_its_processes_there(tmp_path: Path) -> None:
    """--connect: the coordinator is a client of an outside router; the swarm runs through it."""
    endpoint = fresh_endpoint()
    router = subprocess.Popen([*CLI, "router", "--listen", endpoint], stderr=subprocess.DEVNULL)
    try:
        time.sleep(0.5)
        summary = run_json(["run", "paper-g1-leader", "--connect", endpoint, "--t-end", "1",
                            "--out", str(tmp_path / "o")], timeout=120)  # fmt: skip
    finally:
        router.send_signal(signal.SIGINT)
        router.wait(timeout=30)
    assert summary["verification"]["ok"]
    assert summary["trigger_times"] == exact_trigger_times("paper-g1-leader", 1.0)


def test_a_stopped_agent_is_named_as_stopped_with_the_lease(tmp_path: Path) -> None:
    """SIGSTOP one agent: after the zenoh lease the run fails saying it is stopped, not that it left."""
    endpoint, run_id = fresh_endpoint(), "stopped1"
    proc = start_run(["paper-g1", "--t-end", "600", "--listen", endpoint, "--run-id", run_id], tmp_path / "r")
    victim = None
    try:
        _wait_for_agents(endpoint, run_id, 5).close()
        victim = pid_of_agent(run_id, "2")
        assert victim is not None
        os.kill(victim, signal.SIGSTOP)
        _, err = proc.communicate(timeout=60)
    finally:
        if victim is not None:
            with contextlib.suppress(ProcessLookupError):
                os.kill(victim, signal.SIGCONT)
        if proc.poll() is None:
            proc.kill()
    assert proc.returncode == 1
    line = assert_one_line_error(err, f"agent '2' (pid {victim}) stopped responding")
    assert "stopped (state T" in line
    assert "lease of 10 s" in line
    wait_until(lambda: not processes_of_run(run_id), 10, "every process of the run to end")


def test_a_second_run_with_the_same_id_on_one_router_is_refused_at_once(tmp_path: Path) -> None:
    """Two runs, one --run-id, one router: the second exits 2 naming the id, the first is unharmed."""
    endpoint = fresh_endpoint()
    router = subprocess.Popen([*CLI, "router", "--listen", endpoint], stderr=subprocess.DEVNULL)
    first = None
    try:
        time.sleep(0.5)
        first = start_run(["paper-g1", "--connect", endpoint, "--run-id", "twice", "--json"], tmp_path / "a")
        _wait_for_agents(endpoint, "twice", 5).close()
        argv = ["run", "paper-g1", "--connect", endpoint, "--run-id", "twice"]
        argv += ["--out", str(tmp_path / "b")]
        second = run_cli(argv)
        out, err = first.communicate(timeout=120)
    finally:
        if first is not None and first.poll() is None:
            first.kill()
        router.send_signal(signal.SIGINT)
        router.wait(timeout=30)
    assert_one_line_error(second, "run id 'twice' is already in use on this router")
    assert not (tmp_path / "b").exists()
    assert first.returncode == 0, err
    assert json.loads(out)["verification"]["ok"]


def test_a_forged_or_malformed_recorder_report_changes_nothing(tmp_path: Path) -> None:
    """Reports off the wire in no schema, or before the stop, naming /etc/passwd: ignored, run verified."""
    endpoint, run_id = fresh_endpoint(), "forged1"
    out = tmp_path / "run"
    proc = start_run(["paper-g1", "--x0-seed", "0", "--t-end", "3", "--json", "--listen", endpoint,
                      "--run-id", run_id], out)  # fmt: skip
    keys = RunKeys(run_id)
    bus = _wait_for_agents(endpoint, run_id, 5)
    try:
        check = {"recorded": 1, "sent": 1, "missing_seqs": [], "repeated": 0, "ok": False}
        forged = {"ok": False, "recorded_broadcasts": 1, "sent_broadcasts": 2, "rejected": 0,
                  "complete": True, "recording": "/etc/passwd", "agents": {"1": check}}  # fmt: skip
        for payload in (msgpack.packb(forged), msgpack.packb({"ok": False}), b"\xc1garbage"):
            bus.publish(keys.recorder_report, payload)
        stdout, stderr = proc.communicate(timeout=120)
    finally:
        bus.close()
        if proc.poll() is None:
            proc.kill()
    assert proc.returncode == 0, stderr
    summary = json.loads(stdout)
    assert summary["verification"]["ok"] and summary["recording"] == str(out / "recording.mcap")


def test_kill_9_of_the_launcher_ends_every_process_and_closes_the_recording(tmp_path: Path) -> None:
    """SIGKILL to `etswarm run`: agents and recorder see the coordinator go, leave, and the
    recording gets its footer (inspect reads it whole)."""
    endpoint, run_id = fresh_endpoint(), "kill9"
    out = tmp_path / "r"
    proc = start_run(["paper-g1", "--t-end", "600", "--listen", endpoint, "--run-id", run_id], out)
    try:
        _wait_for_agents(endpoint, run_id, 5).close()
        time.sleep(0.5)
        proc.kill()
        proc.communicate(timeout=10)
        wait_until(lambda: not processes_of_run(run_id), 20, "agents and recorder to leave")
    finally:
        for pid in processes_of_run(run_id):
            with contextlib.suppress(ProcessLookupError):
                os.kill(pid, signal.SIGKILL)
    log = (out / "logs" / "recorder.log").read_text()
    assert "coordinator of run 'kill9' left before the run was done" in log
    assert run_json(["inspect", str(out / "recording.mcap")], timeout=60)["truncated"] is False
