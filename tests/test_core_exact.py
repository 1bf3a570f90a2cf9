"""The agent core against an independent computation: its input (eqs. 7 / 17) and its interval
in numpy, its flow in closed form, its counters, its report, and every rule it enforces."""

from __future__ import annotations

import math

import numpy as np
import pytest

from etswarm.agents.config import AgentConfig, agent_config
from etswarm.agents.core import AgentCore, ProtocolViolation
from etswarm.agents.law import trigger_time
from etswarm.agents.report import AgentReport, state_at
from etswarm.topology import load_topology

pytestmark = pytest.mark.pure

PAPER = load_topology("paper-g1")
LEADER = load_topology("paper-g1-leader")
RNG = np.random.default_rng(18)


def _u_hat(cfg: AgentConfig, x_hat: np.ndarray, nb: dict[str, np.ndarray]) -> np.ndarray:
    """u_hat_i = - sum_j |A_ij| (x_hat_i - sgn_j x_hat_j) - sum_l |B_il| (x_hat_i - sgn_l w_l), over
    the neighbours present in ``nb``."""
    u = np.zeros(cfg.dimension)
    for j, w, s in zip(cfg.neighbours, cfg.weights, cfg.signs, strict=True):
        if j in nb:
            u -= s * np.asarray(w) @ (x_hat - s * nb[j])
    for w, s, v in zip(cfg.input_weights, cfg.input_signs, cfg.input_values, strict=True):
        u -= s * np.asarray(w) @ (x_hat - s * np.asarray(v))
    return u


def _core(t: object, i: int, x0: np.ndarray, **kw: object) -> AgentCore:
    core = AgentCore(agent_config(t, i), **kw)  # type: ignore[arg-type]
    core.start(x0)
    return core


@pytest.mark.parametrize("topology", [PAPER, LEADER], ids=["leaderless", "leader-follower"])
@pytest.mark.parametrize("i", range(5))
def test_the_input_is_eq_7_or_17_in_numpy(topology: object, i: int) -> None:
    """u_hat from the copies held equals the law written out in numpy, for every agent of both
    examples, with all neighbours present; sat clips it to +-D."""
    x0 = RNG.uniform(-1, 1, 3)
    core = _core(topology, i, x0)
    cfg = core.config
    nb = {j: RNG.uniform(-1, 1, 3) for j in cfg.neighbours}
    for j, v in nb.items():
        assert core.receive(0.0, j, 1, v)
    core.begin()
    expected = _u_hat(cfg, x0, nb)
    np.testing.assert_allclose(core.u_hat, expected, rtol=1e-13, atol=1e-13)
    interval = core.law.interval
    s = np.clip(expected, -0.5, 0.5)
    assert interval.a == pytest.approx(float(s @ s), rel=1e-13)
    assert (interval.b, interval.c) == (0.0, 0.0)  # x_hat = x at t = 0
    assert interval.g == pytest.approx(cfg.protocol.rho * float(expected @ s), rel=1e-13)
    assert (interval.psi0, interval.gain) == (cfg.protocol.psi0, cfg.gain)
    p = cfg.protocol
    assert (interval.theta, interval.beta, interval.delta) == (p.theta, p.beta, p.delta)


@pytest.mark.parametrize("present", [(), (0,), (1,), (0, 2), (1, 2)])
def test_a_missing_neighbour_is_left_out_of_the_input(present: tuple[int, ...]) -> None:
    """Agent 2 of paper-g1 (neighbours 1, 3, 5) holding only some initial broadcasts: its input
    is the law over the ones present (both terms of the missing ones dropped)."""
    x0 = np.array([0.3, -0.6, 0.9])
    core = _core(PAPER, 1, x0)
    cfg = core.config
    assert cfg.neighbours == ("1", "3", "5")
    nb = {cfg.neighbours[k]: np.array([0.1 * k, -0.2, 0.5 + k]) for k in present}
    for j, v in nb.items():
        assert core.receive(0.0, j, 1, v)
    assert core.ready is (len(present) == 3)
    core.begin()
    np.testing.assert_allclose(core.u_hat, _u_hat(cfg, x0, nb), rtol=1e-13, atol=1e-15)
    late = np.array([-0.4, 0.2, 0.0])
    missing = next(j for j in cfg.neighbours if j not in nb)
    assert core.receive(0.25, missing, 1, late)
    x_now = x0 + np.clip(_u_hat(cfg, x0, nb), -0.5, 0.5) * 0.25
    np.testing.assert_allclose(core.x, x_now, rtol=1e-14)
    np.testing.assert_allclose(core.u_hat, _u_hat(cfg, x0, {**nb, missing: late}), rtol=1e-13, atol=1e-15)


def test_the_flow_and_the_interval_between_events_are_in_closed_form() -> None:
    """Between events x moves by sat(u_hat) tau, psi follows the interval, e = x_hat - x enters
    the next interval as b = -2 e0.s and c = e0.e0."""
    core = _core(LEADER, 4, np.array([0.5, -0.5, 0.2]))
    cfg = core.config
    nb = {j: np.array([-0.3, 0.1, 0.9]) for j in cfg.neighbours}
    for j, v in nb.items():
        core.receive(0.0, j, 1, v)
    core.begin()
    first = core.law.interval
    u0 = np.asarray(core.u_hat)
    s0 = np.clip(u0, -0.5, 0.5)
    t1 = 0.25 * core.next_event_time
    newer = np.array([0.2, 0.2, 0.2])
    assert core.receive(t1, cfg.neighbours[0], 2, newer)
    x1 = np.array([0.5, -0.5, 0.2]) + s0 * t1
    np.testing.assert_allclose(core.x, x1, rtol=1e-15)
    assert core.psi == first.psi(t1)
    assert core.t_ref == t1
    u1 = _u_hat(cfg, np.array([0.5, -0.5, 0.2]), {**nb, cfg.neighbours[0]: newer})
    s1 = np.clip(u1, -0.5, 0.5)
    e0 = np.array([0.5, -0.5, 0.2]) - x1
    iv = core.law.interval
    assert iv.a == pytest.approx(float(s1 @ s1), rel=1e-13)
    assert iv.b == pytest.approx(-2.0 * float(e0 @ s1), rel=1e-12)
    assert iv.c == pytest.approx(float(e0 @ e0), rel=1e-12)
    assert iv.psi0 == core.psi
    report = core.finish(1.0)
    np.testing.assert_allclose(report.final_state, x1 + s1 * (1.0 - t1), rtol=1e-14)
    assert report.psi == iv.psi(1.0 - t1)


def _paired(max_silence: float | None = None, t_end: float = 5.0) -> tuple[AgentCore, AgentCore]:
    t = load_topology("paper-g1", {"horizon": t_end})
    a = AgentCore(agent_config(t, 0), max_silence=max_silence, trace=True)
    b = AgentCore(agent_config(t, 1))
    return a, b


def test_counters_and_the_report_after_a_few_events() -> None:
    """seq, trigger_times, received, rejected and the copies per neighbour, as they happen."""
    a, _ = _paired()
    a.start([0.3, 0.4, 0.5])
    for k, j in enumerate(a.config.neighbours):
        assert a.receive(0.0, j, 1, [0.1 * k, 0.0, -0.1])
    a.begin()
    assert a.applied_from() == {"2": 1, "5": 1} and a.last_applied("5") == 1
    assert a.receive(0.1, "5", 4, [0.0, 0.0, 0.0])  # seq 4 after 1: gaps are fine
    assert not a.receive(0.1, "5", 4, [0.0, 0.0, 0.0])  # not above the last
    assert not a.receive(0.1, "3", 2, [0.0, 0.0, 0.0])  # not a neighbour
    assert not a.receive(0.1, "2", 2, ["x", 0.0, 0.0])  # not numbers
    assert not a.receive(0.1, "2", 2, [0.0, 0.0])  # wrong dimension
    assert (a.received, a.rejected) == (3, 4)
    assert a.applied_from() == {"2": 1, "5": 2} and a.last_applied("5") == 4
    t1 = a.next_event_time
    out = a.fire(t1)
    assert (out.agent, out.seq, out.t) == ("1", 2, t1) and out.x_hat == a.x
    assert a.trigger_times == [0.0, t1] and a.seq == 2
    report = a.finish(3.0)
    assert isinstance(report, AgentReport)
    assert (report.agent, report.broadcasts, report.trigger_times) == ("1", 2, [0.0, t1])
    assert (report.received, report.rejected, report.keepalives, report.psi_restarts) == (3, 4, 0, 0)
    assert report.finished_at == 3.0 and report.crashed is None
    assert report.min_inter_event == t1
    assert report.final_state == list(a.x)
    assert [p[0] for p in a.trace or []] == [0.0, 0.1, t1]


def test_the_since_saturation_record_restarts_at_each_saturated_input() -> None:
    """An unsaturated input change appends (t, x, s); a saturated one clears the record."""
    a, _ = _paired()
    a.start([0.0, 0.0, 0.0])
    for j in a.config.neighbours:
        a.receive(0.0, j, 1, [0.001, 0.0, 0.0])
    a.begin()
    assert [p[0] for p in a.since_saturation] == [0.0]
    assert a.since_saturation[0][2] == a.u_hat  # unsaturated: s = u_hat
    a.receive(0.01, "2", 2, [0.002, 0.0, 0.0])
    assert [p[0] for p in a.since_saturation] == [0.0, 0.01]
    a.receive(0.02, "2", 3, [5.0, 5.0, 5.0])  # saturates
    assert a.since_saturation == [] and a.saturated_until == 0.0
    a.receive(0.03, "2", 4, [0.002, 0.0, 0.0])  # unsaturated again: saturation ended at 0.03
    assert a.saturated_until == 0.03
    assert [p[0] for p in a.since_saturation] == [0.03]
    report = a.finish(0.5)
    assert report.saturated_until == 0.03
    assert state_at(report, 0.03) == list(a.since_saturation[0][1])


def test_restart_psi_starts_psi_again_and_replans() -> None:
    """restart_psi (rule 9): psi back to psi0, counted, and the plan computed from the new psi."""
    a, _ = _paired()
    a.start([0.5, -0.5, 0.2])
    for j in a.config.neighbours:
        a.receive(0.0, j, 1, [-0.5, 0.5, -0.2])
    a.begin()
    t1 = a.next_event_time
    a.receive(0.5 * t1, "2", 2, [-0.4, 0.4, -0.1])
    before = a.next_event_time
    old = a.law.interval
    assert a.psi != 0.5
    a.law.psi = 1e-9
    assert not a.restart_due()  # psi > 0: the invariant holds
    a.law.psi = -1e-9  # as a late firing would leave it
    assert a.restart_due()
    a.restart_psi()
    assert (a.psi, a.psi_restarts) == (0.5, 1)
    iv = a.law.interval
    assert (iv.a, iv.b, iv.c, iv.g, iv.psi0) == (old.a, old.b, old.c, old.g, 0.5)
    expected = trigger_time(iv, 0.5 * t1, 5.0)
    assert expected is not None and a.next_event_time == expected != before
    assert a.finish(2.0).psi_restarts == 1


def test_the_rules_a_shell_can_break() -> None:
    """Each misuse of the core is a ProtocolViolation naming the agent (rules 1, 4, 6, 7)."""
    a, _ = _paired()
    with pytest.raises(ProtocolViolation, match="agent 1: not running"):
        a.begin()
    with pytest.raises(ProtocolViolation, match="agent 1: not running"):
        a.receive(0.0, "2", 1, [0.0, 0.0, 0.0])
    with pytest.raises(ProtocolViolation, match=r"agent 1: x0 must be 3 finite floats"):
        a.start([0.0, 0.0])
    with pytest.raises(ProtocolViolation, match=r"agent 1: x0 must be 3 finite floats"):
        a.start([0.0, math.nan, 0.0])
    with pytest.raises(ProtocolViolation, match=r"agent 1: x0 must be 3 finite floats"):
        a.start(["a", "b", "c"])
    a.start([0.0, 0.0, 0.0])
    with pytest.raises(ProtocolViolation, match="agent 1: started twice"):
        a.start([0.0, 0.0, 0.0])
    with pytest.raises(ProtocolViolation, match="agent 1: fire before begin"):
        a.fire(0.0)
    assert not a.running
    a.begin()
    assert a.running
    a.fire(1.0)
    with pytest.raises(ProtocolViolation, match=r"agent 1: time went back from 1\.0 to 0\.5"):
        a.receive(0.5, "2", 2, [0.0, 0.0, 0.0])
    a.receive(1.0, "2", 2, [0.0, 0.0, 0.0])  # the same instant is not back
    a.finish(2.0)
    assert not a.running and a.next_event_time == math.inf
    for misuse in (lambda: a.fire(3.0), lambda: a.finish(3.0), lambda: a.restart_psi(), lambda: a.begin()):
        with pytest.raises(ProtocolViolation, match="agent 1: not running"):
            misuse()


def test_a_keepalive_before_the_law_is_counted_once_per_firing() -> None:
    """max_silence 0.01 on paper-g1: every firing before the law's own instant is a keepalive,
    counted; trigger_times never more than 0.01 apart."""
    a, _ = _paired(max_silence=0.01, t_end=0.05)
    a.start([0.5, -0.5, 0.2])
    for j in a.config.neighbours:
        a.receive(0.0, j, 1, [0.5, -0.5, 0.2])  # consensus: the law never fires
    a.begin()
    while (t := a.next_event_time) != math.inf:
        assert a.next_event_time_of_law() == math.inf
        a.fire(t)
    report = a.finish(0.05)
    assert report.keepalives == len(report.trigger_times) - 1 == 5
    assert report.trigger_times == pytest.approx([0.0, 0.01, 0.02, 0.03, 0.04, 0.05], abs=1e-15)


def test_the_input_sums_every_input_edge_of_an_agent() -> None:
    """An agent with two leader inputs: its u_hat has both -|B_il| (x_hat_i - sgn_l w_l) terms."""
    from etswarm.topology.load import topology_from_document
    from tests.helpers import paper_doc

    doc = paper_doc(leader=True)
    doc["input_edges"].append(
        {"agent": "1", "input": "w2", "weight": [[5.0, 1.0, 0.0], [1.0, 4.0, 0.5], [0.0, 0.5, 6.0]]}
    )
    topology = topology_from_document(doc, "two-inputs")
    x0 = RNG.uniform(-1, 1, 3)
    core = _core(topology, 0, x0)
    cfg = core.config
    assert len(cfg.input_weights) == 2
    nb = {j: RNG.uniform(-1, 1, 3) for j in cfg.neighbours}
    for j, v in nb.items():
        assert core.receive(0.0, j, 1, v)
    core.begin()
    np.testing.assert_allclose(core.u_hat, _u_hat(cfg, x0, nb), rtol=1e-13, atol=1e-13)
