"""Small rules pinned to the letter: the summary rule's every refusal and its crash window, the
coordinator's cross-check of the recorder, nearest-rank percentiles of an odd count, a delay's
draw and a drop exactly at its draw."""

from __future__ import annotations

import math
from types import SimpleNamespace
from typing import Any

import pytest

from etswarm.agents.acceptance import refuse_summary
from etswarm.coordinator.summary import cross_check, percentiles
from etswarm.faults.plan import Delay, FaultPlan, LinkRule, uniform_draw

pytestmark = pytest.mark.pure


def _summary(**fields: Any) -> Any:
    base = {"broadcasts": 2, "trigger_times": [0.0, 0.5], "final_state": [0.0, 1.0],
            "since_saturation": [[0.1, 1.0, 2.0, 0.5, 0.5]], "crashed": None}  # fmt: skip
    return SimpleNamespace(**{**base, **fields})


def _why(msg: Any, **kw: Any) -> str | None:
    args: dict[str, Any] = {"dimension": 2, "t_end": 6.0, "taken": False, "stopped": True, "crash_at": None,
                            "crash_due": True, **kw}  # fmt: skip
    return refuse_summary(msg, **args)


@pytest.mark.parametrize(
    ("fields", "kw", "why"),
    [
        ({}, {"taken": True}, "a second summary of this agent (the first one taken counts)"),
        ({}, {"stopped": False}, "a summary before the stop (only a crash is reported earlier)"),
        ({"crashed": 2.0}, {}, "a crash summary, but the fault plan crashes no such agent"),
        ({"crashed": 2.0}, {"crash_at": 2.0, "crash_due": False}, "a crash summary before its crash is due"),
        ({"crashed": 1.5}, {"crash_at": 2.0}, "crash time 1.5 outside [2.0, 6.0]"),
        ({"crashed": 6.5}, {"crash_at": 2.0}, "crash time 6.5 outside [2.0, 6.0]"),
        ({"final_state": [0.0]}, {}, "final_state has 1 entries, the network has d = 2"),
        ({"trigger_times": [0.0]}, {}, "2 broadcasts but 1 trigger times"),
        (
            {"since_saturation": [[0.1, 1.0, 2.0, 0.5]]},
            {},
            "since_saturation row 0 has 4 entries, not 1 + 2 d = 5",
        ),
    ],
)
def test_each_summary_refusal_is_its_sentence(fields: dict[str, Any], kw: dict[str, Any], why: str) -> None:
    """The reason the coordinator and the recorder log, word for word."""
    assert _why(_summary(**fields), **kw) == why


@pytest.mark.parametrize("crashed", [2.0, 4.0, 6.0])
def test_the_crash_window_is_closed_at_both_ends(crashed: float) -> None:
    """A crash summary at the planned time, or as late as the horizon, is taken."""
    assert _why(_summary(crashed=crashed), crash_at=2.0) is None


def _report(**fields: Any) -> dict[str, Any]:
    rows = {"1": {"sent": 3, "ok": True}, "2": {"sent": 4, "ok": True}}
    return {"ok": True, "recorded_broadcasts": 7, "agents": rows, **fields}


def test_a_verdict_that_was_not_ok_keeps_a_reason() -> None:
    """A recorder's report that is not ok and says nothing why gets "the recorder's verdict"."""
    report = _report(ok=False)
    cross_check(report, {"1": 3, "2": 4}, ["1", "2"])
    assert report["ok"] is False and report["disagreement"] == "the recorder's verdict"


def test_an_agent_without_a_summary_counts_nothing_in_the_total() -> None:
    """Agent 2's summary never came: its row disagrees, and the total sent is agent 1's alone."""
    report = _report()
    cross_check(report, {"1": 3}, ["1", "2"])
    assert report["disagreement"] == (
        "agent '2': the recorder verified 4 sent, the coordinator took a summary of None; "
        "7 broadcasts recorded, 3 sent by the agents"
    )


def test_the_disagreement_is_cut_to_2000_characters() -> None:
    """Many members at fault: one line, at most 2000 characters."""
    agents = [f"agent-with-a-long-name-{k:04d}" for k in range(200)]
    report = {"ok": True, "recorded_broadcasts": 0, "agents": {a: {"sent": 1, "ok": True} for a in agents}}
    cross_check(report, dict.fromkeys(agents, 2), agents)
    assert len(report["disagreement"]) == 2000 and "\n" not in report["disagreement"]


def test_the_median_of_an_odd_count_is_the_middle_one() -> None:
    """p50 of 3, 5 and 7 values is the middle value (nearest rank, (n - 1) // 2)."""
    assert percentiles([3.0, 1.0, 2.0])["p50"] == 2.0
    assert percentiles([5.0, 4.0, 3.0, 2.0, 1.0])["p50"] == 3.0
    assert percentiles([float(v) for v in range(7)])["p50"] == 3.0


@pytest.mark.parametrize("u", [0.0, 0.3, 0.999])
def test_a_constant_delay_draws_its_constant(u: float) -> None:
    """Delay.draw for every kind, at any u: the constant, the uniform's formula, the exponential's."""
    assert Delay("constant", 0.25).draw(u) == 0.25
    assert Delay("uniform", 0.1, 0.5).draw(u) == 0.1 + 0.4 * u
    assert Delay("exponential", 0.2).draw(u) >= 0.0


def test_a_drop_probability_equal_to_the_draw_delivers() -> None:
    """Dropped when the draw is below drop (strictly): drop equal to the copy's draw delivers it,
    the next float above drops it."""
    u = uniform_draw(9, "drop", "1", "2", 5)
    at = FaultPlan(seed=9, links=(LinkRule(None, None, drop=u),))
    assert at.fate("1", "2", 5, 1.0) == 0.0
    above = FaultPlan(seed=9, links=(LinkRule(None, None, drop=math.nextafter(u, 1.0)),))
    assert above.fate("1", "2", 5, 1.0) is None


def test_a_delivery_plan_without_a_sender_names_no_agent() -> None:
    """A deliver plan whose next_sender is missing is refused whatever the agents are called."""
    from etswarm.bus.answers import decode_answer
    from etswarm.bus.wire import Answer

    msg = Answer(cause="state", cause_agent="a", cause_seq=2, t_next=1.0, next_kind="deliver",
                 next_sender=None, next_seq=3, wall=0.0)  # fmt: skip
    for name in ("XXXX", "XX", "x", "none", "None"):
        assert decode_answer(msg, {"a": 0, name: 1}) is None
