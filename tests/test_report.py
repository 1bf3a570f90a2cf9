"""An agent's report and a link's counts are plain classes: equal by value, shown by field."""

from __future__ import annotations

import pytest

from etswarm.agents.report import AgentReport
from etswarm.faults.inbox import HeldCopy, LinkCounts

pytestmark = pytest.mark.pure


def _report(**change: object) -> AgentReport:
    fields: dict[str, object] = dict(
        agent="1", broadcasts=3, trigger_times=[0.0, 0.5, 1.0], final_state=[0.1, 0.2], psi=0.4,
        saturated_until=0.25, rejected=1, received=7, keepalives=2, psi_restarts=0, finished_at=2.0,
        since_saturation=[(0.25, (0.1, 0.2), (0.0, 0.5))], crashed=None,
    )  # fmt: skip
    fields.update(change)
    return AgentReport(**fields)  # type: ignore[arg-type]


def test_reports_are_equal_exactly_when_every_field_is() -> None:
    """Two reports of the same values are equal; a change in any one field makes them differ."""
    assert _report() == _report()
    changed = {
        "agent": "2", "broadcasts": 4, "trigger_times": [0.0], "final_state": [0.1, 0.3], "psi": 0.5,
        "saturated_until": 0.0, "rejected": 0, "received": 8, "keepalives": 0, "psi_restarts": 1,
        "finished_at": 1.5, "since_saturation": [], "crashed": 1.5,
    }  # fmt: skip
    assert set(changed) == set(AgentReport.FIELDS)
    for name, value in changed.items():
        assert _report(**{name: value}) != _report(), name
    assert _report() != ("1", 3)  # nor equal to anything that is not a report


def test_a_report_defaults_and_repr_name_every_field() -> None:
    """The optional fields default as the summary's do; the repr shows each field by name."""
    bare = AgentReport("1", 0, [], [0.0], 0.5, 0.0, 0, 0)
    assert (bare.keepalives, bare.psi_restarts, bare.finished_at, bare.since_saturation, bare.crashed) == (
        0, 0, 0.0, [], None)  # fmt: skip
    assert AgentReport("2", 0, [], [0.0], 0.5, 0.0, 0, 0).since_saturation is not bare.since_saturation
    text = repr(_report())
    assert text.startswith("AgentReport(agent='1', broadcasts=3, ") and text.endswith("crashed=None)")
    assert all(f"{name}=" in text for name in AgentReport.FIELDS)


def test_link_counts_compare_and_show_by_value() -> None:
    """LinkCounts are equal by their three counts and say them; held copies order as tuples."""
    assert LinkCounts() == LinkCounts(0, 0, 0) and LinkCounts(1, 2, 3) == LinkCounts(1, 2, 3)
    assert LinkCounts(1, 0, 0) != LinkCounts() and LinkCounts(0, 1, 0) != LinkCounts()
    assert LinkCounts(0, 0, 1) != LinkCounts() and LinkCounts() != (0, 0, 0)
    assert repr(LinkCounts(1, 2, 3)) == "LinkCounts(dropped=1, delayed=2, stale=3)"
    early, late = HeldCopy(1.0, 2, 5, "c", 0.5, (0.0,)), HeldCopy(1.0, 3, 1, "d", 0.5, (0.0,))
    assert sorted([late, early]) == [early, late]  # at one apply time, by the sender's rank
