"""Figures like the paper's Figures 2 to 7, drawn from traces (plotting lives apart from numerics).

Each agent's state is piecewise linear and its hat input piecewise constant between the
instants its input changes, so the traces ``(t, x, u_hat)`` give the curves exactly.
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt
import numpy as np

from agents.core import TracePoint
from topology.model import FloatArray, Topology

Trace = Sequence[TracePoint]


def states_on_grid(traces: Sequence[Trace], grid: FloatArray, saturation: float) -> FloatArray:
    """x_i(t) for every agent at the times ``grid``, shape (n, len(grid), d)."""
    out = []
    for trace in traces:
        times = np.array([t for t, _, _ in trace])
        xs = np.array([x for _, x, _ in trace])
        us = np.clip(np.array([u for _, _, u in trace]), -saturation, saturation)
        k = np.clip(np.searchsorted(times, grid, side="right") - 1, 0, len(times) - 1)
        out.append(xs[k] + us[k] * (grid - times[k])[:, None])
    return np.array(out)


def draw_figures(
    topology: Topology,
    traces: Sequence[Trace],
    trigger_times: dict[str, list[float]],
    t_end: float,
    t_sf: float,
    out_dir: Path,
) -> list[Path]:
    """Write trajectories.png, inputs.png and triggers.png into ``out_dir``; return the paths."""
    out_dir.mkdir(parents=True, exist_ok=True)
    p = topology.protocol
    grid = np.unique(np.concatenate([[t for t, _, _ in tr] for tr in traces] + [np.linspace(0, t_end, 600)]))
    grid = grid[grid <= t_end]
    xs = states_on_grid(traces, grid, p.saturation)
    avg = (topology.sigma[:, None, None] * xs).mean(axis=0)
    d, n = topology.dimension, topology.n
    colors = plt.get_cmap("tab10")
    kind = "leader-follower" if topology.leader_follower else "leaderless"
    paths = []

    fig, axes = plt.subplots(d, 1, figsize=(7, 2.2 * d), sharex=True, squeeze=False)
    for k in range(d):
        ax = axes[k, 0]
        for i in range(n):
            ax.plot(grid, xs[i, :, k], color=colors(i % 10), lw=1.2, label=f"agent {topology.agents[i]}")
            ax.plot([t_end], [xs[i, -1, k]], "kx")
        ax.plot(grid, avg[:, k], "k--", lw=1, label="gauge average")
        ax.plot(grid, -avg[:, k], "k--", lw=1)
        if t_sf > 0:
            ax.axvline(t_sf, color="k", lw=1)
        ax.set_ylabel(f"$x_{{i{k + 1}}}$")
    axes[0, 0].set_title(f"{topology.name}: entry-wise trajectories ({kind}), $T_{{sf}}$ = {t_sf:.3f}")
    axes[0, 0].legend(fontsize=7, ncol=min(n, 4) + 1, loc="upper right")
    axes[-1, 0].set_xlabel("t")
    fig.tight_layout()
    paths.append(out_dir / "trajectories.png")
    fig.savefig(paths[-1], dpi=110)
    plt.close(fig)

    fig, axes = plt.subplots(n, 1, figsize=(7, 1.5 * n + 0.8), sharex=True, squeeze=False)
    for i, trace in enumerate(traces):
        times = np.array([t for t, _, _ in trace] + [t_end])
        us = np.array([u for _, _, u in trace])
        ax = axes[i, 0]
        for k in range(d):
            ax.stairs(us[:, k], times, color=colors(k), lw=1, label=f"dim {k + 1}")
        ax.axhline(p.saturation, color="0.6", lw=0.6, ls=":")
        ax.axhline(-p.saturation, color="0.6", lw=0.6, ls=":")
        if t_sf > 0:
            ax.axvline(t_sf, color="k", lw=1)
        ax.set_ylabel(f"$\\hat u_{{{topology.agents[i]}}}$")
    axes[0, 0].set_title(f"{topology.name}: event-based inputs $\\hat u_i$ (dotted: ±Δ)")
    axes[0, 0].legend(fontsize=7, ncol=d, loc="upper right")
    axes[-1, 0].set_xlabel("t")
    fig.tight_layout()
    paths.append(out_dir / "inputs.png")
    fig.savefig(paths[-1], dpi=110)
    plt.close(fig)

    fig, ax = plt.subplots(figsize=(7, 0.5 * n + 1.5))
    for i, agent in enumerate(topology.agents):
        ts = trigger_times[agent]
        ax.vlines(ts, i + 0.6, i + 1.4, color=colors(i % 10), lw=0.8)
    ax.set_yticks(range(1, n + 1), [f"agent {a} ({len(trigger_times[a])})" for a in topology.agents])
    ax.set_xlim(0, t_end)
    ax.set_xlabel("t")
    ax.set_title(f"{topology.name}: triggering instants (broadcast count)")
    fig.tight_layout()
    paths.append(out_dir / "triggers.png")
    fig.savefig(paths[-1], dpi=110)
    plt.close(fig)
    return paths


def draw_timing(lateness_ms: Sequence[float], delivery_ms: Sequence[float], out: Path) -> None:
    """timing.png: histograms of the real-time clock's lateness (wall fired - wall planned, per
    broadcast) and delivery delay (sim time applied - stamp, per applied copy), log counts."""
    fig, axes = plt.subplots(1, 2, figsize=(10, 3.6), constrained_layout=True)
    for ax, values, title in (
        (axes[0], lateness_ms, "lateness per broadcast (ms of wall time)"),
        (axes[1], delivery_ms, "delivery delay per applied copy (ms of sim time)"),
    ):
        v = np.asarray(values, dtype=np.float64)
        if v.size:
            ax.hist(v, bins=60, color="tab:blue", log=True)
            p50, p99 = np.percentile(v, [50, 99])
            for q, name in ((p50, "p50"), (p99, "p99")):
                ax.axvline(q, color="k", ls="--", lw=1)
                ax.text(q, ax.get_ylim()[1] * 0.5, f" {name} {q:.2f}", fontsize=8)
        ax.set_title(title, fontsize=10)
        ax.set_xlabel("ms")
        ax.set_ylabel("count")
    fig.savefig(out / "timing.png", dpi=90)
    plt.close(fig)
