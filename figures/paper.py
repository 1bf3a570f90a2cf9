"""The paper's figures (Figures 2 to 7), one curve per agent: for up to PAPER_MAX_AGENTS agents.

Drawn from a :class:`etswarm.figures.data.FigureData` only. A crashed agent's curves end at its
crash time with a cross; fault windows are shaded.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np

from etswarm.figures.common import (
    CRASH_STYLE,
    component_note,
    figure,
    legend_extras,
    mark_t_sf,
    shade,
)
from etswarm.figures.data import FigureData

if TYPE_CHECKING:
    from matplotlib.figure import Figure

_COLORS = [f"C{k}" for k in range(10)]  # tab10, the paper figures' colours


def _color(i: int) -> str:
    return _COLORS[i % 10]


def draw_trajectories(data: FigureData) -> Figure:
    """x_ik(t) per component k, every agent a curve (Figures 2 and 5): the gauge average
    ±(1/n) sum_i sigma_i x_i dashed, T_sf, a cross at each survivor's final value."""
    c, n = data.components, data.n
    fig, axes = figure(7, 2.2 * c, c, sharex=True)
    crashed = ~np.isnan(data.crashes)
    for k, ax in enumerate(axes):
        shade(ax, data.windows)
        for i in range(n):
            ax.plot(data.grid, data.states[i, :, k], color=_color(i), lw=1.2, label=f"agent {data.agents[i]}")
            if crashed[i]:
                ax.plot([data.crashes[i]], [data.crash_states[i, k]], color=_color(i), **CRASH_STYLE)
            else:
                ax.plot([data.t_end], [data.states[i, -1, k]], "kx")
        ax.plot(data.grid, data.gauge_average[:, k], "k--", lw=1, label="gauge average")
        ax.plot(data.grid, -data.gauge_average[:, k], "k--", lw=1)
        mark_t_sf(ax, data)
        ax.set_ylabel(f"$x_{{i{k + 1}}}$")
    title = f"{data.name}: entry-wise trajectories ({data.kind}), $T_{{sf}}$ = {data.t_sf:.3f}"
    axes[0].set_title(title + component_note(data))
    handles, _ = axes[0].get_legend_handles_labels()
    axes[0].legend(handles=handles + legend_extras(data), fontsize=7, ncol=min(n, 4) + 1, loc="upper right")
    axes[-1].set_xlabel("t")
    return fig


def draw_inputs(data: FigureData) -> Figure:
    """The event-based inputs u_hat_i, one panel per agent (Figures 3 and 6), ±D dotted."""
    n, c = data.n, data.components
    fig, axes = figure(7, 1.5 * n + 0.8, n, sharex=True)
    for i, ax in enumerate(axes):
        shade(ax, data.windows)
        edges, values = data.inputs[i]
        for k in range(c):
            if len(values):
                ax.stairs(values[:, k], edges, color=_color(k), lw=1, label=f"dim {k + 1}")
                if not np.isnan(data.crashes[i]):
                    ax.plot([edges[-1]], [values[-1, k]], color=_color(k), **CRASH_STYLE)
        ax.axhline(data.saturation, color="0.6", lw=0.6, ls=":")
        ax.axhline(-data.saturation, color="0.6", lw=0.6, ls=":")
        mark_t_sf(ax, data)
        ax.set_ylabel(f"$\\hat u_{{{data.agents[i]}}}$")
    axes[0].set_title(f"{data.name}: event-based inputs $\\hat u_i$ (dotted: ±Δ){component_note(data)}")
    handles, _ = axes[0].get_legend_handles_labels()
    axes[0].legend(handles=handles[:c] + legend_extras(data), fontsize=7, ncol=c + 1, loc="upper right")
    axes[-1].set_xlabel("t")
    return fig


def draw_triggers(data: FigureData) -> Figure:
    """The triggering instants, one row per agent with its broadcast count (Figures 4 and 7)."""
    n = data.n
    fig, axes = figure(7, 0.5 * n + 1.5)
    ax = axes[0]
    shade(ax, data.windows)
    for i, ts in enumerate(data.trigger_times):
        ax.vlines(ts, i + 0.6, i + 1.4, color=_color(i), lw=0.8)
        if not np.isnan(data.crashes[i]):
            ax.plot([data.crashes[i]], [i + 1], color="k", **CRASH_STYLE)
    labels = [f"agent {a} ({len(ts)})" for a, ts in zip(data.agents, data.trigger_times, strict=True)]
    ax.set_yticks(range(1, n + 1), labels)
    ax.set_xlim(0, data.t_end)
    ax.set_xlabel("t")
    ax.set_title(f"{data.name}: triggering instants (broadcast count)")
    extras = legend_extras(data)
    if extras:
        ax.legend(handles=extras, fontsize=7, loc="upper right")
    return fig
