"""The in-process swarm on the exact clock against the paper's claims and a brute-force run."""

from __future__ import annotations

import numpy as np
import pytest

from etswarm.agents.config import agent_config
from etswarm.agents.core import ProtocolViolation
from etswarm.agents.law import sat
from etswarm.coordinator.simulate import SimulationResult, simulate
from etswarm.coordinator.summary import build_summary, consensus_error, gauge_average
from etswarm.topology import Topology, load_topology
from etswarm.topology.initial import initial_states

pytestmark = pytest.mark.pure


def _run(name: str, seed: int = 0, **overrides: object) -> tuple[Topology, SimulationResult]:
    t = load_topology(name, dict(overrides) or None)
    return t, simulate(t, initial_states(t, seed), trace=True)


def _state_at(result: SimulationResult, i: int, t: float) -> np.ndarray:
    """x_i(t) from agent i's trace (piecewise linear with slope sat(u_hat))."""
    level = result.topology.protocol.saturation
    trace = result.traces[i]
    k = max(j for j, (tj, _, _) in enumerate(trace) if tj <= t)
    tk, xk, uk = trace[k]
    return xk + sat(uk, level) * (t - tk)


@pytest.mark.parametrize("name", ["paper-g1", "paper-g1-leader"])
@pytest.mark.parametrize("seed", [0, 1, 2])
def test_paper_examples_reach_bipartite_consensus(name: str, seed: int) -> None:
    """Both examples reach bipartite consensus: error below 1e-2 at t = 6, the error being the
    gauged spread about the mean (leaderless) or about w0 = [0.2, 0.4, 0.6] (leader-follower),
    computed here from the final states."""
    t, r = _run(name, seed)
    summary = build_summary(t, "exact", r.t_end, r.reports)
    gauged = t.sigma[:, None] * np.array([rep.final_state for rep in r.reports])
    ref = gauged.mean(axis=0) if name == "paper-g1" else np.array([0.2, 0.4, 0.6])
    expected = max(float(np.sqrt(np.sum((row - ref) ** 2))) for row in gauged)
    assert summary["consensus_error"] == pytest.approx(expected, rel=1e-12)
    assert expected < 1e-2
    assert r.t_end == 6.0


@pytest.mark.parametrize("name", ["paper-g1", "paper-g1-leader"])
def test_paper_examples_are_zeno_free(name: str) -> None:
    """Every agent's inter-event times stay bounded away from zero (no accumulation)."""
    _, r = _run(name)
    for rep in r.reports:
        assert rep.min_inter_event is not None and rep.min_inter_event > 1e-3
        assert rep.broadcasts < 400


def test_gauge_average_is_invariant_after_saturation_ends() -> None:
    """After T_sf the gauge average of x stays put (1e-9) and is the final consensus value."""
    t, r = _run("paper-g1")
    t_sf = max(rep.saturated_until for rep in r.reports)
    assert 0.0 < t_sf < 6.0
    at = np.array([_state_at(r, i, t_sf) for i in range(t.n)])
    final = np.array([rep.final_state for rep in r.reports])
    for later in np.linspace(t_sf, 6.0, 7):
        mid = np.array([_state_at(r, i, later) for i in range(t.n)])
        np.testing.assert_allclose(gauge_average(t, mid), gauge_average(t, at), atol=1e-9)
    np.testing.assert_allclose(gauge_average(t, final), gauge_average(t, at), atol=1e-9)
    # ... and the agents themselves converge to that value (up to the consensus error).
    gauged = t.sigma[:, None] * final
    assert np.max(np.abs(gauged - gauge_average(t, at))) < 1e-2


def test_gauge_average_moves_while_inputs_saturate() -> None:
    """Before T_sf saturation does move the average (so the invariance test is not vacuous)."""
    t, r = _run("paper-g1")
    start = np.array([_state_at(r, i, 0.0) for i in range(t.n)])
    t_sf = max(rep.saturated_until for rep in r.reports)
    at = np.array([_state_at(r, i, t_sf) for i in range(t.n)])
    assert np.max(np.abs(gauge_average(t, start) - gauge_average(t, at))) > 1e-3


def test_runs_are_deterministic() -> None:
    """The same topology and x0 give the same event log bit for bit."""
    _, a = _run("paper-g1-leader", seed=3)
    _, b = _run("paper-g1-leader", seed=3)
    assert [(x.t, x.agent, x.seq, x.x_hat) for x in a.broadcasts] == [
        (x.t, x.agent, x.seq, x.x_hat) for x in b.broadcasts
    ]


def test_event_log_is_ordered_and_counts_add_up() -> None:
    """Broadcasts come in time order, seq counts up per agent, totals match the reports."""
    _, r = _run("paper-g1")
    times = [b.t for b in r.broadcasts]
    assert times == sorted(times)
    assert len(r.broadcasts) == sum(rep.broadcasts for rep in r.reports)
    for rep in r.reports:
        seqs = [b.seq for b in r.broadcasts if b.agent == rep.agent]
        assert seqs == list(range(1, rep.broadcasts + 1))
        assert [b.t for b in r.broadcasts if b.agent == rep.agent] == rep.trigger_times


def test_local_gain_saves_broadcasts_and_still_converges() -> None:
    """gain: local triggers less often than the paper gain on both examples, and converges."""
    for name in ("paper-g1", "paper-g1-leader"):
        _t_p, paper = _run(name)
        t_l, local = _run(name, gain="local")
        assert len(local.broadcasts) < len(paper.broadcasts)
        final = np.array([rep.final_state for rep in local.reports])
        assert consensus_error(t_l, final) < 1e-2


def _brute_force(topology: Topology, x0: np.ndarray, t_end: float, h: float) -> list[list[float]]:
    """Fixed-step integration of eqs. (8)-(10), checking the trigger at every grid point."""
    n, d = topology.n, topology.dimension
    cfgs = [agent_config(topology, i) for i in range(n)]
    p = topology.protocol
    x = x0.copy()
    x_hat = x0.copy()
    psi = np.full(n, p.psi0)
    times: list[list[float]] = [[0.0] for _ in range(n)]
    idx = {a: i for i, a in enumerate(topology.agents)}
    nb = [[idx[j] for j in c.neighbours] for c in cfgs]

    def u_hat(i: int) -> np.ndarray:
        c = cfgs[i]
        u = np.zeros(d)
        for k, j in enumerate(nb[i]):
            u -= c.signs[k] * np.asarray(c.weights[k]) @ (x_hat[i] - c.signs[k] * x_hat[j])
        for k in range(len(c.input_signs)):
            u -= (
                c.input_signs[k]
                * np.asarray(c.input_weights[k])
                @ (x_hat[i] - c.input_signs[k] * np.asarray(c.input_values[k]))
            )
        return u

    steps = round(t_end / h)
    for step in range(1, steps + 1):
        us = [u_hat(i) for i in range(n)]
        ss = [sat(u, p.saturation) for u in us]
        g = np.array([p.rho * us[i] @ ss[i] for i in range(n)])
        e2 = np.sum((x_hat - x) ** 2, axis=1)
        psi = psi + h * (-p.beta * psi + p.delta * (g - topology.gains * e2))
        x = x + h * np.array(ss)
        t = step * h
        fired = True
        while fired:
            fired = False
            for i in range(n):
                u = u_hat(i)
                gi = p.rho * u @ sat(u, p.saturation)
                e2i = float(np.sum((x_hat[i] - x[i]) ** 2))
                if p.theta * (topology.gains[i] * e2i - gi) > psi[i]:
                    x_hat[i] = x[i]
                    times[i].append(t)
                    fired = True
    return times


def test_brute_force_fixed_step_agrees_to_the_order_of_its_step() -> None:
    """A fixed-step run finds the same events; its timing error shrinks with its step."""
    t = load_topology("paper-g1")
    x0 = initial_states(t, 0)
    t_end = 0.15
    exact = simulate(t, x0, t_end)
    exact_times = [rep.trigger_times for rep in exact.reports]
    errors = []
    for h in (1e-4, 1e-5):
        brute = _brute_force(t, x0, t_end, h)
        worst = 0.0
        for ex, bf in zip(exact_times, brute, strict=True):
            assert len(ex) == len(bf)
            worst = max(worst, max(abs(a - b) for a, b in zip(ex, bf, strict=True)))
        assert worst < 30 * h
        errors.append(worst)
    assert errors[1] < errors[0] / 3


@pytest.mark.parametrize("enabled", [True, False])
def test_simulate_leaves_the_garbage_collector_as_it_found_it(enabled: bool) -> None:
    """simulate runs without cyclic collection (it makes no cycles) and gives the caller back the
    collector it had, on or off, also when the run fails."""
    import gc

    t = load_topology("paper-g1")
    was = gc.isenabled()
    try:
        gc.enable() if enabled else gc.disable()
        simulate(t, initial_states(t, 0), 0.5)
        assert gc.isenabled() is enabled
        with pytest.raises(ProtocolViolation):
            simulate(t, np.zeros((t.n, 1)), 0.5)  # x0 of the wrong dimension
        assert gc.isenabled() is enabled
    finally:
        gc.enable() if was else gc.disable()
