"""What the terminal shows at any size (issue 16, part 2): short summaries past ten agents, every
agent behind ``--verbose``, the run's progress as plain lines off a terminal and as rich's
display on one, the ``agents`` group's exit report, and "wrote ..." lines that name only what
was written."""

from __future__ import annotations

import io
import itertools
import re
import statistics
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from rich.console import Console

from etswarm.cli.main import main
from etswarm.cli.printing import (
    GroupReport,
    print_faults,
    print_realtime,
    print_run,
    print_verification,
    wrote_line,
)
from etswarm.cli.progress import RunProgress
from etswarm.cli.run import _written
from tests.procs import run_cli

LINE_LIMIT = 100


def big_summary(n: int = 1000, seed: int = 3) -> dict[str, Any]:
    """A run summary of ``n`` agents with uneven counts, ties among the busiest and a few long ids."""
    rng = np.random.default_rng(seed)
    agents = [f"agent-with-a-long-name-{k}" if k % 97 == 0 else str(k) for k in range(1, n + 1)]
    counts = {a: int(c) for a, c in zip(agents, rng.integers(1, 60, size=n), strict=True)}
    if n > 500:
        counts[agents[500]] = counts[agents[10]] = 80  # a tie at the top: file order decides
    each = dict(enumerate(agents))
    link = {"from": "1", "to": "2", "sent": 9, "delivered": 7, "dropped": 2, "delayed": 0, "stale": 0}
    quantiles = {"p50": 0.1, "p99": 0.2, "max": 0.3}
    return {
        "topology": f"random-{n}", "clock": "virtual", "t_end": 2.0, "agents": agents,
        "broadcasts": counts, "total_broadcasts": sum(counts.values()),
        "min_inter_event": {a: 0.01 * (1 + k % 7) for k, a in each.items()},
        "t_sf": 1.5, "consensus_error": 0.02,
        "bipartition": {a: 1 if k % 2 else -1 for k, a in each.items()},
        "gains": {a: 1000.0 + k for k, a in each.items()}, "keepalives": dict.fromkeys(agents, 0),
        "crashed": {agents[k]: 0.5 + k for k in (3, 40, 41, 900) if k < n}, "gauge_drift": 1e-12,
        "links": [link], "recorded_broadcasts": sum(counts.values()), "verification": {"ok": True},
        "processes": {a: 40000 + 3 * k for k, a in each.items()}, "control_messages": 12345,
        "rejected": dict.fromkeys(agents, 0), "max_rss_kb": dict.fromkeys(agents, 51000),
        "lateness_ms": {"p50": 0.04, "p99": 0.55, "max": 1.27, "per_agent": dict.fromkeys(agents, quantiles)},
        "delivery_delay_ms": {"p50": 0.7, "p99": 2.5, "max": 4.4},
    }  # fmt: skip


def printed(capsys: pytest.CaptureFixture[str], summary: dict[str, Any], verbose: bool = False) -> list[str]:
    print_run(summary, verbose)
    print_faults(summary)
    print_realtime(summary, 1.0)
    print_verification(summary)
    return capsys.readouterr().out.splitlines()


@pytest.mark.pure
def test_a_thousand_agent_summary_is_short_and_names_min_median_max_and_the_busiest(
    capsys: pytest.CaptureFixture[str],
) -> None:
    """At n = 1000 every summary line is under 100 characters; the broadcasts line gives min,
    median and max, the busiest line the five busiest (ties in file order) with their counts."""
    summary = big_summary()
    lines = printed(capsys, summary)
    assert all(len(line) < LINE_LIMIT for line in lines), max(lines, key=len)
    counts = summary["broadcasts"]
    values = list(counts.values())
    stats = f"per agent min {min(values)}, median {statistics.median(values):g}, max {max(values)}"
    assert f"broadcasts: {sum(values)} from 1000 agents; {stats}" in lines
    order = sorted(range(len(values)), key=lambda k: (-values[k], k))[:5]
    busiest = [(summary["agents"][k], values[k]) for k in order]
    assert busiest[:2] == [("11", 80), ("501", 80)]
    named = next(line for line in lines if line.startswith("busiest: "))
    assert re.findall(r"(\S+) \((\d+)\)", named) == [(a, str(c)) for a, c in busiest]
    assert named.endswith("; --verbose lists all")
    assert "1000 agent processes (pids 40000 to 42997)" in lines
    assert "crashed: 4 agents (4 at t = 3.5, 41 at t = 40.5 and 2 more)" in lines


@pytest.mark.pure
def test_up_to_ten_agents_keep_each_agents_count_and_pid(capsys: pytest.CaptureFixture[str]) -> None:
    """At n = 5 the summary still names every agent's count and every pid, as before."""
    summary = big_summary(5)
    lines = printed(capsys, summary)
    each = ", ".join(f"{a}: {c}" for a, c in summary["broadcasts"].items())
    assert f"broadcasts per agent: {each} (total {summary['total_broadcasts']})" in lines
    assert "5 agent processes (pids 40000, 40003, 40006, 40009, 40012)" in lines
    faults = next(line for line in lines if line.startswith("faults: 2 copies dropped"))
    assert "; crashed: 4 at t = 3.5; keepalives: 0;" in faults


@pytest.mark.pure
def test_long_agent_ids_are_cut_in_the_busiest_line(capsys: pytest.CaptureFixture[str]) -> None:
    """An agent id of 40 characters among the busiest is cut to 12, so the line stays short."""
    summary = big_summary(50)
    long = "an-agent-whose-id-is-forty-characters-xx"
    summary["agents"][0] = long
    summary["broadcasts"] = {long: 10**6, **{a: c for a, c in summary["broadcasts"].items() if a != "1"}}
    busiest = next(line for line in printed(capsys, summary) if line.startswith("busiest: "))
    assert busiest.startswith("busiest: an-agent-... (1000000), ") and len(busiest) < LINE_LIMIT


@pytest.mark.pure
def test_verbose_lists_every_agent_in_aligned_columns(capsys: pytest.CaptureFixture[str]) -> None:
    """--verbose prints one row per agent (plain text off a terminal: aligned, no box drawing),
    with its broadcasts, pid and lateness, before the short summary."""
    summary = big_summary()
    lines = printed(capsys, summary, verbose=True)
    header = next(k for k, line in enumerate(lines) if line.startswith("agent "))
    rows = lines[header + 1 : header + 1 + 1000]
    assert [r.split()[0] for r in rows] == summary["agents"]
    assert len({len(r) for r in rows}) == 1  # aligned: every row as wide as the others
    assert rows[10].split()[2] == "80" and "40030" in rows[10].split()
    assert "lateness p99 (ms)" in lines[header] and "─" not in "".join(lines)
    assert not any("--verbose" in line for line in lines)  # no hint to ask for what is shown


@pytest.mark.pure
def test_plain_progress_lines_come_at_a_modest_rate_without_carriage_returns() -> None:
    """Off a terminal: one plain line at most every 5 s (none before), naming the phase and its
    counts, the sim time and broadcasts, then the figures; never a carriage return."""
    clock = [0.0]
    out = io.StringIO()
    p = RunProgress(6.0, console=Console(file=out, force_terminal=False), now=lambda: clock[0])
    assert not p.terminal
    for t, call in ((1.0, lambda: p.phase("spawning", 20, 50)), (4.9, lambda: p.phase("spawning", 50, 50)),
                    (5.0, lambda: p.phase("joining", 12, 50)), (7.0, lambda: p.phase("joining", 50, 50)),
                    (10.5, lambda: p.step(1.5, 240)), (12.0, lambda: p.step(3.0, 480))):  # fmt: skip
        clock[0] = t
        call()
        p.tick()
    with p.drawing():
        clock[0] = 17.0
        p.tick()
    text = out.getvalue()
    assert "\r" not in text
    assert text.splitlines() == [
        "etswarm: [5 s] agents joining: 12/50 agents joined",
        "etswarm: [10 s] sim time: t = 1.5 / 6 s, 240 broadcasts",
        "etswarm: [17 s] drawing figures",
    ]


@pytest.mark.pure
def test_a_real_time_run_shows_its_sim_time_from_the_wall_clock() -> None:
    """On the real-time clock, once every agent has joined, the sim time is estimated as speed x
    (wall - start), the start being the coordinator's lead after the last join; marked ~ and
    held at the horizon."""
    clock = [0.0]
    out = io.StringIO()
    p = RunProgress(6.0, speed=2.0, lead=0.5, console=Console(file=out, force_terminal=False), every=1.0,
                    now=lambda: clock[0])  # fmt: skip
    p.phase("joining", 19, 20)
    clock[0] = 1.0
    p.tick()
    p.phase("joining", 20, 20)  # sim time 0 falls at wall 1.5
    for clock[0] in (3.0, 10.0):
        p.tick()
    assert out.getvalue().splitlines() == [
        "etswarm: [1 s] agents joining: 19/20 agents joined",
        "etswarm: [3 s] sim time: t ~ 3 / 6 s (real time, speed 2)",
        "etswarm: [10 s] sim time: t ~ 6 / 6 s (real time, speed 2)",
    ]


@pytest.mark.threads
def test_on_a_terminal_the_progress_is_richs_transient_display() -> None:
    """On a terminal (forced): rich draws each phase with its bar and counts, in ANSI, and
    clears the display when the run stops; the callback shape progress(t, broadcasts) works."""
    out = io.StringIO()
    p = RunProgress(6.0, console=Console(file=out, force_terminal=True, width=100))
    assert p.terminal
    with p:
        p.phase("spawning", 50, 50)
        p.phase("joining", 30, 50)
        p(2.25, 321)  # what the coordinators call
    text = out.getvalue()
    assert "\x1b[" in text and "━" in text
    assert "50/50 processes started" in text and "30/50 agents joined" in text
    assert "t = 2.25 / 6 s, 321 broadcasts" in text
    assert text.endswith("\x1b[2K") or "\x1b[1A" in text  # the display erased: transient


@pytest.mark.pure
def test_the_wrote_line_names_only_what_is_there(tmp_path: Path) -> None:
    """An --external run without a recording or logs says it wrote summary.json only; a full
    run names the recording, the logs and each figure."""
    (tmp_path / "logs").mkdir()
    recording = tmp_path / "recording.mcap"
    names = _written(tmp_path, ["summary.json"], recording, credentials=False)
    assert wrote_line(tmp_path, names) == f"wrote summary.json in {tmp_path}/"
    recording.write_bytes(b"x")
    external = _written(tmp_path, ["summary.json"], None, credentials=False)  # a recorder of its own
    assert wrote_line(tmp_path, external) == f"wrote summary.json in {tmp_path}/"
    (tmp_path / "logs" / "agent-1.log").write_text("")
    staged = ["inputs.png", "summary.json", "trajectories.png"]
    line = wrote_line(tmp_path, _written(tmp_path, staged, recording, credentials=False))
    listed = "summary.json, recording.mcap, logs/ and 2 figures (inputs, trajectories)"
    assert line == f"wrote {listed} in {tmp_path}/"


def _exit_line(k: int, status: int) -> str:
    return f"agent {k} (pid {1000 + k}) exited with status {status}: RuntimeError: gone"


@pytest.mark.pure
def test_the_agents_group_reports_ten_exits_then_a_tally() -> None:
    """Past ten failed agents the group's report tallies the rest by status in one line, before
    its last; --verbose passes every exit through."""
    said: list[str] = []
    report = GroupReport(write=said.append)
    report("started 1000 agent processes (process group 7)")
    for k in range(1, 1001):
        report(_exit_line(k, 1 if k % 4 else 2))
    report("0 of 1000 agents exited 0")
    assert said[:11] == ["started 1000 agent processes (process group 7)"] + [
        _exit_line(k, 1 if k % 4 else 2) for k in range(1, 11)]  # fmt: skip
    assert said[11:] == [
        "and 990 more agents did not exit 0 (11, 12, 13, ...): 742 exited with status 1, "
        "248 exited with status 2 (--verbose shows each)",
        "0 of 1000 agents exited 0",
    ]
    everything: list[str] = []
    verbose = GroupReport(verbose=True, write=everything.append)
    for k in range(1, 21):
        verbose(_exit_line(k, 1))
    verbose("0 of 20 agents exited 0")
    assert everything == [_exit_line(k, 1) for k in range(1, 21)] + ["0 of 20 agents exited 0"]


class _Exited:
    """A child process that has exited with ``returncode``."""

    def __init__(self, pid: int, returncode: int) -> None:
        self.pid, self.returncode = pid, returncode

    def poll(self) -> int:
        return self.returncode


@pytest.mark.pure
def test_the_group_says_its_exits_through_the_report_it_is_given(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    """group_main(say=GroupReport) hands the report to the group it supervises: of 12 agents that
    all exit 1, the first 10 exits, one tally line, then the group's own last line."""
    import signal

    from etswarm.coordinator import group

    credentials = tmp_path / "credentials"  # a secure run's list of ids: no router asked
    credentials.mkdir()
    ids = [str(k) for k in range(1, 13)]
    for a in ids:
        (credentials / f"agent-{a}.json5").write_text("{}")

    def start_all(self: group.AgentGroup, argvs: dict[str, list[str]], rate: float) -> None:
        self.procs = {a: _Exited(1000 + int(a), 1) for a in argvs}  # type: ignore[misc]

    monkeypatch.setattr(group.AgentGroup, "start_all", start_all)
    monkeypatch.setattr(signal, "signal", lambda *_: None)  # the test's own SIGTERM stays
    said: list[str] = []
    status = group.group_main("r", "tcp/127.0.0.1:1", 1.0, ",".join(ids), tmp_path / "logs",
                              credentials=credentials, say=GroupReport(write=said.append))  # fmt: skip
    assert status == 1
    exits = [f"agent {k} (pid {1000 + k}) exited with status 1: (no log)" for k in range(1, 11)]
    tally = "and 2 more agents did not exit 0 (11, 12): 2 exited with status 1 (--verbose shows each)"
    assert said == [*exits, tally, "0 of 12 agents exited 0"]


@pytest.mark.pure
@pytest.mark.parametrize("verbose", [False, True])
def test_etswarm_agents_gives_the_group_its_report(verbose: bool, monkeypatch: pytest.MonkeyPatch) -> None:
    """`etswarm agents` calls group_main with a GroupReport as its ``say`` (--verbose: every exit)."""
    from etswarm.coordinator import group

    seen: dict[str, Any] = {}
    monkeypatch.setattr(group, "group_main", lambda *args, **kw: seen.update(kw) or 0)
    argv = ["agents", "--run-id", "r", "--connect", "tcp/127.0.0.1:1", "--ids", "1", *["--verbose"] * verbose]
    assert main(argv) == 0
    assert isinstance(seen["say"], GroupReport) and seen["say"].verbose is verbose


@pytest.mark.pure
def test_simulate_verbose_prints_every_agent(capsys: pytest.CaptureFixture[str]) -> None:
    """`etswarm simulate random-30 --verbose` (in-process) has a row for each of the 30 agents."""
    assert main(["simulate", "random-30", "--t-end", "0.2", "--verbose"]) == 0
    lines = capsys.readouterr().out.splitlines()
    header = next(k for k, line in enumerate(lines) if line.startswith("agent "))
    assert [line.split()[0] for line in lines[header + 1 : header + 31]] == [str(k) for k in range(1, 31)]


@pytest.mark.processes
def test_simulate_random_200_prints_a_short_summary() -> None:
    """`etswarm simulate random-200 --t-end 0.2`: a handful of lines, each under 100 characters,
    the law under the header, the broadcasts as min / median / max and nothing on stderr."""
    proc = run_cli(["simulate", "random-200", "--t-end", "0.2"])
    assert proc.returncode == 0 and proc.stderr == "", proc.stderr
    lines = proc.stdout.splitlines()
    assert len(lines) <= 7 and all(len(line) < LINE_LIMIT for line in lines), lines
    assert lines[1] == "law: dynamic", lines[1]
    stats = r"broadcasts: \d+ from 200 agents; per agent min \d+, median [\d.]+, max \d+"
    assert re.fullmatch(stats, lines[2]), lines[2]
    assert lines[3].startswith("busiest: ") and lines[3].count("(") == 5


@pytest.mark.pure
def test_the_real_time_coordinator_says_its_sim_time_at_most_ten_times_a_second() -> None:
    """The real-time clock driver's tick (the watchdog's, here 40 a second) says progress(t,
    BROADCASTS_UNSEEN) at most every 0.1 s, with t = speed (wall - t0) in [0, t_end], and once
    more at the horizon's wall time; the display shows that sim time, exact, without broadcasts."""
    from etswarm.bus.clock import ManualClock
    from etswarm.coordinator.realtime import PROGRESS_EVERY_S, RealtimeClock
    from etswarm.coordinator.spec import BROADCASTS_UNSEEN
    from etswarm.topology import load_topology

    clock = ManualClock(1000.0)
    said: list[tuple[float, float, int]] = []
    over: list[float] = []

    class Run:  # what the driver uses of the lifecycle
        def __init__(self) -> None:
            self.clock = clock
            self.progress = lambda t, broadcasts: said.append((clock.now, t, broadcasts))

        def progressed(self) -> None:
            pass

        def steps_over(self) -> None:
            over.append(clock.now)

    driver = RealtimeClock(load_topology("paper-g1"), 3.0, 2.0, ())
    driver.attach(Run())  # type: ignore[arg-type]
    t0 = driver.start_fields()["t0"]
    driver.begin()
    while not over:
        clock.now += 0.025
        driver.tick()
    walls = [w for w, _, _ in said]
    assert all(b - a >= PROGRESS_EVERY_S - 1e-9 for a, b in itertools.pairwise(walls[:-1]))
    assert 18 <= len(said) <= 22 and over == [walls[-1]]  # 0.55 s to t0, then 1.5 s of wall time
    assert all(t == min(3.0, max(0.0, 2.0 * (w - t0))) and b == BROADCASTS_UNSEEN for w, t, b in said)
    assert said[0][1] == 0.0 and said[-1][1] == 3.0
    shown = RunProgress(3.0, speed=2.0, console=Console(file=io.StringIO()))
    shown(1.5, BROADCASTS_UNSEEN)
    assert shown.detail("steps") == "t = 1.5 / 3 s (real time, speed 2)"


@pytest.mark.processes
@pytest.mark.slow
def test_a_good_networked_run_writes_nothing_on_stderr(tmp_path: Path) -> None:
    """`etswarm run paper-g1 --out DIR` (router, recorder, five agents, the figures drawn): exit 0,
    the summary on stdout and not one line on stderr (no warning, no progress on a short run)."""
    proc = run_cli(["run", "paper-g1", "--x0-seed", "0", "--out", str(tmp_path / "out")], timeout=300)
    assert proc.returncode == 0 and proc.stderr == "", proc.stderr
    assert "verified" in proc.stdout and (tmp_path / "out" / "trajectories.png").is_file()
