"""Where a virtual-clock run's CPU goes, by phase and by process kind (issue 28).

Runs ``etswarm run random-N`` (virtual clock) while a thread samples every process of the run
from /proc (each thread's ``schedstat``: CPU nanoseconds and the times it was put on a core,
that is, its wake-ups), then reads the recording for the phases' instants (its publish times:
the router's receive times): ``start`` (control start) to the first grant is the start phase
(the initial broadcasts, their deliveries and the initial plans: no event), the first grant to
``stop`` the events. For each phase and process kind (agents, launcher: the coordinator and
the embedded router, recorder) it prints the CPU and the wake-ups, per event in the events'
phase, and the messages of the run by kind (from the recording). Idle agents are measured
apart (bench/scale.py's idle swarm).

``python bench/anatomy.py [--ns 10,100] [--events 1000] [--every 0.1]``: each N runs to about
``--events`` events (the horizon bench/scale.py uses: ``min(2, 120 / N)``, unless ``--t-end``).
"""

from __future__ import annotations

import argparse
import bisect
import json
import os
import subprocess
import sys
import tempfile
import threading
import time
from collections import Counter
from pathlib import Path
from typing import Any

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from etswarm.bus.session import free_tcp_endpoint  # noqa: E402

KINDS = ("agents", "launcher", "recorder")


def kind_of(pid: int) -> str | None:
    try:
        with open(f"/proc/{pid}/cmdline", "rb") as f:
            cmd = f.read()
    except OSError:
        return None
    if b"etswarm.agents.process" in cmd:
        return "agents"
    if b"etswarm.recorder.process" in cmd:
        return "recorder"
    return "launcher"


def children(pid: int) -> list[int]:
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


def sample(pids: dict[int, str]) -> dict[str, tuple[int, int, int]]:
    """Per kind: (CPU ns, wake-ups (timeslices), minor page faults) summed over its processes' threads."""
    total = {k: [0, 0, 0] for k in KINDS}
    for pid, kind in pids.items():
        try:
            tasks = os.listdir(f"/proc/{pid}/task")
            with open(f"/proc/{pid}/stat") as f:
                minflt = int(f.read().rsplit(")", 1)[1].split()[7])
        except (OSError, ValueError, IndexError):
            continue
        acc = total[kind]
        acc[2] += minflt
        for tid in tasks:
            try:
                with open(f"/proc/{pid}/task/{tid}/schedstat") as f:
                    run_ns, _wait, slices = f.read().split()
            except (OSError, ValueError):
                continue
            acc[0] += int(run_ns)
            acc[1] += int(slices)
    return {k: (v[0], v[1], v[2]) for k, v in total.items()}


class Sampler:
    """Samples the run's process tree every ``every`` seconds: (time_ns, per-kind counters)."""

    def __init__(self, root: int, every: float) -> None:
        self.root, self.every = root, every
        self.samples: list[tuple[int, dict[str, tuple[int, int, int]]]] = []
        self.pids: dict[int, str] = {}
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, daemon=True)
        self._thread.start()

    def _run(self) -> None:
        last_scan = 0.0
        while not self._stop.wait(self.every):
            if time.monotonic() - last_scan > 1.0:  # new processes while joining
                for p in children(self.root):
                    if p not in self.pids and (k := kind_of(p)) is not None:
                        self.pids[p] = k
                last_scan = time.monotonic()
            self.samples.append((time.time_ns(), sample(self.pids)))

    def stop(self) -> None:
        self._stop.set()
        self._thread.join()

    def at(self, t_ns: int) -> dict[str, tuple[float, float, float]]:
        """Per kind (CPU s, wake-ups, minor faults) at ``t_ns``, interpolated between samples
        (cumulative counters of the processes seen so far)."""
        times = [s[0] for s in self.samples]
        i = bisect.bisect_left(times, t_ns)
        i = min(max(i, 1), len(times) - 1)
        (t0, a), (t1, b) = self.samples[i - 1], self.samples[i]
        w = 0.0 if t1 == t0 else min(max((t_ns - t0) / (t1 - t0), 0.0), 1.0)
        return {k: ((a[k][0] + w * (b[k][0] - a[k][0])) / 1e9, a[k][1] + w * (b[k][1] - a[k][1]),
                    a[k][2] + w * (b[k][2] - a[k][2])) for k in KINDS}  # fmt: skip


def phases(recording: Path) -> tuple[dict[str, int], Counter[str]]:
    """The publish times (ns) of control start, the first grant and stop, and the messages by topic kind."""
    from mcap.reader import make_reader

    found: dict[str, int] = {}
    kinds: Counter[str] = Counter()
    with recording.open("rb") as f:
        for _, channel, message in make_reader(f).iter_messages(log_time_order=False):
            topic = channel.topic
            kind = topic.rsplit("/", 1)[-1] if topic.startswith("/agent/") else topic
            kinds[kind] += 1
            if topic == "/coordinator/control":
                what = json.loads(message.data)["kind"]
                found.setdefault(what, message.publish_time)
            elif topic == "/coordinator/grant":
                first = found.get("first_grant", message.publish_time)
                found["first_grant"] = min(first, message.publish_time)
    return found, kinds


def one(n: int, t_end: float, every: float) -> dict[str, Any]:
    with tempfile.TemporaryDirectory() as tmp:
        out = Path(tmp) / "o"
        argv = [sys.executable, "-m", "etswarm.cli.main", "run", f"random-{n}", "--x0-seed", "0",
                "--t-end", f"{t_end:g}", "--out", str(out), "--listen", free_tcp_endpoint(),
                "--json"]  # fmt: skip
        proc = subprocess.Popen(argv, cwd=ROOT, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
        sampler = Sampler(proc.pid, every)
        try:
            stdout, stderr = proc.communicate(timeout=3600)
        finally:
            sampler.stop()
        if proc.returncode != 0:
            raise SystemExit(f"random-{n}: exit {proc.returncode}: {stderr.strip()[-400:]}")
        summary = json.loads(stdout)
        at, kinds = phases(out / "recording.mcap")
    start, first, stop = (sampler.at(at[k]) for k in ("start", "first_grant", "stop"))
    events = summary["timing"]["events"]
    return {"n": n, "t_end": t_end, "events": events, "summary": summary, "kinds": kinds,
            "start_s": (at["first_grant"] - at["start"]) / 1e9,
            "steps_s": (at["stop"] - at["first_grant"]) / 1e9,
            "start": {k: tuple(first[k][q] - start[k][q] for q in range(3)) for k in KINDS},
            "steps": {k: tuple(stop[k][q] - first[k][q] for q in range(3)) for k in KINDS}}  # fmt: skip


def report(r: dict[str, Any]) -> None:
    n, ev, tm = r["n"], r["events"], r["summary"]["timing"]
    print(f"random-{n} to t = {r['t_end']:g}: {ev} events; summary: "
          f"{1e3 * tm['swarm_cpu_per_event_s']:.2f} ms CPU per event, "
          f"{1e3 * tm['per_event_mean_s']:.2f} ms wall per event")  # fmt: skip
    s, st = r["start"], r["steps"]
    cpu_start = sum(v[0] for v in s.values())
    print(f"  start phase (initial broadcasts and plans): {r['start_s']:.2f} s wall, {cpu_start:.2f} s CPU "
          f"({1e3 * cpu_start / ev:.2f} ms per event of the run): "
          + ", ".join(f"{k} {v[0]:.2f} s, {v[1]:.0f} wake-ups, {v[2]:.0f} faults"
                      for k, v in s.items()))  # fmt: skip
    cpu_steps = sum(v[0] for v in st.values())
    print(f"  events: {r['steps_s']:.2f} s wall ({1e3 * r['steps_s'] / ev:.2f} ms per event), "
          f"{1e3 * cpu_steps / ev:.2f} ms CPU per event: "
          + ", ".join(f"{k} {1e3 * v[0] / ev:.2f} ms, {v[1] / ev:.1f} wake-ups, {v[2] / ev:.1f} faults"
                      for k, v in st.items()))  # fmt: skip
    k = r["kinds"]
    print(f"  messages per event: grants {k['/coordinator/grant'] / ev:.2f}, states {k['state'] / ev:.2f}, "
          f"plans {k['plan'] / ev:.2f}; whole run: " + ", ".join(f"{a} {b}" for a, b in sorted(k.items())
                                                               if not a.startswith("/agent")))  # fmt: skip


def main() -> None:
    raw = argparse.RawDescriptionHelpFormatter
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=raw)
    parser.add_argument("--ns", default="10,100")
    parser.add_argument("--t-end", type=float, default=None)
    parser.add_argument("--every", type=float, default=0.1, help="sampling period, seconds")
    args = parser.parse_args()
    for n in (int(v) for v in args.ns.split(",")):
        t_end = args.t_end if args.t_end is not None else min(2.0, 120.0 / n)
        report(one(n, t_end, args.every if n <= 200 else max(args.every, 1.0)))


if __name__ == "__main__":
    main()
