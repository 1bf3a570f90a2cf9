"""Writes docs/foxglove-layout.json: a Foxglove layout for the live view (`etswarm live`, `run --live`)
of paper-g1, built with foxglove-sdk's layout classes. Import it in Foxglove ("Import layout")
after connecting to ws://HOST:PORT. Usage: .venv/bin/python tools/foxglove_layout.py [AGENTS...]"""

from __future__ import annotations

import sys
from pathlib import Path

import foxglove.layouts as fl

OUT = Path(__file__).resolve().parent.parent / "docs" / "foxglove-layout.json"


def layout(agents: list[str]) -> fl.Layout:
    """Consensus error (log axis), sigma x_hat of each agent per component, broadcasts and faults."""
    error = fl.PlotPanel(
        title="consensus error of the last broadcasts",
        config=fl.PlotConfig(paths=[fl.PlotSeries(value="/swarm.consensus_error", label="error")],
                             show_legend=True),
    )  # fmt: skip
    gauged = [
        fl.PlotPanel(
            title=f"sigma_i x_hat_i, component {k + 1}",
            config=fl.PlotConfig(
                paths=[fl.PlotSeries(value=f"/agent/{a}/state.sigma_x_hat[{k}]", label=f"agent {a}",
                                     line_interpolation="step") for a in agents],
                show_legend=True,
            ),
        )
        for k in range(3)
    ]  # fmt: skip
    counts = fl.PlotPanel(
        title="broadcasts and faults",
        config=fl.PlotConfig(paths=[
            fl.PlotSeries(value="/swarm.broadcasts", label="broadcasts"),
            fl.PlotSeries(value="/faults.dropped", label="dropped"),
            fl.PlotSeries(value="/faults.delayed", label="delayed"),
        ], show_legend=True),
    )  # fmt: skip
    top = fl.SplitContainer(direction="row", items=[fl.SplitItem(content=p) for p in (error, counts)])
    rows = [fl.SplitItem(content=top), *(fl.SplitItem(content=g) for g in gauged)]
    return fl.Layout(content=fl.SplitContainer(direction="column", items=rows))


def main() -> int:
    agents = sys.argv[1:] or ["1", "2", "3", "4", "5"]
    OUT.write_text(layout(agents).to_json() + "\n")
    print(f"wrote {OUT}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
