"""The CPU per message, side by side with an older tree (issue 17; prints its figures, plots them).

Every figure is taken for both trees in this one invocation, their runs alternating (this machine
drifts: only figures taken side by side compare). The older tree is a git worktree of
``--baseline`` (default 7d60e06, before the compiled kernel) run by this venv's interpreter, with
its own compiled kernel when it has one (``tools/native.py``), as a user would run it.

1. ``simulate`` random-1000 to t = 0.3: events per second (best of 5), the baseline, this tree as
   Python (``ETSWARM_PURE=1``) and compiled; the trigger times of all three hashed (bit for bit).
2. The virtual clock, random-50 to t = 2: the swarm's CPU per event, an agent handler's CPU per
   message, the wall time per event and the largest private memory (RssAnon) of an agent process:
   medians of ``--repeats`` runs of each tree.
3. Real time at speed 1, random-100 to t = 3: delivery delay p99 and lateness p99 for each tree,
   then (this tree only) the largest of 50, 100, 150, 200, 300 agents with lateness p99 below 5 ms.
4. The floor under 2 and 3: a bare zenoh ping-pong's CPU per round trip, each tree's own
   ``bench/pingpong.py`` (its bus, its zenoh settings), medians of three runs each, alternating.

``python bench/perf.py [--baseline REV] [--repeats K] [--quick] [--plot FILE]``
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import sys
import tempfile
from collections.abc import Callable
from pathlib import Path
from typing import Any

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from etswarm.bus.session import free_tcp_endpoint  # noqa: E402

sys.path.insert(0, str(ROOT / "bench"))
from trees import cli, code_for  # noqa: E402

SIMULATE = """
import hashlib, json, sys, time, gc
from etswarm.coordinator.simulate import simulate
from etswarm.topology import load_topology
from etswarm.topology.initial import initial_states
t = load_topology("random-1000-1", {"horizon": 0.3})
x0 = initial_states(t, 0)
best = float("inf")
for _ in range(int(sys.argv[1])):
    gc.collect()
    t0 = time.perf_counter()
    r = simulate(t, x0)
    best = min(best, time.perf_counter() - t0)
floats = [(rep.trigger_times, rep.final_state, rep.psi) for rep in r.reports]
print(json.dumps({"events": len(r.broadcasts), "seconds": best,
                  "hash": hashlib.sha256(repr(floats).encode()).hexdigest()}))
"""


def _python(tree: Path, code: str, *args: str, pure: bool = False) -> dict[str, Any]:
    env = {k: v for k, v in os.environ.items() if k != "ETSWARM_PURE"}
    if pure:
        env["ETSWARM_PURE"] = "1"
    argv = [sys.executable, "-c", code_for(tree, code), *args]
    out = subprocess.run(argv, cwd=tree, env=env, capture_output=True, text=True, timeout=1800, check=True)
    result: dict[str, Any] = json.loads(out.stdout)
    return result


PINGPONG = """
import json, sys
sys.path.insert(0, "bench")
from pingpong import ping
print(json.dumps(ping(int(sys.argv[1]))))
"""


def pingpong_figures(trees: dict[str, Path], count: int, repeats: int) -> dict[str, dict[str, float]]:
    """The zenoh ping-pong of each tree: medians of the round trip and its CPU (both processes)."""
    runs: dict[str, list[dict[str, Any]]] = {name: [] for name in trees}
    for _ in range(repeats):
        for name, tree in trees.items():
            runs[name].append(_python(tree, PINGPONG, str(count)))
    out = {}
    for name, rs in runs.items():
        out[name] = {"rtt_us": _median_of(rs, lambda r: r["rtt_median_s"] * 1e6)}
        cpu = ""
        if "ponger_cpu_per_rt_s" in rs[0]:  # an old tree's ping-pong may time the round trip only
            both = lambda r: (r["pinger_cpu_per_rt_s"] + r["ponger_cpu_per_rt_s"]) * 1e6  # noqa: E731
            out[name]["cpu_us"] = _median_of(rs, both)
            cpu = f", CPU per round trip (two messages, both processes) {out[name]['cpu_us']:.0f} us"
        print(f"  zenoh ping-pong floor, {name}: round trip {out[name]['rtt_us']:.0f} us{cpu}")
    return out


def _run(tree: Path, name: str, *extra: str) -> dict[str, Any]:
    with tempfile.TemporaryDirectory() as tmp:
        argv = [*cli(tree), "run", name, "--x0-seed", "0", "--out", f"{tmp}/o",
                "--listen", free_tcp_endpoint(), "--json", *extra]  # fmt: skip
        out = subprocess.run(argv, cwd=tree, capture_output=True, text=True, timeout=1800)
        if out.returncode != 0:
            raise RuntimeError(f"{tree}: etswarm run {name} failed: {out.stderr.strip()[-500:]}")
        summary: dict[str, Any] = json.loads(out.stdout)
        return summary


def _median_of(runs: list[dict[str, Any]], get: Callable[[dict[str, Any]], float]) -> float:
    return statistics.median(get(r) for r in runs)


def simulate_figures(trees: dict[str, Path], repeats: int) -> dict[str, dict[str, Any]]:
    """Events per second and the hash of the floats, per tree (``now`` also as Python)."""
    out = {"baseline": _python(trees["baseline"], SIMULATE, str(repeats)),
           "now (Python)": _python(trees["now"], SIMULATE, str(repeats), pure=True),
           "now": _python(trees["now"], SIMULATE, str(repeats))}  # fmt: skip
    for name, r in out.items():
        r["events_per_s"] = r["events"] / r["seconds"]
        print(f"  simulate random-1000 (t = 0.3), {name}: {r['events']} events in "
              f"{r['seconds'] * 1e3:.0f} ms = {r['events_per_s']:,.0f} events/s")
    same = len({r["hash"] for r in out.values()}) == 1
    print(f"  the same trigger times, final states and psi bit for bit in all three: {same}")
    return out


VIRTUAL = {
    "swarm CPU per event (ms)": lambda s: s["timing"]["swarm_cpu_per_event_s"] * 1e3,
    "agent handler CPU per message (us)": lambda s: s["timing"]["agent_handler_cpu_mean_s"] * 1e6,
    "wall time per event (ms)": lambda s: s["timing"]["per_event_mean_s"] * 1e3,
    "agent private memory, largest (MiB)": lambda s: max(s["rss_anon_kb"].values()) / 1024,
}


def virtual_figures(trees: dict[str, Path], repeats: int, t_end: str) -> dict[str, dict[str, float]]:
    runs: dict[str, list[dict[str, Any]]] = {name: [] for name in trees}
    for _ in range(repeats):
        for name, tree in trees.items():  # alternating, so drift falls on both
            runs[name].append(_run(tree, "random-50", "--t-end", t_end))
    out = {name: {k: _median_of(rs, get) for k, get in VIRTUAL.items()} for name, rs in runs.items()}
    for k in VIRTUAL:
        print(f"  virtual random-50: {k}: " + ", ".join(f"{n} {v[k]:.2f}" for n, v in out.items()))
    return out


def _realtime(tree: Path, name: str, t_end: str) -> dict[str, Any]:
    return _run(tree, name, "--clock", "realtime", "--t-end", t_end)


def realtime_figures(trees: dict[str, Path], t_end: str, sizes: list[int]) -> dict[str, Any]:
    out: dict[str, Any] = {}
    for name, tree in trees.items():
        s = _realtime(tree, "random-100", t_end)
        out[name] = {"delay_p99": s["delivery_delay_ms"]["p99"], "late_p99": s["lateness_ms"]["p99"],
                     "ok": s["verification"]["ok"]}  # fmt: skip
        print(f"  real time random-100 (t = {t_end}, speed 1), {name}: delivery delay p99 "
              f"{out[name]['delay_p99']:.1f} ms, lateness p99 {out[name]['late_p99']:.2f} ms, "
              f"verified {out[name]['ok']}")
    largest = 0
    for n in sizes:
        s = _realtime(trees["now"], f"random-{n}", t_end)
        late = s["lateness_ms"]["p99"]
        print(f"  real time random-{n}, now: lateness p99 {late:.2f} ms, delivery delay p99 "
              f"{s['delivery_delay_ms']['p99']:.1f} ms")
        if late >= 5.0:
            break
        largest = n
    print(f"  the largest swarm tried that holds lateness p99 below 5 ms: {largest} agents")
    out["largest_under_5ms"] = largest
    return out


TARGETS = (30_000, 1.4, 50, 10)  # issue 17: events/s, ms of CPU per event, us per message, ms p99


def plot(sim: dict[str, Any], virt: dict[str, dict[str, float]], rt: dict[str, Any], path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(1, 4, figsize=(14, 3.4), constrained_layout=True)
    names = list(sim)
    axes[0].bar(names, [sim[n]["events_per_s"] for n in names], color=["0.6", "C1", "C0"])
    axes[0].set_title("simulate random-1000: events/s", fontsize=9)
    for ax, key in zip(axes[1:3], list(VIRTUAL)[:2], strict=True):
        ax.bar(list(virt), [virt[n][key] for n in virt], color=["0.6", "C0"])
        ax.set_title(f"virtual random-50: {key}", fontsize=9)
    labels = [n for n in rt if n in ("baseline", "now")]
    axes[3].bar(labels, [rt[n]["delay_p99"] for n in labels], color=["0.6", "C0"])
    axes[3].set_yscale("log")
    axes[3].set_title("real time random-100: delivery delay p99 (ms)", fontsize=9)
    for ax, target in zip(axes, TARGETS, strict=True):
        ax.axhline(target, color="r", lw=0.8, ls="--", label=f"target {target:g}")
        ax.legend(fontsize=7)
        ax.tick_params(labelsize=8)
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=90)
    plt.close(fig)
    print(f"wrote {path.relative_to(ROOT) if path.is_relative_to(ROOT) else path}")


def main() -> None:
    raw = argparse.RawDescriptionHelpFormatter
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=raw)
    parser.add_argument("--baseline", default="7d60e06", help="the older tree's revision (default 7d60e06)")
    parser.add_argument("--repeats", type=int, default=3, help="virtual-clock runs per tree (default 3)")
    parser.add_argument("--quick", action="store_true", help="one short run of each (a smoke test)")
    parser.add_argument("--plot", type=Path, default=ROOT / "docs" / "figures" / "perf.png")
    args = parser.parse_args()
    with tempfile.TemporaryDirectory(prefix="etswarm-baseline-") as tmp:
        base = Path(tmp) / "tree"
        add = ["git", "-C", str(ROOT), "worktree", "add", "--detach", "-q", str(base), args.baseline]
        subprocess.run(add, check=True)
        try:
            subprocess.run([sys.executable, "-m", "compileall", "-q", str(base)], check=True,
                           stdout=subprocess.DEVNULL)  # fmt: skip
            if (base / "tools" / "native.py").exists():  # the baseline's own kernel, from its sources
                subprocess.run([sys.executable, "tools/native.py"], cwd=base, check=True,
                               stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)  # fmt: skip
            trees = {"baseline": base, "now": ROOT}
            print(f"baseline {args.baseline} against this tree ({ROOT}), side by side")
            pingpong_figures(trees, 100 if args.quick else 500, 1 if args.quick else 3)
            sim = simulate_figures(trees, 2 if args.quick else 5)
            virt = virtual_figures(trees, 1 if args.quick else args.repeats, "0.5" if args.quick else "2.0")
            sizes = [50] if args.quick else [50, 100, 150, 200, 300]
            rt = realtime_figures(trees, "1.0" if args.quick else "3.0", sizes)
            if not args.quick:
                plot(sim, virt, rt, args.plot)
        finally:
            subprocess.run(["git", "-C", str(ROOT), "worktree", "remove", "--force", str(base)], check=False)


if __name__ == "__main__":
    main()
