"""The figures of a run (the paper's Figures 2 to 7 and their large-swarm views), drawn from data.

Numerics and drawing live apart, as in python-control: :func:`etswarm.figures.data.figure_data`
builds a :class:`~etswarm.figures.data.FigureData` from a run's traces, and the functions here
only draw it. Up to PAPER_MAX_AGENTS agents the figures are the paper's, one curve per agent
(:mod:`etswarm.figures.paper`); beyond, views that stay readable at 1000 agents
(:mod:`etswarm.figures.swarm`). Either way the files are trajectories.png, inputs.png and
triggers.png, each under 4 million pixels.
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from etswarm.figures import paper, swarm
from etswarm.figures.common import figure, save
from etswarm.figures.data import FigureData

if TYPE_CHECKING:
    from matplotlib.figure import Figure

FIGURES = ("trajectories.png", "inputs.png", "triggers.png")


def trajectories(data: FigureData) -> Figure:
    """x_i(t) per agent (paper view), or sigma_i x_i bands and the consensus error."""
    return paper.draw_trajectories(data) if data.paper_view else swarm.draw_trajectories(data)


def inputs(data: FigureData) -> Figure:
    """u_hat_i(t) per agent (paper view), or sigma_i u_hat_i bands and the saturated share."""
    return paper.draw_inputs(data) if data.paper_view else swarm.draw_inputs(data)


def triggers(data: FigureData) -> Figure:
    """The triggering instants per agent (paper view), or the rate heat map and the inter-event
    time histogram."""
    return paper.draw_triggers(data) if data.paper_view else swarm.draw_triggers(data)


def figures(data: FigureData) -> list[Figure]:
    """The three figures of a run (trajectories, inputs, triggers), not saved."""
    return [trajectories(data), inputs(data), triggers(data)]


def draw_trajectories(data: FigureData, path: Path) -> Path:
    """trajectories.png (:func:`trajectories`)."""
    return save(trajectories(data), path)


def draw_inputs(data: FigureData, path: Path) -> Path:
    """inputs.png (:func:`inputs`)."""
    return save(inputs(data), path)


def draw_triggers(data: FigureData, path: Path) -> Path:
    """triggers.png (:func:`triggers`)."""
    return save(triggers(data), path)


def draw_figures(data: FigureData, out_dir: Path) -> list[Path]:
    """Write trajectories.png, inputs.png and triggers.png into ``out_dir``; return the paths."""
    out_dir.mkdir(parents=True, exist_ok=True)
    return [draw(data, out_dir / name) for draw, name in
            zip((draw_trajectories, draw_inputs, draw_triggers), FIGURES, strict=True)]  # fmt: skip


def draw_timing(lateness_ms: Sequence[float], delivery_ms: Sequence[float], out: Path) -> Path:
    """timing.png: histograms of the real-time clock's lateness (wall fired - wall planned, per
    broadcast) and delivery delay (sim time applied - stamp, per applied copy), log counts."""
    fig, axes = figure(10, 3.6, 1, 2)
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
    return save(fig, out / "timing.png", dpi=90)
