"""Benchmark of swarm size: `etswarm run random-N` from 10 to 1000 agent processes (prints its
figures, plots them, exits 1 if a target is missed).

For each N, on the virtual clock (horizon ~120/N sim seconds, so that every size takes about
a thousand events):

- join time: from the command's start until every agent has joined (spawning, paced by the
  joins, plus the rest of the joining; the summary's timing.spawn_s + timing.join_s);
- memory while the swarm is up (sampled from /proc/<pid>/smaps_rollup every 2 s, the largest
  total kept): PSS of all the run's processes, and each agent's private memory (Private_Clean
  + Private_Dirty: what is its own, shared library pages excluded);
- the virtual clock's start (the initial broadcasts and plans, no event: timing.start_s), its
  wall time and the swarm's CPU per event over the events (and with the start's CPU added), the
  share of the machine's cores busy while it steps, the median and p90 events per round (safe
  batches, issue 28) and the control messages (grants, plans, control) per broadcast;
- the trigger times against `simulate`, bit for bit.

With ``--baseline REV`` the same sizes run on that revision too (a git worktree, its own
kernel built), alternating with this tree at each size, so both are taken side by side.

Then an idle swarm (all agents joined, the run never started: one agent of the topology is
missing), for the CPU an idle agent costs; and, with ``--realtime-n``, the real-time clock
(the run completes and the recorder verifies every broadcast).

Targets (issues 15 and 28), at the largest N: CPU per event at most 1.5x the smallest N's, at
most 2.5 ms of wall time per event with the cores at least 90% busy, a median round of at least
5 events, at most 2 control messages per broadcast, joined in under 60 s, private memory at most
10 MiB per agent.

`python bench/scale.py [--ns 10,100,1000] [--baseline REV] [--realtime-n N] [--idle-n N] [--plot PATH]`
"""

from __future__ import annotations

import argparse
import contextlib
import json
import os
import signal
import statistics
import subprocess
import sys
import tempfile
import threading
import time
from pathlib import Path
from typing import Any

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

import trees  # noqa: E402  (bench/trees.py: another tree of the project beside this one)

from etswarm.bus.session import free_tcp_endpoint  # noqa: E402
from tests.helpers import exact_trigger_times  # noqa: E402

CLI = [sys.executable, "-m", "etswarm.cli.main"]
TARGET_JOIN_S, TARGET_PSS_GIB, TARGET_PRIVATE_MIB = 60.0, 12.0, 10.0
# issue 28's, at the largest n against the smallest: CPU per event at most 1.5x, wall per event at
# most 2.5 ms with the cores at least 90% busy, a median round of at least 5 events, at most 2
# control messages per broadcast
TARGET_CPU_RATIO, TARGET_WALL_MS, TARGET_BUSY, TARGET_BATCH, TARGET_CONTROL = 1.5, 2.5, 0.9, 5.0, 2.0


def descendants(pid: int) -> list[int]:
    """``pid`` and every process below it (from /proc's children lists)."""
    out, todo = [], [pid]
    while todo:
        p = todo.pop()
        out.append(p)
        try:
            for task in os.listdir(f"/proc/{p}/task"):
                with open(f"/proc/{p}/task/{task}/children") as f:
                    todo.extend(int(c) for c in f.read().split())
        except OSError:
            continue
    return out


def memory_kb(pid: int) -> tuple[int, int, bool] | None:
    """(PSS, private, is an agent) of one process, in kB; None if it is gone."""
    try:
        with open(f"/proc/{pid}/smaps_rollup") as f:
            fields = {k: int(v.split()[0]) for k, v in (line.split(":", 1) for line in f if ":" in line)
                      if v.strip().endswith("kB")}  # fmt: skip
        with open(f"/proc/{pid}/cmdline", "rb") as f:
            agent = b"etswarm.agents.process" in f.read()
    except (OSError, ValueError):
        return None
    return fields.get("Pss", 0), fields.get("Private_Clean", 0) + fields.get("Private_Dirty", 0), agent


class MemorySampler:
    """Samples a process tree every ``every`` seconds on a thread; keeps the largest total PSS."""

    def __init__(self, pid: int, every: float = 2.0) -> None:
        self.pid, self.every = pid, every
        self.peak_pss_kb = 0
        self.private_kb: list[int] = []  # each agent's, at the peak
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, daemon=True)
        self._thread.start()

    def _run(self) -> None:
        while not self._stop.wait(self.every):  # reading 1000 smaps_rollup costs about 0.2 s of CPU
            got = [m for m in (memory_kb(p) for p in descendants(self.pid)) if m is not None]
            total = sum(m[0] for m in got)
            if total > self.peak_pss_kb:
                self.peak_pss_kb = total
                self.private_kb = [m[1] for m in got if m[2]]

    def stop(self) -> None:
        self._stop.set()
        self._thread.join()


def run_swarm(
    n: int, t_end: float, out: Path, *extra: str, tree: Path = ROOT
) -> tuple[dict[str, Any], float, MemorySampler]:
    """One `etswarm run random-N --json` of ``tree``: its summary, the wall time to all joined, memory."""
    argv = [*trees.cli(tree), "run", f"random-{n}", "--x0-seed", "0", "--t-end", f"{t_end:g}", "--out",
            str(out), "--force", "--listen", free_tcp_endpoint(), "--json", *extra]  # fmt: skip
    proc = subprocess.Popen(argv, cwd=tree, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    sampler = MemorySampler(proc.pid, every=0.25 if n <= 200 else 2.0)  # a small run is over in seconds
    try:
        stdout, stderr = proc.communicate(timeout=1800)
    finally:
        sampler.stop()
    if proc.returncode != 0:
        raise SystemExit(f"random-{n}: exit {proc.returncode}: {stderr.strip().splitlines()[-1:]}")
    summary = json.loads(stdout)
    tm = summary["timing"]
    return summary, (tm["spawn_s"] or 0.0) + tm["join_s"], sampler


def idle_cpu(n: int, seconds: float = 20.0) -> float:
    """CPU seconds per second an idle agent uses: N - 1 agents of random-N joined, waiting for
    the missing one, measured over ``seconds``."""
    endpoint = free_tcp_endpoint()
    with tempfile.TemporaryDirectory() as tmp:
        procs = [subprocess.Popen([*CLI, "router", "--listen", endpoint], cwd=ROOT, start_new_session=True,
                                  stderr=subprocess.DEVNULL)]  # fmt: skip
        try:
            time.sleep(1.0)
            coordinator = [*CLI, "run", f"random-{n}", "--external", "--connect", endpoint,
                           "--run-id", "idle", "--out", f"{tmp}/c", "--json"]  # fmt: skip
            procs.append(subprocess.Popen(coordinator, cwd=ROOT, start_new_session=True,
                                          stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL))  # fmt: skip
            group = [*CLI, "agents", "--run-id", "idle", "--connect", endpoint, "--ids", f"1..{n - 1}"]
            procs.append(subprocess.Popen(group, cwd=tmp, start_new_session=True,
                                          stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL))  # fmt: skip
            agents = wait_for_agents(procs[-1].pid, n - 1, 300.0)
            time.sleep(5.0)  # every agent joined and settled
            before = sum(cpu_s(p) for p in agents)
            time.sleep(seconds)
            after = sum(cpu_s(p) for p in agents)
        finally:
            for p in procs:
                with contextlib.suppress(ProcessLookupError):
                    os.killpg(p.pid, signal.SIGKILL)
                p.wait()
    return (after - before) / seconds / len(agents)


def wait_for_agents(group_pid: int, count: int, timeout: float) -> list[int]:
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        agents = [p for p in descendants(group_pid) if (memory_kb(p) or (0, 0, False))[2]]
        if len(agents) >= count:
            return agents
        time.sleep(1.0)
    raise SystemExit(f"idle swarm: {count} agents did not start within {timeout:g} s")


def cpu_s(pid: int) -> float:
    try:
        with open(f"/proc/{pid}/stat") as f:
            fields = f.read().rsplit(")", 1)[1].split()
    except OSError:
        return 0.0
    return (int(fields[11]) + int(fields[12])) / os.sysconf("SC_CLK_TCK")


def plot(rows: list[dict[str, Any]], path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    ns = [r["n"] for r in rows]
    fig, axes = plt.subplots(1, 3, figsize=(12, 3.4), constrained_layout=True)
    panels = (
        ("join time (s)", [r["join_s"] for r in rows], TARGET_JOIN_S),
        ("total PSS (GiB)", [r["pss_gib"] for r in rows], TARGET_PSS_GIB),
        ("virtual clock per event (ms)", [1e3 * r["per_event_s"] for r in rows], None),
    )
    for ax, (title, ys, target) in zip(axes, panels, strict=True):
        ax.plot(ns, ys, "o-", color="tab:blue")
        if target is not None:
            ax.axhline(target, color="tab:red", ls="--", lw=1, label=f"target {target:g}")
            ax.legend(fontsize=8)
        ax.set_xscale("log")
        ax.set_xlabel("agents (processes)")
        ax.set_title(title, fontsize=10)
    fig.suptitle("etswarm run random-N on one 2-core machine (bench/scale.py)", fontsize=10)
    fig.savefig(path, dpi=90)
    plt.close(fig)


def compile_sources() -> None:
    """Bytecode for every package, as an installed package has it: an editable checkout under
    PYTHONDONTWRITEBYTECODE would compile the agents' modules again in each of N processes."""
    import compileall

    for package in ("topology", "bus", "faults", "security", "agents", "recorder", "coordinator", "cli"):
        compileall.compile_dir(ROOT / package, quiet=1)


def figures(
    summary: dict[str, Any], join_s: float, mem: MemorySampler, n: int, t_end: float
) -> dict[str, Any]:
    """One run's figures (a baseline tree's summary may lack the newer timing keys: None)."""
    tm = summary["timing"]
    events = tm["events"] or 1
    cpu = tm["swarm_cpu_per_event_s"] or 0.0
    start_cpu = tm.get("start_cpu_s")
    private = sorted(mem.private_kb) or [0]
    return {"n": n, "events": tm["events"], "join_s": join_s, "pss_gib": mem.peak_pss_kb / 2**20,
            "private_median_mib": statistics.median(private) / 1024, "private_max_mib": private[-1] / 1024,
            "per_event_s": tm["per_event_mean_s"] or 0.0, "cpu_per_event_s": cpu,
            "cpu_with_start_s": None if start_cpu is None else cpu + start_cpu / events,
            "start_s": tm.get("start_s"),
            "busy": cpu * events / tm["steps_s"] / (os.cpu_count() or 1) if tm["steps_s"] else 0.0,
            "batch_median": tm.get("batch_median"), "batch_p90": tm.get("batch_p90"),
            "control_per_broadcast": summary["control_messages"] / summary["total_broadcasts"],
            "exact": summary["trigger_times"] == exact_trigger_times(f"random-{n}", t_end),
            "verified": summary["verification"]["ok"]}  # fmt: skip


def _g(v: float | None, scale: float = 1.0, fmt: str = "{:.2f}") -> str:
    return "-" if v is None else fmt.format(scale * v)


HEADER = (f"{'tree':>8} {'agents':>6} {'events':>6} {'join s':>6} {'PSS GiB':>7} {'priv MiB':>9} "
          f"{'start s':>7} {'ms/ev':>6} {'CPU ms/ev':>9} {'w/ start':>8} {'busy':>5} {'batch':>7} "
          f"{'ctl/bc':>6}  exact")  # fmt: skip


def line(tree: str, r: dict[str, Any]) -> str:
    batch = "-" if r["batch_median"] is None else f"{r['batch_median']}/{r['batch_p90']}"
    return (f"{tree:>8} {r['n']:6d} {r['events']:6d} {r['join_s']:6.1f} {r['pss_gib']:7.2f} "
            f"{r['private_median_mib']:4.1f}/{r['private_max_mib']:4.1f} {_g(r['start_s']):>7} "
            f"{1e3 * r['per_event_s']:6.2f} {1e3 * r['cpu_per_event_s']:9.2f} "
            f"{_g(r['cpu_with_start_s'], 1e3):>8} {100 * r['busy']:4.0f}% {batch:>7} "
            f"{r['control_per_broadcast']:6.2f}  {'bit-identical' if r['exact'] else 'DIFFERS'}"
            f"{'' if r['verified'] else ', NOT VERIFIED'}")  # fmt: skip


def target_lines(rows: list[dict[str, Any]]) -> list[str]:
    """Each target at the largest n (against the smallest for the CPU ratio), met or MISSED."""
    small, big = rows[0], rows[-1]
    checks = [
        (f"CPU per event at n = {big['n']} over n = {small['n']}",
         big["cpu_per_event_s"] / max(small["cpu_per_event_s"], 1e-12), TARGET_CPU_RATIO, True),
        (f"wall ms per event at n = {big['n']}", 1e3 * big["per_event_s"], TARGET_WALL_MS, True),
        (f"cores busy while stepping at n = {big['n']}", big["busy"], TARGET_BUSY, False),
        (f"median batch at n = {big['n']}", big["batch_median"] or 0.0, TARGET_BATCH, False),
        (f"control messages per broadcast at n = {big['n']}", big["control_per_broadcast"], TARGET_CONTROL,
         True),
        (f"joined in (s) at n = {big['n']}", big["join_s"], TARGET_JOIN_S, True),
        (f"private MiB per agent at n = {big['n']}", big["private_max_mib"], TARGET_PRIVATE_MIB, True),
    ]  # fmt: skip
    out = []
    for what, value, target, below in checks:
        ok = value <= target if below else value >= target
        sign, verdict = "<=" if below else ">=", "met" if ok else "MISSED"
        out.append(f"target: {what} {value:.2f} {sign} {target:g}: {verdict}")
    return out


def main() -> int:
    raw = argparse.RawDescriptionHelpFormatter
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=raw)
    parser.add_argument("--ns", default="10,100,1000", help="swarm sizes, comma-separated")
    parser.add_argument("--baseline", default=None, help="an older tree's revision, run beside this one")
    parser.add_argument("--realtime-n", type=int, default=0, help="the real-time run's size (0: none)")
    parser.add_argument("--idle-n", type=int, default=100, help="the idle swarm's size (0: none)")
    parser.add_argument("--plot", type=Path, default=ROOT / "docs" / "figures" / "scale.png")
    args = parser.parse_args()
    ns = [int(v) for v in args.ns.split(",")]
    compile_sources()
    with tempfile.TemporaryDirectory(prefix="etswarm-scale-") as tmp:
        tree_of = {"now": ROOT}
        if args.baseline:
            base = Path(tmp) / "baseline"
            add = ["git", "-C", str(ROOT), "worktree", "add", "--detach", "-q", str(base), args.baseline]
            subprocess.run(add, check=True)
            subprocess.run([sys.executable, "-m", "compileall", "-q", str(base)], check=True,
                           stdout=subprocess.DEVNULL)  # fmt: skip
            if (base / "tools" / "native.py").exists():  # the baseline's own kernel, from its sources
                subprocess.run([sys.executable, "tools/native.py"], cwd=base, check=False,
                               stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)  # fmt: skip
            tree_of = {"baseline": base, "now": ROOT}
        try:
            return _measure(args, ns, tree_of, Path(tmp))
        finally:
            if args.baseline:
                gone = ["git", "-C", str(ROOT), "worktree", "remove", "--force", str(tree_of["baseline"])]
                subprocess.run(gone, check=False)


def _measure(args: argparse.Namespace, ns: list[int], tree_of: dict[str, Path], tmp: Path) -> int:
    rows: dict[str, list[dict[str, Any]]] = {name: [] for name in tree_of}
    missed = []
    print(HEADER)
    for n in ns:
        t_end = min(2.0, 120.0 / n)
        for name, tree in tree_of.items():  # side by side, the trees alternating at each n
            summary, join_s, mem = run_swarm(n, t_end, tmp / f"{name}{n}", tree=tree)
            row = figures(summary, join_s, mem, n, t_end)
            rows[name].append(row)
            print(line(name, row), flush=True)
            if not row["exact"] or not row["verified"]:
                why = "trigger times differ" if not row["exact"] else "not verified"
                missed.append(f"{name} random-{n}: {why}")
    for name, got in rows.items():
        for text in target_lines(got):
            print(f"{name}: {text}")
            if name == "now" and "MISSED" in text:
                missed.append(text)
    if args.idle_n:
        per = idle_cpu(args.idle_n)
        print(f"idle agent ({args.idle_n - 1} joined, waiting): {1e3 * per:.2f} ms of CPU per second "
              f"({100 * per:.3f}% of a core)")  # fmt: skip
    if args.realtime_n:
        n = args.realtime_n
        t0 = time.monotonic()
        s, join_s, _ = run_swarm(n, 0.05, tmp / f"r{n}", "--clock", "realtime", "--speed", "0.1")
        ok = s["verification"]["ok"] and s["recorded_broadcasts"] == s["total_broadcasts"]
        late = s["lateness_ms"]
        print(f"real time, random-{n} to t = 0.05 at speed 0.1: {s['total_broadcasts']} broadcasts, "
              f"{s['recorded_broadcasts']} recorded, {'verified' if ok else 'NOT VERIFIED'}; joined in "
              f"{join_s:.1f} s, {time.monotonic() - t0:.1f} s in all; lateness p50 {late['p50']} ms, "
              f"p99 {late['p99']} ms")  # fmt: skip
        if not ok:
            missed.append(f"real-time random-{n} not verified")
    plot(rows["now"], args.plot)
    print(f"plot: {args.plot}")
    for m in missed:
        print(f"MISSED: {m}")
    return 1 if missed else 0


if __name__ == "__main__":
    sys.exit(main())
