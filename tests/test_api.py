"""The public Python API (etswarm/__init__.py): Topology, simulate, Run, Recording and the errors."""

from __future__ import annotations

import itertools
import json

import numpy as np
import pytest

import etswarm
from etswarm.agents.vectors import flow, saturate
from etswarm.topology.load import load_document

PAPER = etswarm.Topology.load("paper-g1")


@pytest.fixture(scope="module")
def paper_run() -> etswarm.Run:
    return etswarm.simulate(PAPER, x0_seed=0)


def _paper_arrays() -> tuple[np.ndarray, dict[str, float | str], list[str]]:
    doc, _ = load_document("paper-g1")
    agents = list(doc["agents"])
    n, d = len(agents), doc["dimension"]
    weights = np.zeros((n, n, d, d))
    for e in doc["edges"]:
        i, j = agents.index(e["between"][0]), agents.index(e["between"][1])
        weights[i, j] = weights[j, i] = e["weight"]
    return weights, doc["protocol"], agents


def _cli_summary(capsys: pytest.CaptureFixture[str], *argv: str) -> object:
    """The summary `etswarm ARGV --json` prints (the CLI's main, in this process)."""
    from etswarm.cli.main import main

    capsys.readouterr()
    assert main(list(argv)) == 0
    return json.loads(capsys.readouterr().out)


@pytest.mark.pure
def test_every_public_name_resolves_and_is_listed() -> None:
    """Each name of __all__ is there, and dir(etswarm) lists them."""
    for name in etswarm.__all__:
        assert getattr(etswarm, name) is not None
    assert set(etswarm.__all__) <= set(dir(etswarm))
    with pytest.raises(AttributeError, match="no attribute 'nope'"):
        _ = etswarm.nope  # type: ignore[attr-defined]


@pytest.mark.pure
def test_simulate_gives_the_papers_count_and_the_cli_summary(
    paper_run: etswarm.Run, capsys: pytest.CaptureFixture[str]
) -> None:
    """479 broadcasts on paper-g1 with x0 seed 0, and the summary `etswarm simulate --json` prints."""
    assert paper_run.total_broadcasts == 479
    assert paper_run.counts == {"1": 94, "2": 103, "3": 102, "4": 84, "5": 96}
    assert _cli_summary(capsys, "simulate", "paper-g1", "--json") == paper_run.summary
    assert paper_run.verification is None and paper_run.recording is None


@pytest.mark.pure
def test_events_are_the_trigger_times_in_time_order(paper_run: etswarm.Run) -> None:
    """events: (agent, seq, t) of every broadcast, ordered by t; each agent's seqs 1..k at its times."""
    ev = paper_run.events
    assert len(ev) == 479 and np.all(np.diff(ev["t"]) >= 0)
    for a, times in paper_run.summary["trigger_times"].items():
        mine = ev[ev["agent"] == a]
        assert mine["seq"].tolist() == list(range(1, len(times) + 1))
        assert mine["t"].tolist() == times


@pytest.mark.pure
def test_states_are_the_traces_at_their_times_and_the_closed_form_between(paper_run: etswarm.Run) -> None:
    """Run.states: bit for bit the trace at every input change, x + sat(u_hat) tau between two."""
    level = PAPER.protocol.saturation
    for i, trace in enumerate(paper_run.traces):
        times = [p[0] for p in trace]
        at = paper_run.states(times)[:, i, :]
        assert [tuple(row) for row in at.tolist()] == [p[1] for p in trace]
        mids = [(a[0] + b[0]) / 2 for a, b in itertools.pairwise(trace) if b[0] > a[0]]
        got = paper_run.states(mids)[:, i, :]
        for t, row in zip(mids, got.tolist(), strict=True):
            t_k, x, u = [p for p in trace if p[0] <= t][-1]  # the last change at or before t
            assert tuple(row) == flow(x, tuple(saturate(list(u), level)), t - t_k)
    final = paper_run.states([6.0])[0]
    assert final.tolist() == [paper_run.summary["final_state"][a] for a in PAPER.agents]
    assert paper_run.states(np.linspace(0, 6, 7)).shape == (7, 5, 3)


@pytest.mark.pure
def test_the_consensus_error_curve_ends_at_the_summarys(paper_run: etswarm.Run) -> None:
    """The consensus error at t_end is the summary's, and it falls from t = 0."""
    err = paper_run.consensus_error([0.0, 3.0, 6.0])
    assert err[-1] == paper_run.summary["consensus_error"] and err[0] > err[-1]


@pytest.mark.pure
def test_from_arrays_is_the_file_and_checks_like_one(paper_run: etswarm.Run) -> None:
    """The paper's network from numpy arrays runs exactly as the file; a bad array is one line."""
    weights, protocol, agents = _paper_arrays()
    topo = etswarm.Topology.from_arrays(weights, protocol=protocol, agents=agents, name="paper-g1")
    again = etswarm.simulate(topo, x0_seed=0)
    links = again.summary.pop("links")  # edges in the upper triangle's order, not the file's
    assert again.summary == {k: v for k, v in paper_run.summary.items() if k != "links"}
    assert sorted(links, key=str) == sorted(paper_run.summary["links"], key=str)
    report, paper = topo.check(), PAPER.check()
    assert sorted(report.pop("edges"), key=str) == sorted(paper.pop("edges"), key=str)  # type: ignore[misc]
    assert report == paper
    bad = weights.copy()
    bad[1, 0, 0, 0] += 1.0
    with pytest.raises(etswarm.TopologyError, match=r"weights\[1, 0\] differs from weights\[0, 1\]"):
        etswarm.Topology.from_arrays(bad, protocol=protocol)
    with pytest.raises(etswarm.TopologyError, match=r"shape \(n, n, d, d\)"):
        etswarm.Topology.from_arrays(np.zeros((5, 5)), protocol=protocol)
    flipped = weights.copy()
    flipped[0, 1] = flipped[1, 0] = -weights[0, 1]  # the cycle 1-2-5 is no longer balanced
    with pytest.raises(etswarm.TopologyError, match="balanced"):
        etswarm.Topology.from_arrays(flipped, protocol=protocol)


@pytest.mark.pure
def test_the_api_raises_the_clis_lines() -> None:
    """One exception type per cause, with the line `etswarm` prints."""
    with pytest.raises(etswarm.TopologyError, match="no such file or built-in topology"):
        etswarm.Topology.load("no-such-net")
    with pytest.raises(etswarm.TopologyError, match=r"x0: expected shape \(5, 3\)"):
        etswarm.simulate(PAPER, x0=np.zeros((5, 2)))
    with pytest.raises(etswarm.TopologyError, match="horizon must be finite"):
        etswarm.simulate(PAPER, t_end=float("inf"))
    with pytest.raises(etswarm.FaultPlanError, match=r"--drop: 1\.5 is outside \[0, 1\]"):
        etswarm.simulate(PAPER, drop=1.5)
    with pytest.raises(etswarm.FaultPlanError, match="unknown agent"):
        etswarm.simulate(PAPER, faults={"agents": [{"agent": "9", "crash": 1.0}]})
    with pytest.raises(etswarm.EventBudgetExceeded, match=r"^paper-g1: dynamic: more than 50 events"):
        etswarm.simulate(PAPER, max_events=50)


@pytest.mark.pure
def test_faults_and_a_shorter_horizon(capsys: pytest.CaptureFixture[str]) -> None:
    """drop and t_end as simulate's arguments give `etswarm simulate --drop --t-end`'s summary."""
    r = etswarm.simulate(PAPER, x0_seed=1, t_end=2.0, drop=0.1, fault_seed=3)
    cli = _cli_summary(capsys, "simulate", "paper-g1", "--x0-seed", "1", "--t-end", "2", "--drop", "0.1",
                       "--fault-seed", "3", "--json")  # fmt: skip
    assert cli == r.summary and r.t_end == 2.0
    assert sum(row["dropped"] for row in r.summary["links"]) > 0


@pytest.mark.pure
def test_plot_returns_the_three_figures(paper_run: etswarm.Run) -> None:
    """Run.plot: trajectories, inputs and triggers as matplotlib figures, nothing written."""
    from matplotlib.figure import Figure

    figs = paper_run.plot()
    assert len(figs) == 3 and all(isinstance(f, Figure) for f in figs)
    assert len(figs[0].axes) == 3  # one panel per component


@pytest.mark.pure
def test_to_pandas_has_one_row_per_broadcast(paper_run: etswarm.Run) -> None:
    """Run.to_pandas: the events as a DataFrame (pandas is the test extra's, not a dependency)."""
    pytest.importorskip("pandas")
    df = paper_run.to_pandas()
    assert list(df.columns) == ["agent", "seq", "t"] and len(df) == 479
    assert df.groupby("agent").size().to_dict() == paper_run.counts
