"""Benchmark of the real-time clock (prints its figures; writes docs/figures/realtime-*.png).

1. Lateness (wall fired - wall planned, per broadcast) and delivery delay (sim time applied -
   stamp, per applied copy) at speed 1 for 5, 20 and 50 agents.
2. The largest swarm of agent processes this machine holds in real time with lateness p99
   below 5 ms.
3. The highest --speed at which paper-g1 still ends within 15% of the exact clock's broadcasts
   and with a consensus error no worse than 15% above the exact clock's.
4. The CPU an idle agent uses (one that waits for a trigger that never comes), from /proc.

`python bench/realtime.py [--quick]`
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from etswarm.bus.session import free_tcp_endpoint  # noqa: E402
from etswarm.coordinator.simulate import simulate  # noqa: E402
from etswarm.coordinator.summary import build_summary  # noqa: E402
from etswarm.topology import load_topology  # noqa: E402
from etswarm.topology.initial import initial_states  # noqa: E402
from tests.procs import run_json  # noqa: E402


def run(name: str, out: Path, *extra: str) -> dict[str, Any]:
    argv = ["run", name, "--clock", "realtime", "--x0-seed", "0", "--out", str(out),
            "--listen", free_tcp_endpoint(), *extra]  # fmt: skip
    return run_json(argv, timeout=1800, cwd=ROOT)


def exact(name: str, t_end: float) -> dict[str, Any]:
    t = load_topology(name, {"horizon": t_end})
    r = simulate(t, initial_states(t, 0))
    return build_summary(t, "exact", r.t_end, r.reports)


def line(s: dict[str, Any]) -> str:
    late, delay = s["lateness_ms"], s["delivery_delay_ms"]
    return (
        f"lateness p50 {late['p50']:.2f} p99 {late['p99']:.2f} max {late['max']:.1f} ms; "
        f"delivery delay p50 {delay['p50']:.2f} p99 {delay['p99']:.2f} max {delay['max']:.1f} ms; "
        f"{s['total_broadcasts']} broadcasts, consensus error {s['consensus_error']:.2e}, "
        f"psi restarts {sum(s['psi_restarts'].values())}"
    )


def cpu_ticks(pid: int) -> int:
    with open(f"/proc/{pid}/stat") as f:
        fields = f.read().rsplit(")", 1)[1].split()
    return int(fields[11]) + int(fields[12])


def idle_agent_cpu(tmp: Path) -> float:
    """Percent of one core an agent uses while it waits: paper-g1 from x0 = 0 never triggers."""
    x0 = tmp / "zero.json"
    x0.write_text(json.dumps({a: [0.0, 0.0, 0.0] for a in "12345"}))
    run_id = f"idle{os.getpid()}"
    argv = [sys.executable, "-m", "etswarm.cli.main", "run", "paper-g1", "--clock", "realtime", "--x0",
            str(x0), "--t-end", "12", "--run-id", run_id, "--out", str(tmp / "idle"),
            "--listen", free_tcp_endpoint()]  # fmt: skip
    proc = subprocess.Popen(argv, cwd=ROOT, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    try:
        time.sleep(6.0)  # joined and started
        pids = [int(p) for p in os.listdir("/proc") if p.isdigit() and _is_agent(int(p), run_id)]
        before = {p: cpu_ticks(p) for p in pids}
        t0 = time.monotonic()
        time.sleep(4.0)
        spent = max((cpu_ticks(p) - before[p]) / os.sysconf("SC_CLK_TCK") for p in pids)
        return 100.0 * spent / (time.monotonic() - t0)
    finally:
        proc.wait(timeout=120)


def _is_agent(pid: int, run_id: str) -> bool:
    try:
        cmd = Path(f"/proc/{pid}/cmdline").read_bytes().split(b"\0")
    except OSError:
        return False
    return b"etswarm.agents.process" in cmd and run_id.encode() in cmd


def plot(results: dict[int, dict[str, Any]], out: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(1, 2, figsize=(10, 3.6), constrained_layout=True)
    ns = sorted(results)
    panels = ((axes[0], "lateness_ms", "lateness (ms, wall)"),
              (axes[1], "delivery_delay_ms", "delivery delay (ms, sim = wall at speed 1)"))  # fmt: skip
    for ax, key, title in panels:
        for q, style in (("p50", "o-"), ("p99", "s-"), ("max", "^--")):
            ax.plot(ns, [results[n][key][q] for n in ns], style, label=q)
        ax.axhline(5.0, color="r", lw=0.8, ls=":")
        ax.set_yscale("log")
        ax.set_xlabel("agent processes (speed 1)")
        ax.set_title(title, fontsize=10)
        ax.legend()
    out.mkdir(parents=True, exist_ok=True)
    fig.savefig(out / "realtime-lateness.png", dpi=90)
    plt.close(fig)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--quick", action="store_true", help="5 and 20 agents, two speeds")
    parser.add_argument("--figures", type=Path, default=ROOT / "docs" / "figures")
    args = parser.parse_args()
    sizes = (5, 20) if args.quick else (5, 20, 50)
    with tempfile.TemporaryDirectory() as tmp_name:
        tmp = Path(tmp_name)
        results: dict[int, dict[str, Any]] = {}
        for n in sizes:
            name = "paper-g1" if n == 5 else f"random-{n}"
            s = run(name, tmp / name, "--t-end", "4")
            results[n] = s
            print(f"{name} (n = {n}, speed 1, t_end 4): {line(s)}")
        largest = max((n for n in sizes if results[n]["lateness_ms"]["p99"] < 5.0), default=None)
        if not args.quick:
            for n in (30, 40, 75, 100):
                s = run(f"random-{n}", tmp / f"r{n}", "--t-end", "3")
                ok = s["lateness_ms"]["p99"] < 5.0
                print(f"random-{n} (t_end 3): {line(s)}{'' if ok else '  <- p99 over 5 ms'}")
                results[n] = s
            largest = None  # the largest n such that it and every smaller swarm holds
            for n in sorted(results):
                if results[n]["lateness_ms"]["p99"] >= 5.0:
                    break
                largest = n
        print(f"largest swarm with lateness p99 below 5 ms (and every smaller one): {largest} agents")
        plot(results, args.figures)
        ref = exact("paper-g1", 6.0)
        best = None
        for speed in (1, 2, 4, 8) if args.quick else (1, 2, 4, 8, 16, 32):
            s = run("paper-g1", tmp / f"s{speed}", "--speed", str(speed))
            b = s["total_broadcasts"] / ref["total_broadcasts"]
            c = s["consensus_error"] / ref["consensus_error"]
            ok = abs(b - 1) <= 0.15 and c <= 1.15
            if ok:
                best = speed  # speeds ascend: the last that holds is the highest
            print(
                f"paper-g1 at speed {speed}: broadcasts {b:.3f} x exact, consensus error {c:.2f} x exact, "
                f"{line(s)}{'' if ok else '  <- outside 15%'}"
            )
        print(f"highest speed within 15% of the exact clock (broadcasts, consensus error): {best}")
        print(f"idle agent: {idle_agent_cpu(tmp):.2f}% of one core (target < 1%)")


if __name__ == "__main__":
    main()
