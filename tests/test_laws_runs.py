"""The laws on whole swarms (the exact clock): grid laws fire at exactly k * h, petc's synchronous
sampling makes the outcome independent of the order of agents at one instant, a law reaches the
agents through their configuration, and a run whose inter-event times collapse ends at the event
budget naming the law, the agent and the time."""

from __future__ import annotations

import math

import numpy as np
import pytest

from etswarm.agents.config import AgentConfig, agent_config
from etswarm.coordinator.simulate import SimulationResult, simulate
from etswarm.coordinator.zeno import ZenoBudget
from etswarm.topology.initial import initial_states
from etswarm.topology.laws import parse_law
from etswarm.topology.load import load_topology, topology_from_document
from tests.helpers import paper_doc

pytestmark = pytest.mark.pure


def _run(spec: str, name: str = "paper-g1", t_end: float = 6.0, **kw: object) -> SimulationResult:
    t = load_topology(name, {"law": parse_law(spec).as_dict(), "horizon": t_end})
    return simulate(t, initial_states(t, 0), **kw)  # type: ignore[arg-type]


def test_periodic_agents_broadcast_at_every_k_h_computed_as_k_h() -> None:
    """periodic:h=0.05 on paper-g1: every agent's trigger times are exactly [k * 0.05 for k = 0..120]
    (0.05 * k, not a running sum: 0.05 added 120 times is not 6.0)."""
    r = _run("periodic:h=0.05")
    grid = [k * 0.05 for k in range(121)]
    assert all(rep.trigger_times == grid for rep in r.reports)
    assert sum([0.05] * 120) == 5.999999999999987 != grid[-1]


@pytest.mark.parametrize("name", ["paper-g1", "paper-g1-leader", "random-30"])
def test_petc_fires_only_on_the_grid(name: str) -> None:
    """petc:h=0.01: every broadcast is at some k * 0.01 exactly, and at t = 0 all broadcast."""
    r = _run("petc:h=0.01", name, 2.0)
    for rep in r.reports:
        assert rep.trigger_times[0] == 0.0
        assert all(t == round(t / 0.01) * 0.01 for t in rep.trigger_times)
        assert rep.min_inter_event is None or rep.min_inter_event >= 0.01 - 1e-15
    assert len(r.broadcasts) < 200 * len(r.reports)  # not every instant: the condition decides


def _reordered(order: list[int]) -> tuple[object, np.ndarray]:
    """paper-g1 with its agents listed in another order (the same edges, so the same arithmetic),
    and the same x0 per agent id."""
    doc = paper_doc()
    ids = list(doc["agents"])
    doc["agents"] = [ids[k] for k in order]
    doc["law"] = {"kind": "petc", "h": 0.01}
    t = topology_from_document(doc, "reordered")
    x0 = initial_states(load_topology("paper-g1"), 0)
    return t, x0[order]


def test_petc_does_not_depend_on_the_order_of_agents_at_one_instant() -> None:
    """The sequencer fires the agents of one instant in file order and delivers each broadcast at
    once; with the agents listed in reverse, each agent's trigger times are still the same floats
    (each instant is decided on what was received before it), though many instants see a
    neighbour's broadcast of the same instant applied before the agent decides."""
    runs = {}
    for order in ([0, 1, 2, 3, 4], [4, 3, 2, 1, 0], [2, 0, 4, 1, 3]):
        t, x0 = _reordered(order)
        r = simulate(t, x0)  # type: ignore[arg-type]
        runs[tuple(order)] = {rep.agent: rep.trigger_times for rep in r.reports}
    first = runs[(0, 1, 2, 3, 4)]
    assert all(times == first for times in runs.values())
    shared = 0  # instants at which two neighbours both broadcast: one is applied before the other decides
    t, _ = _reordered([0, 1, 2, 3, 4])
    for e in t.edges:  # type: ignore[attr-defined]
        a, b = t.agents[e.i], t.agents[e.j]  # type: ignore[attr-defined]
        shared += len(set(first[a][1:]) & set(first[b][1:]))
    assert shared > 50


@pytest.mark.source_only
def test_deciding_on_a_copy_of_the_same_instant_would_make_the_order_matter(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    """The control: a petc that decides at k h on the interval opened by a copy applied at k h
    itself counts differently with the agents in another order (so the test above can fail)."""
    import etswarm.agents.core
    from etswarm.agents.laws import registry
    from etswarm.agents.laws.petc import PetcLaw

    class AfterTheCopy(PetcLaw):
        """Instants before t_ref decided on the closing interval; the one at t_ref left to the plan,
        on whatever the agent holds when it is asked (copies of that instant included)."""

        def start_interval(self, t_ref: float, a: float, b: float, c: float, g: float) -> None:
            if self.opened and self.pending == math.inf and self.next_k * self.h < t_ref:
                k = self.holds_from(self.next_k)
                if k >= 0 and k * self.h < t_ref:
                    self.pending, self.next_k = k * self.h, k + 1
                else:
                    while self.next_k * self.h < t_ref:
                        self.next_k += 1
            self.t_ref, self.opened = t_ref, True
            self.set_condition(a, b, c, g)

    def make(config: AgentConfig) -> object:
        if config.law.kind != "petc":
            return registry.make_law(config)
        return AfterTheCopy(config.law.value("h"), config.gain)

    monkeypatch.setattr(etswarm.agents.core, "make_law", make)
    counts = []
    for order in ([0, 1, 2, 3, 4], [4, 3, 2, 1, 0]):
        t, x0 = _reordered(order)
        counts.append(len(simulate(t, x0).broadcasts))  # type: ignore[arg-type]
    assert counts[0] != counts[1]


def test_the_agents_receive_the_law_with_their_configuration() -> None:
    """agent_config carries the topology's law; to_dict/from_dict keep it exactly."""
    t = load_topology("paper-g1", {"law": parse_law("threshold:c0=0.01,c1=0.5,alpha=0.3").as_dict()})
    cfg = agent_config(t, 2)
    assert cfg.law == parse_law("threshold:c0=0.01,c1=0.5,alpha=0.3")
    assert cfg.to_dict()["law"] == {"kind": "threshold", "c0": 0.01, "c1": 0.5, "alpha": 0.3}
    assert AgentConfig.from_dict(cfg.to_dict()) == cfg
    bad = {**cfg.to_dict(), "law": {"kind": "threshold", "c0": 0.01, "c1": 0.5, "alpha": 0.0}}
    with pytest.raises(ValueError, match="alpha must be > 0"):
        AgentConfig.from_dict(bad)


@pytest.mark.parametrize(
    ("spec", "broadcasts"),
    [("dynamic", 479), ("static", 1934), ("threshold:c0=0,c1=0.5,alpha=0.5", 218),
     ("periodic:h=0.05", 605), ("petc:h=0.01", 1512)],
)  # fmt: skip
def test_each_law_on_the_papers_network(spec: str, broadcasts: int) -> None:
    """paper-g1, x0 seed 0, to t = 6: the broadcasts of each law (pinned: docs/laws.md reports them),
    and each converges (periodic sampling at h = 0.05 stays at an error of 0.022: issue 26)."""
    from etswarm.coordinator.summary import build_summary

    r = _run(spec)
    s = build_summary(r.topology, "exact", 6.0, r.reports)
    assert s["total_broadcasts"] == broadcasts
    assert s["law"] == parse_law(spec).as_dict()
    limit = 0.03 if spec.startswith("periodic") else 0.02
    assert s["consensus_error"] < limit


def test_a_collapsing_threshold_ends_at_the_budget_naming_the_law_the_agent_and_the_time() -> None:
    """threshold:c0=0,c1=0.5,alpha=5 on paper-g1 shrinks faster than the network converges: the run
    ends at the event budget with a ZenoBudget naming the law, the agent that fired most and the
    sim time after which half of its broadcasts came, its inter-event times by then below 1e-5 s."""
    with pytest.raises(ZenoBudget) as info:
        _run("threshold:c0=0,c1=0.5,alpha=5", max_events=100_000)
    z = info.value
    assert z.law == "threshold:c0=0,c1=0.5,alpha=5" and z.budget == 100_000
    assert z.agent == "4" and z.broadcasts > 30_000
    assert z.t_collapse is not None and 3.0 < z.t_collapse < z.t_reached < 4.0
    assert z.last_gap is not None and z.last_gap < 1e-4
    line = str(z)
    assert "\n" not in line and line.startswith("threshold:c0=0,c1=0.5,alpha=5: more than 100000 events")
    assert "agent '4' fired" in line and "Zeno" in line
