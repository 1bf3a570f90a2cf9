"""The real-time clock with real processes over zenoh on loopback: a decentralised swarm on wall time."""

from __future__ import annotations

import subprocess
from pathlib import Path
from typing import Any

import pytest

from etswarm.coordinator.simulate import simulate
from etswarm.coordinator.summary import build_summary
from etswarm.topology import load_topology
from etswarm.topology.initial import initial_states
from tests.helpers import assert_one_line_error, wait_until
from tests.procs import CLI, end_group, fresh_endpoint, processes_of_run, run_cli, run_json

pytestmark = [pytest.mark.processes, pytest.mark.slow]


def _run(name: str, tmp_path: Path, *extra: str) -> dict[str, Any]:
    return run_json(["run", name, "--clock", "realtime", "--x0-seed", "0", "--out", str(tmp_path / name),
                     "--listen", fresh_endpoint(), *extra], timeout=120)  # fmt: skip


@pytest.mark.parametrize("name", ["paper-g1", "paper-g1-leader", "random-10"])
def test_a_realtime_swarm_reaches_consensus_like_the_exact_clock(name: str, tmp_path: Path) -> None:
    """Speed 1, every agent on wall time: consensus (< 1e-2, within 5x of exact), broadcasts
    within 15% of the exact clock's, every broadcast recorded, lateness and delays reported."""
    t = load_topology(name, {"horizon": 6.0})
    summary = _run(name, tmp_path, "--t-end", "6")
    exact = simulate(t, initial_states(t, 0))
    expected = build_summary(t, "exact", exact.t_end, exact.reports)
    assert summary["clock"] == "realtime" and summary["speed"] == 1.0
    assert summary["consensus_error"] < 1e-2
    assert summary["consensus_error"] <= 5 * max(expected["consensus_error"], 1e-4)
    total = expected["total_broadcasts"]
    assert abs(summary["total_broadcasts"] - total) <= 0.15 * total
    assert summary["recorded_broadcasts"] == summary["total_broadcasts"] and summary["verification"]["ok"]
    assert summary["control_messages"] == 3  # start, stop, done: no grants, no plans
    assert summary["timing"]["start_s"] is None and summary["timing"]["steps_s"] > 0  # no virtual start
    for key in ("lateness_ms", "delivery_delay_ms"):
        assert summary[key]["p50"] is not None and set(summary[key]["per_agent"]) == set(t.agents)
    report = subprocess.run([*CLI, "report", summary["recording"], "--out", str(tmp_path / "fig")],
                            capture_output=True, text=True, timeout=120)  # fmt: skip
    assert report.returncode == 0 and "warning" not in report.stdout  # the replay agrees with every broadcast
    assert (tmp_path / "fig" / "timing.png").stat().st_size > 1000
    assert not processes_of_run(summary["run_id"])


def test_realtime_faults_drops_a_crash_and_a_pause(tmp_path: Path) -> None:
    """20% drops, agent 4 crashes at t = 3, agent 2 paused 0.5 s at t = 1: the run completes,
    the links count the drops, the crashed agent sends nothing after its crash, the paused one
    catches up (its delivery delays show the pause)."""
    plan = tmp_path / "plan.yaml"
    plan.write_text(
        "seed: 3\nlinks: [{from: '*', to: '*', drop: 0.2}]\n"
        "agents: [{agent: '4', crash: 3.0}, {agent: '2', pause: [1.0, 0.5]}]\n"
    )
    summary = _run("paper-g1", tmp_path, "--faults", str(plan))
    assert summary["crashed"] == {"4": 3.0}
    assert max(summary["trigger_times"]["4"]) < 3.0
    assert sum(x["dropped"] for x in summary["links"]) > 0
    assert summary["recorded_broadcasts"] == summary["total_broadcasts"] and summary["verification"]["ok"]
    # copies sent while it was stopped were applied when it woke, 0.5 s late; then it caught up
    assert summary["delivery_delay_ms"]["per_agent"]["2"]["max"] > 300.0
    assert max(summary["trigger_times"]["2"]) > 5.0
    faults = run_json(["inspect", summary["recording"]], timeout=60)["faults"]
    assert faults["drop"] == sum(x["dropped"] for x in summary["links"]) and faults["crash"] == 1


@pytest.mark.parametrize(
    ("argv", "needle"),
    [
        (["--clock", "realtime", "--speed", "0"], "argument --speed: must be a number in (0, 1000], got '0'"),
        (["--speed", "2"], "only the realtime clock has a speed"),
        (["--clock", "realtime", "--external", "--faults", "{pause}"], "a pause needs the launcher"),
        (["--faults", "{pause}"], "pausing needs the realtime clock"),
    ],
)
def test_bad_realtime_options_are_one_line_and_exit_2(argv: list[str], needle: str, tmp_path: Path) -> None:
    """A speed that is not positive, a speed on the virtual clock, a pause no launcher can send."""
    pause = tmp_path / "pause.yaml"
    pause.write_text("agents: [{agent: '2', pause: [1.0, 0.5]}]\n")
    args = [a.replace("{pause}", str(pause)) for a in argv]
    assert_one_line_error(run_cli(["run", "paper-g1", *args, "--out", str(tmp_path / "o")]), needle)
    assert not (tmp_path / "o").exists()


def test_a_started_realtime_run_completes_without_its_coordinator(tmp_path: Path) -> None:
    """SIGKILL the coordinator once the run has started: every agent still runs to its horizon,
    reports, and exits 0 (nobody sequences anything on this clock)."""
    import signal

    import msgpack

    from etswarm.bus.keys import RunKeys
    from etswarm.bus.session import open_session
    from etswarm.bus.transport import ZenohBus

    endpoint, run_id = fresh_endpoint(), "headless1"
    router = subprocess.Popen([*CLI, "router", "--listen", endpoint], stderr=subprocess.DEVNULL,
                              process_group=0)  # fmt: skip
    group = router.pid
    procs: list[subprocess.Popen[bytes]] = []
    bus = None
    try:
        coordinator = subprocess.Popen(
            [*CLI, "run", "paper-g1", "--clock", "realtime", "--t-end", "3", "--run-id", run_id,
             "--connect", endpoint, "--external", "--out", str(tmp_path / "out")],
            stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, process_group=group,
        )  # fmt: skip
        bus = ZenohBus(open_session("client", connect=[endpoint]))
        fired: list[int] = []
        bus.subscribe(RunKeys(run_id).state("1"), lambda k, p: fired.append(msgpack.unpackb(p)["seq"]))
        agents = []
        for a in ("1", "2", "3", "4", "5"):
            argv = [*CLI, "agent", "--run", run_id, "--id", a, "--connect", endpoint, "--timeout", "60"]
            agents.append(subprocess.Popen(argv, stderr=subprocess.PIPE, process_group=group))
        record = [*CLI, "record", "--run", run_id, "--connect", endpoint, "--out", str(tmp_path / "r.mcap")]
        procs = [*agents, subprocess.Popen(record, stderr=subprocess.DEVNULL, process_group=group)]
        wait_until(lambda: any(seq >= 2 for seq in fired), 60, "the run to start")
        coordinator.kill()
        coordinator.wait(timeout=10)
        results = [(p.wait(timeout=60), p.stderr.read().decode() if p.stderr else "") for p in agents]
    finally:
        if bus is not None:
            bus.close()
        end_group(group, [router, *procs], signal.SIGKILL)
    for code, err in results:
        assert code == 0, err
        assert "broadcasts" in err  # each reported its run to the horizon
