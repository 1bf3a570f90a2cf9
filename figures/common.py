"""What every figure shares: the pixel budget, the fault windows' shading, T_sf, crash marks.

Every figure uses matplotlib's constrained layout (never ``tight_layout``, which warns when it
cannot fit) and is saved through :func:`save`, which keeps it under ``MAX_PIXELS``.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from pathlib import Path
from typing import TypedDict

import numpy as np
from matplotlib.artist import Artist
from matplotlib.axes import Axes
from matplotlib.axis import Axis
from matplotlib.figure import Figure
from matplotlib.lines import Line2D
from matplotlib.patches import Patch
from matplotlib.ticker import FuncFormatter, LogLocator, NullFormatter
from numpy.typing import ArrayLike, NDArray

from etswarm.figures.data import FaultWindow, FigureData

MAX_PIXELS = 4_000_000  # every image, at any n and any d
DPI = 110

WINDOW_STYLE = {
    "partition": ("tab:red", "partition window"),
    "lossy": ("tab:orange", "lossy link window"),
    "pause": ("tab:blue", "pause window"),
}
class CrashStyle(TypedDict):
    """How a crash is marked: a cross (matplotlib's ``marker``, ``ms``, ``mew``, ``ls``, ``zorder``)."""

    marker: str
    ms: float
    mew: float
    ls: str
    zorder: float


CRASH_STYLE: CrashStyle = {"marker": "x", "ms": 8, "mew": 2, "ls": "none", "zorder": 5}


def figure(
    width: float, height: float, rows: int = 1, cols: int = 1, sharex: bool = False,
    height_ratios: Sequence[float] | None = None,
) -> tuple[Figure, NDArray[np.object_]]:
    """A figure of rows x cols panels in constrained layout, and its axes as a flat array.

    A plain :class:`matplotlib.figure.Figure`, not one of pyplot's: nothing global is touched (no
    backend chosen, no figure kept open), so a notebook shows it and a long process frees it."""
    fig = Figure(figsize=(width, height), layout="constrained", dpi=DPI)
    axes = fig.subplots(rows, cols, squeeze=False, sharex=sharex, height_ratios=height_ratios)
    return fig, axes.ravel()


def save(fig: Figure, path: Path, dpi: float = DPI) -> Path:
    """Write ``fig`` to ``path`` as PNG, at a resolution that keeps it under MAX_PIXELS."""
    w, h = fig.get_size_inches()
    pixels = w * h * dpi * dpi
    if pixels > MAX_PIXELS * 0.98:
        dpi *= math.sqrt(MAX_PIXELS * 0.98 / pixels)
    fig.savefig(path, dpi=dpi)
    return path


def shade(ax: Axes, windows: Sequence[FaultWindow], over: bool = False) -> None:
    """The fault windows as bands over the whole height of ``ax`` (one artist per kind);
    ``over``: hatched outlines above what is drawn (over an image), else tinted behind it."""
    for kind, (color, _) in WINDOW_STYLE.items():
        spans = [(w.start, w.end - w.start) for w in windows if w.kind == kind]
        if not spans:
            continue
        where = ax.get_xaxis_transform()
        if over:
            ax.broken_barh(spans, (0, 1), transform=where, edgecolor=color, lw=0.8, facecolor="none",
                           hatch="//", zorder=3)  # fmt: skip
        else:
            ax.broken_barh(spans, (0, 1), transform=where, edgecolor=color, lw=0.8, facecolor=color,
                           alpha=0.13, zorder=0)  # fmt: skip


def mark_t_sf(ax: Axes, data: FigureData) -> None:
    """T_sf as the paper draws it: a black vertical line (none when nothing ever saturated)."""
    if data.t_sf > 0:
        ax.axvline(data.t_sf, color="k", lw=1)


def legend_extras(data: FigureData, over: bool = False) -> list[Artist]:
    """Legend handles for what is drawn besides the curves: crashes and each kind of window
    (``over``: as :func:`shade` draws them over an image)."""
    handles: list[Artist] = []
    if not np.isnan(data.crashes).all():
        handles.append(Line2D([], [], color="k", label="crash", **CRASH_STYLE))
    for kind in dict.fromkeys(w.kind for w in data.windows):
        color, label = WINDOW_STYLE[kind]
        look = {"facecolor": "none", "hatch": "//"} if over else {"facecolor": color, "alpha": 0.3}
        handles.append(Patch(edgecolor=color, label=label, **look))
    return handles


def component_note(data: FigureData) -> str:
    """`` (components 1 to c of d)`` when not every component is drawn, else nothing."""
    c, d = data.components, data.dimension
    return f" (components 1 to {c} of {d})" if c < d else ""


def log_axis(axis: Axis, values: ArrayLike) -> None:
    """A log scale on ``axis`` (``ax.xaxis`` or ``ax.yaxis``) with labels that never overlap:
    1, 2 and 5 per decade over at most two decades of ``values``, the decades beyond."""
    positive = np.asarray(values, dtype=np.float64)
    positive = positive[np.isfinite(positive) & (positive > 0)]
    (axis.axes.set_xscale if axis is axis.axes.xaxis else axis.axes.set_yscale)("log")
    if positive.size and np.log10(positive.max() / positive.min()) <= 2:
        axis.set_major_locator(LogLocator(subs=(1.0, 2.0, 5.0)))
    axis.set_major_formatter(FuncFormatter(lambda v, _: f"{v:g}"))
    axis.set_minor_formatter(NullFormatter())
