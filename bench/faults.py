"""The fault study (issue 7): what dropped and delayed broadcasts, a partition and keepalives do
to the paper's protocol. Exact clock; two grid points confirmed on the virtual clock.

For paper-g1 and a 20-agent random network (to t = 6), five seeds each (seed k: x0 seed k and
fault seed k): drop probability against constant delay, and one agent cut off for 1 s; then
the same with keepalives (--max-silence 0.5 and 0.1). Prints markdown tables (mean over the
seeds) and writes heat maps to docs/figures/faults-<network>.png. Run with `make bench` or
`.venv/bin/python bench/faults.py [--quick] [--no-virtual]`.
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path
from typing import Any

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from etswarm.coordinator.simulate import simulate  # noqa: E402
from etswarm.coordinator.summary import build_summary  # noqa: E402
from etswarm.faults.parse import build_plan  # noqa: E402
from etswarm.faults.plan import FaultPlan  # noqa: E402
from etswarm.topology import Topology, load_topology  # noqa: E402
from etswarm.topology.initial import initial_states  # noqa: E402
from tests.procs import CliFailed, run_json  # noqa: E402

DROPS = (0.0, 0.1, 0.3, 0.5, 0.8)
DELAYS = (0.0, 0.01, 0.05, 0.1)
SILENCES: tuple[float | None, ...] = (None, 0.5, 0.1)
NETWORKS = ("paper-g1", "random-20")
T_END = 6.0
METRICS = ("consensus_error", "total_broadcasts", "gauge_drift", "t_sf")


PARTITIONS = ((1.0, 2.0), (3.0, 4.0))  # during the saturated phase, and after T_sf


def plan_for(
    t: Topology, drop: float, delay: float, seed: int, partition: tuple[float, float] | None = None
) -> FaultPlan:
    """The grid point's plan; ``partition``: agent 1 cut off both ways during [from, until)."""
    doc = None
    if partition is not None:
        cut = {"drop": 1.0, "window": list(partition)}
        doc = {"links": [{"from": t.agents[0], "to": "*", **cut}, {"from": "*", "to": t.agents[0], **cut}]}
    return build_plan(
        doc, drop=drop or None, delay=delay or None, seed=seed, agents=t.agents, horizon=t.horizon,
        clock="exact", label="study",
    )  # fmt: skip


def run_point(t: Topology, plan: FaultPlan, seed: int, silence: float | None) -> dict[str, Any]:
    r = simulate(
        t, initial_states(t, seed), faults=plan if plan.active else None, crashes=plan.crashes,
        max_silence=silence,
    )  # fmt: skip
    return build_summary(t, "exact", r.t_end, r.reports, links=r.links)


def study(name: str, seeds: int) -> dict[str, Any]:
    """Mean of each metric over the seeds, per keepalive, drop and delay (and the partition)."""
    t = load_topology(name, {"horizon": T_END})
    grid: dict[str, Any] = {}
    for silence in SILENCES:
        cells = np.zeros((len(METRICS), len(DROPS), len(DELAYS)))
        keepalives = np.zeros((len(DROPS), len(DELAYS)))
        for a, drop in enumerate(DROPS):
            for b, delay in enumerate(DELAYS):
                runs = [run_point(t, plan_for(t, drop, delay, k), k, silence) for k in range(seeds)]
                for m, metric in enumerate(METRICS):
                    cells[m, a, b] = np.mean([s[metric] for s in runs])
                keepalives[a, b] = np.mean([sum(s["keepalives"].values()) for s in runs])
        partitions = {}
        for window in PARTITIONS:
            runs = [run_point(t, plan_for(t, 0.0, 0.0, k, window), k, silence) for k in range(seeds)]
            partitions[window] = {m: float(np.mean([s[m] for s in runs])) for m in METRICS}
        grid[str(silence)] = {"cells": cells, "keepalives": keepalives, "partitions": partitions}
    return grid


def print_tables(name: str, grid: dict[str, Any]) -> None:
    for silence in SILENCES:
        g = grid[str(silence)]
        label = "no keepalive" if silence is None else f"--max-silence {silence}"
        print(f"\n{name}, {label}: consensus error at t = {T_END:g} / broadcasts (mean of seeds)")
        print("| drop \\ delay | " + " | ".join(f"{d:g} s" for d in DELAYS) + " |")
        print("|---" * (len(DELAYS) + 1) + "|")
        for a, drop in enumerate(DROPS):
            row = [f"{g['cells'][0, a, b]:.1e} / {g['cells'][1, a, b]:.0f}" for b in range(len(DELAYS))]
            print(f"| {drop:g} | " + " | ".join(row) + " |")
        for (a, b), p in g["partitions"].items():
            print(
                f"agent 1 cut off during [{a:g}, {b:g}): consensus error {p['consensus_error']:.1e}, "
                f"{p['total_broadcasts']:.0f} broadcasts, gauge drift {p['gauge_drift']:.1e}, "
                f"T_sf {p['t_sf']:.2f}"
            )
        drift = g["cells"][2]
        most = g["keepalives"].max()
        print(f"gauge drift: {drift.min():.1e} to {drift.max():.1e}; keepalives up to {most:.0f}")


def plot(name: str, grid: dict[str, Any], out: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    shown = (
        ("consensus_error", "consensus error at t = 6 (log10)", True),
        ("total_broadcasts", "broadcasts", False),
        ("gauge_drift", "gauge drift (log10)", True),
    )
    fig, axes = plt.subplots(len(SILENCES), len(shown), figsize=(12, 9.5), constrained_layout=True)
    for r, silence in enumerate(SILENCES):
        cells = grid[str(silence)]["cells"]
        for c, (metric, title, log) in enumerate(shown):
            ax = axes[r, c]
            values = cells[METRICS.index(metric)]
            data = np.log10(np.maximum(values, 1e-18)) if log else values
            im = ax.imshow(data, origin="lower", aspect="auto", cmap="viridis")
            for a in range(len(DROPS)):
                for b in range(len(DELAYS)):
                    text = f"{values[a, b]:.0e}" if log else f"{values[a, b]:.0f}"
                    light = im.norm(data[a, b]) > 0.6  # dark text on the light end of viridis
                    ax.text(b, a, text, ha="center", va="center", color="k" if light else "w", fontsize=8)
            ax.set_xticks(range(len(DELAYS)), [f"{d:g}" for d in DELAYS])
            ax.set_yticks(range(len(DROPS)), [f"{p:g}" for p in DROPS])
            ax.set_xlabel("constant delay (s)")
            ax.set_ylabel("drop probability")
            keep = "no keepalive" if silence is None else f"keepalive every {silence:g} s"
            ax.set_title(f"{title}\n{keep}", fontsize=10)
            fig.colorbar(im, ax=ax, shrink=0.8)
    fig.suptitle(f"{name}: faults on the exact clock (mean of 5 seeds)")
    out.mkdir(parents=True, exist_ok=True)
    fig.savefig(out / f"faults-{name}.png", dpi=80)
    plt.close(fig)


def confirm_virtual(name: str, drop: float, delay: float, seed: int) -> None:
    """One grid point as OS processes over zenoh: the same trigger times as simulate, bit for bit."""
    t = load_topology(name, {"horizon": T_END})
    exact = run_point(t, plan_for(t, drop, delay, seed), seed, None)
    argv = ["run", name, "--t-end", str(T_END), "--x0-seed", str(seed), "--drop", str(drop),
            "--delay", str(delay), "--fault-seed", str(seed), "--json",
            "--out", f"/tmp/etswarm-study-{name}-{drop}-{delay}"]  # fmt: skip
    t0 = time.perf_counter()
    try:
        virtual = run_json(argv, timeout=600, cwd=ROOT)
    except CliFailed as exc:
        print(f"virtual {name} drop {drop} delay {delay}: FAILED: {exc.stderr.strip()}")
        return
    same = all(virtual[k] == exact[k] for k in ("trigger_times", "final_state", "links"))
    print(
        f"virtual {name} drop {drop} delay {delay} seed {seed}: {virtual['total_broadcasts']} broadcasts, "
        f"{'identical to' if same else 'DIFFERENT from'} simulate "
        f"(trigger times, final states, links); recorder verified {virtual['verification']['ok']} "
        f"({time.perf_counter() - t0:.1f} s)"
    )


def main() -> None:
    parser = argparse.ArgumentParser()
    parser.add_argument("--quick", action="store_true", help="one seed, paper-g1 only")
    parser.add_argument("--no-virtual", action="store_true", help="skip the virtual-clock confirmation")
    parser.add_argument("--out", type=Path, default=ROOT / "docs" / "figures")
    args = parser.parse_args()
    seeds = 1 if args.quick else 5
    for name in NETWORKS[:1] if args.quick else NETWORKS:
        t0 = time.perf_counter()
        grid = study(name, seeds)
        print_tables(name, grid)
        plot(name, grid, args.out)
        print(f"({name}: {time.perf_counter() - t0:.1f} s; figure {args.out}/faults-{name}.png)")
    if not args.no_virtual:
        confirm_virtual("paper-g1", 0.3, 0.05, 1)
        confirm_virtual("random-20", 0.5, 0.01, 2)


if __name__ == "__main__":
    main()
