"""Writes docs/foxglove-layout.json: one Foxglove layout for the live view (`etswarm live`, `run --live`)
and for recordings (`DIR/recording.mcap`) of paper-g1, built with foxglove-sdk's layout classes. Both
have the same topics (recorder/topics.py), and their log time is the sim time, so the plots' time axis
is the run's. Import it in Foxglove ("Import layout") after connecting to ws://HOST:PORT or opening
the file.

Usage: .venv/bin/python tools/foxglove_layout.py [AGENTS...] [--out FILE]"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import foxglove.layouts as fl

OUT = Path(__file__).resolve().parent.parent / "docs" / "foxglove-layout.json"


def _per_component(agents: list[str], title: str, path: str, step: bool) -> list[fl.PlotPanel]:
    """One plot per component k of ``path`` (``/agent/<a>/...[k]``) for every agent."""
    return [
        fl.PlotPanel(
            title=f"{title}, component {k + 1}",
            config=fl.PlotConfig(
                paths=[fl.PlotSeries(value=f"/agent/{a}/{path}[{k}]", label=f"agent {a}",
                                     line_interpolation="step" if step else "linear") for a in agents],
                show_legend=True,
            ),
        )
        for k in range(3)
    ]  # fmt: skip


def _column(panels: list[fl.Content]) -> fl.SplitContainer:
    return fl.SplitContainer(direction="column", items=[fl.SplitItem(content=p) for p in panels])


def layout(agents: list[str]) -> fl.Layout:
    """Two tabs. "swarm" (live and recorded): the consensus error (of the last broadcasts), the
    broadcasts and faults, and sigma_i x_hat_i per component as steps. "x(t)" (recordings only:
    replayed at the end of the run): sigma_i x_i(t) per component, exact as straight lines
    between the records, and the recording's log."""
    error = fl.PlotPanel(
        title="consensus error of the last broadcasts",
        config=fl.PlotConfig(paths=[fl.PlotSeries(value="/swarm.consensus_error", label="error")],
                             show_legend=True),
    )  # fmt: skip
    counts = fl.PlotPanel(
        title="broadcasts and faults",
        config=fl.PlotConfig(paths=[
            fl.PlotSeries(value="/swarm.broadcasts", label="broadcasts"),
            fl.PlotSeries(value="/faults.dropped", label="dropped"),
            fl.PlotSeries(value="/faults.delayed", label="delayed"),
        ], show_legend=True),
    )  # fmt: skip
    top = fl.SplitContainer(direction="row", items=[fl.SplitItem(content=p) for p in (error, counts)])
    swarm = _column([top, *_per_component(agents, "sigma_i x_hat_i", "state.sigma_x_hat", step=True)])
    log = fl.LogPanel(title="the recording's log", config=fl.LogConfig(topic_to_render="/log"))
    x = _column([*_per_component(agents, "sigma_i x_i(t), replayed", "x.sigma_x", step=False), log])
    tabs = [fl.TabItem(title="swarm", content=swarm), fl.TabItem(title="x(t) (recordings)", content=x)]
    return fl.Layout(content=fl.TabContainer(tabs=tabs))


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("agents", nargs="*", metavar="AGENT", help="agent ids to plot (default: 1 to 5)")
    parser.add_argument("--out", type=Path, default=OUT, help="the layout file (default docs/)")
    args = parser.parse_args()
    args.out.write_text(layout(args.agents or ["1", "2", "3", "4", "5"]).to_json() + "\n")
    print(f"wrote {args.out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
