"""The figures' data (etswarm.figures.data) against numpy computed independently, and the
figures drawn from it at any size (etswarm.figures.plots): the paper's three up to ten agents, views
under 4 million pixels beyond, crashes truncated, fault windows shaded."""

from __future__ import annotations

import bisect
import struct
import time
from pathlib import Path
from types import SimpleNamespace
from typing import Any

import numpy as np
import pytest

from etswarm.coordinator.simulate import simulate
from etswarm.coordinator.summary import build_summary
from etswarm.faults.plan import Delay, FaultPlan, LinkRule
from etswarm.figures import plots
from etswarm.figures.common import MAX_PIXELS, figure, save
from etswarm.figures.data import QUANTILES, FaultWindow, FigureData, fault_windows, figure_data
from etswarm.topology import load_topology
from etswarm.topology.generate import random_network_document
from etswarm.topology.initial import initial_states
from etswarm.topology.load import topology_from_document
from etswarm.topology.model import Topology

pytestmark = pytest.mark.pure


def png_size(path: Path) -> tuple[int, int]:
    """(width, height) from a PNG's IHDR chunk."""
    head = path.read_bytes()[:24]
    assert head[:8] == b"\x89PNG\r\n\x1a\n" and head[12:16] == b"IHDR"
    w, h = struct.unpack(">II", head[16:24])
    return w, h


def synthetic(
    topology: Topology, points: int, t_end: float, seed: int = 0
) -> tuple[list[Any], dict[str, list[float]]]:
    """Random traces (t from 0, x and u_hat uniform; |u_hat| up to 3 D, so some saturate) and
    trigger times for every agent of ``topology``."""
    rng = np.random.default_rng(seed)
    d, sat = topology.dimension, topology.protocol.saturation
    traces, times = [], {}
    for a in topology.agents:
        t = np.concatenate([[0.0], np.sort(rng.uniform(0, t_end, points - 1))])
        x = rng.uniform(-1, 1, (points, d))
        u = rng.uniform(-3 * sat, 3 * sat, (points, d))
        traces.append([(float(t[k]), tuple(x[k]), tuple(u[k])) for k in range(points)])
        times[a] = [float(v) for v in t[:: max(1, points // 5)]]
    return traces, times


def by_hand(topology: Topology, traces: list[Any], grid: np.ndarray, crash: dict[str, float]) -> np.ndarray:
    """x_i(t) on ``grid`` point by point (NaN after a crash), (n, m, d): sat_D applied per entry."""
    sat = topology.protocol.saturation
    out = np.full((topology.n, grid.size, topology.dimension), np.nan)
    for i, (a, trace) in enumerate(zip(topology.agents, traces, strict=True)):
        stamps = [p[0] for p in trace]
        for j, t in enumerate(grid):
            if t > crash.get(a, np.inf):
                continue
            t0, x0, u0 = trace[max(bisect.bisect_right(stamps, t) - 1, 0)]
            out[i, j] = np.asarray(x0) + np.clip(u0, -sat, sat) * (t - t0)
    return out


def run_data(name: str, t_end: float, plan: FaultPlan | None = None) -> tuple[FigureData, dict[str, Any]]:
    """figure_data of an exact-clock run, and its summary."""
    top = load_topology(name, {"horizon": t_end})
    r = simulate(top, initial_states(top, 0), trace=True, faults=plan, crashes=plan.crashes if plan else ())
    s = build_summary(top, "exact", r.t_end, r.reports, links=r.links)
    crashes = {rep.agent: rep.crashed for rep in r.reports if rep.crashed is not None}
    return figure_data(top, r.traces, s["trigger_times"], r.t_end, s["t_sf"], crashes=crashes, faults=plan), s


def test_bands_and_disagreement_match_numpy_by_hand() -> None:
    """The quantiles of sigma_i x_i and sigma_i u_hat_i, the gauge average and the consensus error
    (max_i ||sigma_i x_i - mean_j sigma_j x_j|| over all d) equal a point-by-point computation."""
    top = load_topology("random-30")
    traces, times = synthetic(top, 12, 2.0)
    data = figure_data(top, traces, times, 2.0, 0.5, grid_points=50)
    assert not data.paper_view and data.grid.size == 50
    x = by_hand(top, traces, data.grid, {})
    z = top.sigma[:, None, None] * x
    assert np.allclose(data.states, x)
    assert np.allclose(data.gauged_bands, np.quantile(z, QUANTILES, axis=0))
    assert np.allclose(data.gauge_average, z.mean(axis=0))
    err = np.linalg.norm(z - z.mean(axis=0), axis=2).max(axis=0)
    assert np.allclose(data.disagreement, err)
    u = np.array(
        [[tr[max(bisect.bisect_right([p[0] for p in tr], t) - 1, 0)][2] for t in data.grid] for tr in traces]
    )
    assert np.allclose(data.input_bands, np.quantile(top.sigma[:, None, None] * u, QUANTILES, axis=0))
    assert np.allclose(
        data.saturated_fraction, (np.abs(u) > top.protocol.saturation).any(axis=2).mean(axis=0)
    )


def test_small_swarm_grid_holds_every_bend_and_the_leader_target() -> None:
    """Up to ten agents the grid holds every trace instant (exact curves), and a leader-follower
    network's disagreement is the distance to sigma_l w_l."""
    top = load_topology("paper-g1-leader")
    traces, times = synthetic(top, 8, 3.0, seed=1)
    data = figure_data(top, traces, times, 3.0, 0.0)
    assert data.paper_view and {p[0] for tr in traces for p in tr} <= set(data.grid.tolist())
    z = top.sigma[:, None, None] * by_hand(top, traces, data.grid, {})
    target = top.consensus_target()
    assert target is not None
    assert np.allclose(data.disagreement, np.linalg.norm(z - target, axis=2).max(axis=0))


def test_disagreement_at_the_horizon_is_the_summary_consensus_error() -> None:
    """On a real run the last disagreement value is the summary's consensus_error."""
    data, summary = run_data("paper-g1", 2.0)
    assert data.disagreement[-1] == pytest.approx(summary["consensus_error"], rel=1e-9, abs=1e-15)
    assert data.t_sf == summary["t_sf"]


def test_a_crashed_agent_ends_at_its_crash() -> None:
    """A crashed agent's state is NaN after its crash and the statistics are over the others;
    its steps end at the crash and its cross sits at its state there; a crash after the
    horizon is none."""
    top = load_topology("random-20")
    traces, times = synthetic(top, 10, 2.0, seed=2)
    gone = top.agents[3]
    data = figure_data(top, traces, times, 2.0, 0.0, crashes={gone: 0.8}, grid_points=81)
    after = data.grid > 0.8
    assert np.isnan(data.states[3, after]).all() and np.isfinite(data.states[3, ~after]).all()
    x = by_hand(top, traces, data.grid, {gone: 0.8})
    z = top.sigma[:, None, None] * x
    others = np.delete(z, 3, axis=0)
    assert np.allclose(data.gauged_bands[:, after], np.quantile(others[:, after], QUANTILES, axis=0))
    assert np.allclose(
        data.disagreement[after], np.linalg.norm(others - others.mean(axis=0), axis=2).max(axis=0)[after]
    )
    edges, values = data.inputs[3]
    assert edges[-1] == 0.8 and len(values) == len(edges) - 1
    assert np.allclose(data.crash_states[3], by_hand(top, traces, np.array([0.8]), {})[3, 0])
    assert np.isnan(np.delete(data.crashes, 3)).all() and data.crashes[3] == 0.8
    assert (3, "first crash") in data.named
    late = figure_data(top, traces, times, 2.0, 0.0, crashes={gone: 3.0}, grid_points=11)
    assert np.isnan(late.crashes).all() and np.isfinite(late.states).all()  # after the horizon: none


def test_crashes_of_a_real_run_come_from_its_reports() -> None:
    """simulate with a crash: the agent's curve stops at the crash time, the others go on."""
    data, summary = run_data("paper-g1", 3.0, FaultPlan(crashes=(("5", 1.5),)))
    assert summary["crashed"] == {"5": 1.5}
    assert (
        np.isfinite(data.states[4, data.grid <= 1.5]).all()
        and np.isnan(data.states[4, data.grid > 1.5]).all()
    )
    assert np.isfinite(data.states[:4]).all()


def test_fault_windows_are_merged_per_kind_and_clipped() -> None:
    """Windowed drop-1 rules are partitions, other windowed faulty rules lossy, pauses pauses;
    overlaps merge, the horizon clips, and unwindowed or harmless rules are no window."""
    plan = FaultPlan(
        links=(
            LinkRule(frozenset({"1"}), None, drop=1.0, window=(1.0, 2.0)),
            LinkRule(None, frozenset({"2"}), drop=1.0, window=(1.5, 2.5)),
            LinkRule(None, None, drop=0.2, window=(3.0, 9.0)),
            LinkRule(None, None, delay=Delay("constant", 0.1), window=(0.2, 0.3)),
            LinkRule(None, None, window=(0.5, 0.6)),  # delivers at once: an exception, no fault
            LinkRule(None, None, drop=1.0),  # the whole run: not a window
        ),
        pauses=(("3", 4.0, 0.5), ("4", 4.2, 0.1)),
    )
    assert fault_windows(plan, 5.0) == (
        FaultWindow("partition", 1.0, 2.5),
        FaultWindow("lossy", 0.2, 0.3),
        FaultWindow("lossy", 3.0, 5.0),
        FaultWindow("pause", 4.0, 4.5),
    )
    assert fault_windows(None, 5.0) == ()


def test_rates_and_inter_event_histogram_count_every_broadcast() -> None:
    """The heat map's rates times row size and bin width give back every broadcast, rows go
    busiest first, and the inter-event histogram holds every gap, the shortest its minimum."""
    top = load_topology("random-250")
    rng = np.random.default_rng(3)
    times = {
        a: np.sort(np.concatenate([[0.0], rng.uniform(0, 2, rng.integers(0, 30))])).tolist()
        for a in top.agents
    }
    traces = [[(0.0, (0.0,) * 3, (0.0,) * 3)] for _ in top.agents]
    data = figure_data(top, traces, times, 2.0, 0.0)
    counts = np.array([len(times[a]) for a in top.agents])
    assert data.per_row == 3 and data.rates.shape == (84, 100)
    rows = np.minimum(3, 250 - 3 * np.arange(84))
    assert (data.rates * rows[:, None] * 0.02).sum() == pytest.approx(counts.sum())
    assert list(counts[data.rank]) == sorted(counts, reverse=True)
    gaps = np.concatenate([np.diff(times[a]) for a in top.agents])
    assert data.interval_counts.sum() == gaps.size and data.shortest == gaps.min()


def test_large_swarm_figures_stay_under_4_megapixels(tmp_path: Path) -> None:
    """At n = 1000 (synthetic traces, a crash and a partition) the three figures are the large
    views, each under 4 million pixels, drawn within a generous bound (the issue's; the 10 s
    target is bench/figures.py's: before, inputs.png alone ran for more than 16 minutes)."""
    top = load_topology("random-1000")
    traces, times = synthetic(top, 6, 1.0)
    plan = FaultPlan(links=(LinkRule(None, None, drop=1.0, window=(0.2, 0.4)),))
    started = time.monotonic()
    data = figure_data(top, traces, times, 1.0, 0.3, crashes={"7": 0.5, "9": 0.6}, faults=plan)
    paths = plots.draw_figures(data, tmp_path)
    assert time.monotonic() - started < 120.0
    assert [p.name for p in paths] == ["trajectories.png", "inputs.png", "triggers.png"]
    for p in paths:
        w, h = png_size(p)
        assert w * h < MAX_PIXELS and min(w, h) > 300, (p.name, w, h)


def test_paper_figures_keep_their_size_and_many_components_fit(tmp_path: Path) -> None:
    """paper-g1 gives the paper's three figures at their sizes; d = 8 draws 6 components, and
    any figure is saved under 4 million pixels."""
    data, _ = run_data("paper-g1", 1.0)
    assert data.paper_view
    sizes = [png_size(p) for p in plots.draw_figures(data, tmp_path / "g1")]
    assert sizes == [(770, 726), (770, 913), (770, 440)]
    top = topology_from_document(random_network_document(7, dimension=8), "d8")
    traces, times = synthetic(top, 5, 1.0)
    wide = figure_data(top, traces, times, 1.0, 0.0)
    assert wide.components == 6 and wide.states.shape == (7, wide.grid.size, 6)
    for p in plots.draw_figures(wide, tmp_path / "d8"):
        assert png_size(p)[0] * png_size(p)[1] < MAX_PIXELS
    fig, _ = figure(60, 60)
    w, h = png_size(save(fig, tmp_path / "huge.png"))
    assert w * h < MAX_PIXELS


def test_degenerate_runs_draw_without_warnings(tmp_path: Path) -> None:
    """One broadcast per agent (no inter-event time), a crash at t = 0 and a pause draw at both
    sizes (the suite turns any warning into an error)."""
    for name in ("paper-g1", "random-40"):
        top = load_topology(name)
        traces = [[(0.0, (0.1 * k, 0.0, 0.0), (0.0, 0.0, 0.0))] for k in range(top.n)]
        times = {a: [0.0] for a in top.agents}
        plan = FaultPlan(pauses=((top.agents[0], 0.1, 0.2),))
        data = figure_data(top, traces, times, 1.0, 0.0, crashes={top.agents[1]: 0.0}, faults=plan)
        assert data.shortest is None and len(data.inputs[1][1]) == 0
        assert len(plots.draw_figures(data, tmp_path / name)) == 3


def test_report_draws_a_crash_from_the_recording(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    """draw_from_recording: the crash the recording holds ends that agent's curve, and the
    recorded plan's windows are passed to the figures."""
    from etswarm.cli.recordings import draw_from_recording
    from etswarm.topology.load import load_document

    top = load_topology("paper-g1", {"horizon": 2.0})
    plan = FaultPlan(crashes=(("3", 1.0),))
    r = simulate(top, initial_states(top, 0), trace=True, faults=plan, crashes=plan.crashes)
    doc = {**load_document("paper-g1")[0], "horizon": 2.0}
    rule = {"from": "1", "to": "2", "delay": {"constant": 0.0}, "window": [0.5, 0.7]}  # fates unchanged
    faults_doc = {**plan.to_dict(), "links": [rule]}
    rec = SimpleNamespace(
        run={"topology": doc, "t_end": 2.0, "clock": "virtual", "max_silence": None, "faults": faults_doc},
        states=[(b.agent, {"seq": b.seq, "t": b.t, "x_hat": list(b.x_hat)}) for b in r.broadcasts],
        faults=[{"kind": "crash", "receiver": "3", "t": 1.0}],
    )
    seen: list[FigureData] = []
    monkeypatch.setattr(plots, "draw_figures", lambda data, out: seen.append(data) or [])
    assert draw_from_recording(tmp_path / "rec.mcap", tmp_path, rec) == 0
    (data,) = seen
    assert data.crashes[2] == 1.0 and np.isnan(data.states[2, data.grid > 1.0]).all()
    assert data.windows == (FaultWindow("lossy", 0.5, 0.7),)


def test_wrote_line_names_exactly_the_staged_files(tmp_path: Path) -> None:
    """The "wrote ..." line lists the files staged, in a run's order: four for a real-time report."""
    from etswarm.cli.files import Staging
    from etswarm.cli.recordings import wrote_line

    with Staging(tmp_path / "out") as stage:
        for name in ("timing.png", "triggers.png", "trajectories.png", "inputs.png"):
            (stage.folder / name).write_bytes(b"")
        line = wrote_line(stage, tmp_path / "out")
        stage.commit()
    assert line == f"wrote trajectories.png, inputs.png, triggers.png and timing.png to {tmp_path / 'out'}/"


def test_simulate_prints_the_summary_before_drawing(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]
) -> None:
    """`simulate --out` has printed its summary when the figures start, and names every file after."""
    from etswarm.cli.main import main

    printed: list[str] = []
    draw = plots.draw_figures

    def spy(data: FigureData, out: Path) -> list[Path]:
        printed.append(capsys.readouterr().out)
        return draw(data, out)

    monkeypatch.setattr(plots, "draw_figures", spy)
    out = tmp_path / "run"
    assert main(["simulate", "paper-g1", "--t-end", "0.5", "--out", str(out)]) == 0
    (before,) = printed
    assert "T_sf" in before and "wrote" not in before
    after = capsys.readouterr().out
    files = "summary.json, events.jsonl, trajectories.png, inputs.png and triggers.png"
    assert after == f"wrote {files} to {out}/\n"
