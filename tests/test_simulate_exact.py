"""The exact clock's own bookkeeping: its result's fields, the event budget it hands the sequencer,
the links table row by row against the event log, and the copies it delays or finds stale."""

from __future__ import annotations

import numpy as np
import pytest

from etswarm.coordinator.sequencer import EventBudgetExceeded
from etswarm.coordinator.simulate import link_rows, simulate
from etswarm.coordinator.zeno import ZenoBudget
from etswarm.faults.plan import Delay, FaultPlan, LinkRule
from etswarm.topology import load_topology
from etswarm.topology.initial import initial_states

pytestmark = pytest.mark.pure

PAPER = load_topology("paper-g1")


def test_the_result_holds_its_inputs() -> None:
    """x0 as float64 (from a list too), the horizon (the topology's when none is given), no traces."""
    x0 = initial_states(PAPER, 3).tolist()
    r = simulate(PAPER, np.array(x0), 0.5)
    assert r.x0.dtype == np.float64 and r.x0.tolist() == x0
    assert r.t_end == 0.5 and r.topology is PAPER and r.traces == []
    assert [rep.finished_at for rep in r.reports] == [0.5] * 5
    full = simulate(PAPER, np.array(x0))
    assert full.t_end == 6.0 and [rep.finished_at for rep in full.reports] == [6.0] * 5
    assert r.delayed_applied == [] and r.stale == []


def test_the_event_budget_reaches_the_sequencer() -> None:
    """max_events 40: paper-g1 needs more in 1 s, so the run stops, saying where it had got to, which
    law ran and which agent fired most (coordinator/zeno.py)."""
    with pytest.raises(
        EventBudgetExceeded, match=r"^dynamic: more than 40 events before t = 1 \(the run had reached t = "
    ) as info:
        simulate(PAPER, initial_states(PAPER, 0), 1.0, max_events=40)
    assert isinstance(info.value, ZenoBudget)
    assert (info.value.law, info.value.agent, info.value.budget) == ("dynamic", "3", 40)
    r = simulate(PAPER, initial_states(PAPER, 0), 0.25)
    n = len(r.broadcasts) - PAPER.n  # the firings after the initial broadcasts: one event each
    assert n > 5
    assert simulate(PAPER, initial_states(PAPER, 0), 0.25, max_events=n).broadcasts == r.broadcasts
    with pytest.raises(EventBudgetExceeded):
        simulate(PAPER, initial_states(PAPER, 0), 0.25, max_events=n - 1)


def test_the_links_table_counts_each_directed_link_from_the_log() -> None:
    """A constant 0.3 s delay on 1 -> 2 only: every row's counts from the event log and the horizon."""
    d = 0.3
    plan = FaultPlan(links=(LinkRule(frozenset({"1"}), frozenset({"2"}), delay=Delay("constant", d)),))
    t_end = 1.0
    r = simulate(PAPER, initial_states(PAPER, 0), t_end, faults=plan)
    sent = {a: sum(b.agent == a for b in r.broadcasts) for a in PAPER.agents}
    times_1 = [b.t for b in r.broadcasts if b.agent == "1"]
    order = [(PAPER.agents[e.i], PAPER.agents[e.j]) for e in PAPER.edges]
    assert [(row["from"], row["to"]) for row in r.links] == [p for a, b in order for p in ((a, b), (b, a))]
    for row in r.links:
        assert row["sent"] == sent[row["from"]]
        if (row["from"], row["to"]) == ("1", "2"):
            arrived = [t for t in times_1[1:] if t + d <= t_end]
            assert row["delayed"] == len(times_1) - 1
            assert row["delivered"] == 1 + len(arrived) - row["stale"]
            assert row["dropped"] == 0
        else:
            assert (row["delivered"], row["dropped"], row["delayed"], row["stale"]) == (row["sent"], 0, 0, 0)
    assert [(q, rc, s) for _, rc, s, q in r.delayed_applied] == [
        (q, "2", "1") for q in range(2, 2 + len(r.delayed_applied))
    ]


def test_link_rows_default_to_zero_for_what_was_never_counted() -> None:
    """A receiver or sender missing from the counts (nothing reported) gives zeros, not an error."""
    rows = link_rows(PAPER, {"1": 4}, {"2": {"1": {"delivered": 3, "dropped": 1}}})
    first, back = rows[0], rows[1]
    assert first == {
        "from": "1",
        "to": "2",
        "sent": 4,
        "delivered": 3,
        "dropped": 1,
        "delayed": 0,
        "stale": 0,
    }
    assert back == {"from": "2", "to": "1", "sent": 0, "delivered": 0, "dropped": 0, "delayed": 0, "stale": 0}
    assert len(rows) == 2 * len(PAPER.edges)


def test_a_horizon_past_the_topologys_is_run_to_the_end() -> None:
    """t_end 7 on paper-g1 (horizon 6): the agents plan up to 7, and fire after 6."""
    r = simulate(PAPER, initial_states(PAPER, 0), 7.0)
    assert 6.0 < max(b.t for b in r.broadcasts) <= 7.0
    assert [rep.finished_at for rep in r.reports] == [7.0] * 5


def test_integer_initial_states_are_kept_as_floats() -> None:
    """x0 given as integers: the result's x0 is float64 all the same."""
    x0 = np.array([[1, 0, 0], [0, 1, 0], [0, 0, 1], [-1, 0, 0], [0, -1, 0]])
    r = simulate(PAPER, x0, 0.1)
    assert r.x0.dtype == np.float64 and r.x0.tolist() == x0.astype(float).tolist()
