"""Benchmark of the figures: render time and pixel size of each at n = 10, 100 and 1000.

For each size, one exact-clock run (random-N, short horizon) with its traces, then the figures'
data (etswarm.figures.data) and each figure drawn from it, best of ``--repeats`` (this machine is
shared: the slower rounds measure the neighbours). timing.png, which only real-time runs have, is
drawn from synthetic samples, one per broadcast, so that "all figures" is all four. Targets:
every image under 4 million pixels, all figures of n = 1000 (data included) under 10 s. Prints
its figures and exits 1 if a target is missed; `.venv/bin/python bench/figures.py`.
"""

from __future__ import annotations

import argparse
import struct
import sys
import tempfile
import time
from collections.abc import Callable
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

import numpy as np

from etswarm.coordinator.simulate import simulate
from etswarm.coordinator.summary import build_summary
from etswarm.figures import plots
from etswarm.figures.common import MAX_PIXELS
from etswarm.figures.data import FigureData, figure_data
from etswarm.topology import load_topology
from etswarm.topology.initial import initial_states

SIZES = ((10, 2.0), (100, 2.0), (1000, 1.0))
TOTAL_TARGET_S = 10.0  # all figures at n = 1000, data included


def png_size(path: Path) -> tuple[int, int]:
    """(width, height) from the PNG header."""
    w, h = struct.unpack(">II", path.read_bytes()[16:24])
    return int(w), int(h)


def best(repeats: int, step: Callable[[], object]) -> float:
    """The shortest of ``repeats`` timings of ``step``, in seconds."""
    times = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        step()
        times.append(time.perf_counter() - t0)
    return min(times)


def measure(
    n: int, t_end: float, out: Path, repeats: int
) -> tuple[list[tuple[str, float, int, int, int]], float]:
    """Rows (figure, seconds, width, height, bytes) for random-n to ``t_end``, and the total."""
    topology = load_topology(f"random-{n}", {"horizon": t_end})
    result = simulate(topology, initial_states(topology, 0), trace=True)
    summary = build_summary(topology, "exact", result.t_end, result.reports)
    made: list[FigureData] = []

    def build() -> None:
        made[:] = [
            figure_data(topology, result.traces, summary["trigger_times"], result.t_end, summary["t_sf"])
        ]

    rows = [("data", best(repeats, build), 0, 0, 0)]
    data = made[0]
    rng = np.random.default_rng(0)
    samples = rng.exponential(0.2, summary["total_broadcasts"]).tolist()
    draws: list[tuple[str, Callable[[], object]]] = [
        ("trajectories.png", lambda: plots.draw_trajectories(data, out / "trajectories.png")),
        ("inputs.png", lambda: plots.draw_inputs(data, out / "inputs.png")),
        ("triggers.png", lambda: plots.draw_triggers(data, out / "triggers.png")),
        ("timing.png", lambda: plots.draw_timing(samples, samples, out)),
    ]
    for name, draw in draws:
        seconds = best(repeats, draw)
        w, h = png_size(out / name)
        rows.append((name, seconds, w, h, (out / name).stat().st_size))
    return rows, sum(r[1] for r in rows)


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--repeats", type=int, default=3, help="best of this many (default 3)")
    args = parser.parse_args()
    missed = []
    t0 = time.perf_counter()
    plots.draw_timing([1.0], [1.0], Path(tempfile.mkdtemp()))  # matplotlib's first figure, apart
    print(f"first figure in this process (matplotlib warm-up): {time.perf_counter() - t0:.2f} s")
    for n, t_end in SIZES:
        with tempfile.TemporaryDirectory() as tmp:
            rows, total = measure(n, t_end, Path(tmp), args.repeats)
        view = "paper view" if n <= 10 else "large-swarm view"
        print(f"random-{n} to t = {t_end:g} ({view}), best of {args.repeats}:")
        for name, seconds, w, h, size in rows:
            pixels = f"{w} x {h} = {w * h / 1e6:.2f} Mpx, {size / 1024:.0f} KiB" if w else ""
            print(f"  {name:<17} {seconds:6.2f} s  {pixels}")
            if w * h >= MAX_PIXELS:
                missed.append(f"random-{n} {name}: {w * h} pixels (target < {MAX_PIXELS})")
        print(f"  {'all figures':<17} {total:6.2f} s")
        if n == 1000 and total >= TOTAL_TARGET_S:
            missed.append(f"random-1000: all figures in {total:.2f} s (target < {TOTAL_TARGET_S:g} s)")
    for line in missed:
        print(f"target missed: {line}")
    if not missed:
        print(f"targets met: every image under {MAX_PIXELS / 1e6:g} Mpx, n = 1000 under {TOTAL_TARGET_S:g} s")
    return 1 if missed else 0


if __name__ == "__main__":
    sys.exit(main())
