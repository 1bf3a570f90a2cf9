"""The figures of a large swarm (more than PAPER_MAX_AGENTS agents), readable at 1000 agents.

Drawn from a :class:`etswarm.figures.data.FigureData` only, each in a fixed size whatever n:

- trajectories.png: the gauge-transformed states sigma_i x_i as quantile bands (5-95%, 25-75%,
  the median) with a few named agents, and the consensus error on a log axis;
- inputs.png: sigma_i u_hat_i as quantile bands, and the share of agents whose input saturates;
- triggers.png: the broadcast rate as a heat map (agents sorted by broadcasts, busiest on top)
  and the histogram of the inter-event times on a log axis.

Crashed agents are crosses at their crash time (named agents' curves end there); fault windows
are shaded.
"""

from __future__ import annotations

import math
from typing import TYPE_CHECKING

import matplotlib
import numpy as np
from matplotlib.colors import LogNorm
from matplotlib.patheffects import withStroke
from matplotlib.ticker import FuncFormatter, NullFormatter

from etswarm.figures.common import (
    CRASH_STYLE,
    CrashStyle,
    component_note,
    figure,
    legend_extras,
    log_axis,
    mark_t_sf,
    shade,
)
from etswarm.figures.data import FigureData

if TYPE_CHECKING:
    from matplotlib.axes import Axes
    from matplotlib.figure import Figure

    from etswarm.topology.model import FloatArray

_BAND = "tab:blue"
_NAMED = ["tab:orange", "tab:green", "tab:red", "tab:purple"]
_SMALL_CROSS: CrashStyle = {**CRASH_STYLE, "ms": 5, "mew": 1.2}


def _bands(ax: Axes, grid: FloatArray, q: FloatArray, label: str) -> None:
    """Quantile bands q (5, m): 5-95% light, 25-75% darker, the median a line."""
    ax.fill_between(grid, q[0], q[4], color=_BAND, alpha=0.18, lw=0, label=f"{label} 5-95%")
    ax.fill_between(grid, q[1], q[3], color=_BAND, alpha=0.4, lw=0, label="25-75%")
    ax.plot(grid, q[2], color=_BAND, lw=1.2, label="median")


def _legend(fig: Figure, ax: Axes, data: FigureData) -> None:
    """The bands', named agents' and faults' legend, below the panels (never over them)."""
    handles, _ = ax.get_legend_handles_labels()
    fig.legend(handles=handles + legend_extras(data), fontsize=8, ncol=4, loc="outside lower center",
               frameon=False)  # fmt: skip


def draw_trajectories(data: FigureData) -> Figure:
    """sigma_i x_ik(t) as bands over the alive agents, named agents, crashes; below, the
    consensus error (docs/design.md, Reported quantities) on a log axis."""
    c = data.components
    fig, axes = figure(8, 1.9 * c + 2.4, c + 1, sharex=True)
    crashed = np.flatnonzero(~np.isnan(data.crashes))
    for k in range(c):
        ax = axes[k]
        shade(ax, data.windows)
        _bands(ax, data.grid, data.gauged_bands[:, :, k], "agents")
        for (i, why), color in zip(data.named, _NAMED, strict=False):
            ax.plot(data.grid, data.sigma[i] * data.states[i, :, k], color=color, lw=0.9,
                    label=f"agent {data.agents[i]} ({why})")  # fmt: skip
        if crashed.size:
            ax.plot(data.crashes[crashed], data.sigma[crashed] * data.crash_states[crashed, k], color="k",
                    **_SMALL_CROSS)  # fmt: skip
        mark_t_sf(ax, data)
        ax.set_ylabel(f"$\\sigma_i x_{{i{k + 1}}}$")
    fig.suptitle(
        f"{data.name}: gauge-transformed states of {data.n} agents ({data.kind}), "
        f"$T_{{sf}}$ = {data.t_sf:.3f}{component_note(data)}",
        fontsize=11,
    )
    _legend(fig, axes[0], data)
    ax = axes[-1]
    shade(ax, data.windows)
    err = np.where(data.disagreement > 0, data.disagreement, np.nan)
    ax.plot(data.grid, err, color="k", lw=1.1)
    log_axis(ax.yaxis, err)
    mark_t_sf(ax, data)
    ax.set_ylabel("consensus error")
    ax.set_xlabel("t")
    ax.set_xlim(0, data.t_end)
    return fig


def draw_inputs(data: FigureData) -> Figure:
    """sigma_i u_hat_ik(t) as bands (dotted: ±D), and the share of alive agents saturated."""
    c = data.components
    fig, axes = figure(8, 1.7 * c + 2.2, c + 1, sharex=True)
    crashed = np.flatnonzero(~np.isnan(data.crashes))
    for k in range(c):
        ax = axes[k]
        shade(ax, data.windows)
        _bands(ax, data.grid, data.input_bands[:, :, k], "agents")
        if crashed.size:  # sigma_i u_hat_i as it was at the crash
            last = np.array([data.inputs[i][1][-1, k] if len(data.inputs[i][1]) else np.nan for i in crashed])
            ax.plot(data.crashes[crashed], data.sigma[crashed] * last, color="k", **_SMALL_CROSS)
        ax.axhline(data.saturation, color="0.4", lw=0.7, ls=":")
        ax.axhline(-data.saturation, color="0.4", lw=0.7, ls=":")
        mark_t_sf(ax, data)
        ax.set_ylabel(f"$\\sigma_i \\hat u_{{i{k + 1}}}$")
    fig.suptitle(f"{data.name}: event-based inputs of {data.n} agents (dotted: ±Δ){component_note(data)}",
                 fontsize=11)  # fmt: skip
    _legend(fig, axes[0], data)
    ax = axes[-1]
    shade(ax, data.windows)
    ax.fill_between(data.grid, 0, data.saturated_fraction, color="0.5", step="post", lw=0)
    mark_t_sf(ax, data)
    ax.set_ylim(0, 1)
    ax.set_ylabel("saturated\n(share of agents)")
    ax.set_xlabel("t")
    ax.set_xlim(0, data.t_end)
    return fig


def draw_triggers(data: FigureData) -> Figure:
    """The broadcast rate per agent (heat map, log colours) and the inter-event time histogram."""
    fig, (ax, hist) = figure(8, 7.2, 2, height_ratios=[3, 1.4])
    rows = data.rates.shape[0]
    positive = data.rates[data.rates > 0]
    lo = float(positive.min()) if positive.size else 1.0
    hi = max(float(positive.max()) if positive.size else 1.0, lo * 2)
    cmap = matplotlib.colormaps["viridis"].with_extremes(bad="white")  # white: no broadcast
    image = ax.imshow(
        np.ma.masked_less_equal(data.rates, 0.0), aspect="auto", interpolation="nearest", cmap=cmap,
        norm=LogNorm(vmin=lo, vmax=hi), extent=(0.0, data.t_end, rows, 0.0),
    )  # fmt: skip
    bar = fig.colorbar(image, ax=ax, label="broadcasts per agent per s", pad=0.01)
    decades = [10.0**e for e in range(math.ceil(math.log10(lo)), math.floor(math.log10(hi)) + 1)]
    bar.set_ticks([lo, *(v for v in decades if 1.5 * lo <= v <= hi / 1.5), hi])
    bar.ax.yaxis.set_major_formatter(FuncFormatter(lambda v, _: f"{v:.3g}"))
    bar.ax.yaxis.set_minor_formatter(NullFormatter())
    crashed = np.flatnonzero(~np.isnan(data.crashes))
    if crashed.size:
        row_of = np.empty(data.n, dtype=np.intp)
        row_of[data.rank] = np.arange(data.n) // data.per_row
        ax.plot(data.crashes[crashed], row_of[crashed] + 0.5, color="k", **_SMALL_CROSS,
                path_effects=[withStroke(linewidth=3, foreground="w")])  # fmt: skip
    shade(ax, data.windows, over=True)
    if data.t_sf > 0:
        ax.axvline(data.t_sf, color="w", lw=1)
    per = "one agent" if data.per_row == 1 else f"{data.per_row} agents"
    ax.set_ylabel(f"agents by broadcasts, busiest on top\n({per} per row)")
    ax.set_xlabel("t")
    total = sum(len(ts) for ts in data.trigger_times)
    ax.set_title(f"{data.name}: broadcast rate of {data.n} agents ({total} broadcasts)", fontsize=10)
    extras = legend_extras(data, over=True)  # in the histogram's corner, where it hides no agent
    if extras:
        hist.legend(handles=extras, fontsize=7, loc="upper right")
    if data.interval_counts.size:
        hist.stairs(data.interval_counts, data.interval_edges, fill=True, color=_BAND, alpha=0.8)
        log_axis(hist.xaxis, data.interval_edges)
        hist.set_title(f"inter-event times of every agent (shortest {data.shortest:.3g} s)", fontsize=9)
    else:
        hist.set_title("inter-event times: no agent broadcast twice", fontsize=9)
    hist.set_xlabel("inter-event time (s)")
    hist.set_ylabel("count")
    return fig
