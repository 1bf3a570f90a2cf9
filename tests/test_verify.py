"""The count proof (recorder/verify.py) and the rules that bound what one member can claim:
gaps, repeats, counts, a huge claimed count in bounded time and memory, the fault-record
bounds, the summary rule the coordinator and the recorder share, the coordinator's cross-check."""

from __future__ import annotations

import time
import tracemalloc
from types import SimpleNamespace
from typing import Any

import pytest
from hypothesis import given, settings

from etswarm.agents.acceptance import REPORT_LEAD_S, come, refuse_summary
from etswarm.coordinator.summary import cross_check
from etswarm.recorder.verify import FaultClaims, crashes_of, first_missing, neighbours_of, verify_counts
from tests.strategies import recorded_counts

pytestmark = pytest.mark.pure


def _one(seqs: list[int], sent: int | None) -> dict[str, Any]:
    v = verify_counts(["1"], {"1": seqs}, {} if sent is None else {"1": sent})
    row: dict[str, Any] = v["agents"]["1"]
    assert v["ok"] == row["ok"]
    return {**row, "disagreement": v["disagreement"]}


# -- verify_counts -------------------------------------------------------------------------------
def test_exactly_one_to_n_in_any_order_is_verified() -> None:
    row = _one([3, 1, 2, 4], 4)
    assert row["ok"] and row["missing"] == 0 and row["missing_seqs"] == [] and row["repeated"] == 0
    assert row["disagreement"] is None


def test_a_gap_is_counted_listed_and_named() -> None:
    row = _one([1, 2, 4, 6], 6)
    assert not row["ok"] and row["missing"] == 2 and row["missing_seqs"] == [3, 5]
    assert row["disagreement"] == "agent '1': 4 recorded, 6 sent (2 missing)"


def test_a_repeat_fails_even_when_the_count_matches() -> None:
    row = _one([1, 2, 2], 3)
    assert not row["ok"] and row["recorded"] == row["sent"] == 3
    assert row["repeated"] == 1 and row["missing_seqs"] == [3]


def test_a_seq_above_the_count_fails_even_when_the_count_matches() -> None:
    row = _one([1, 2, 5], 3)
    assert not row["ok"] and row["above_sent"] == 1 and row["missing_seqs"] == [3]
    assert "1 above its count" in row["disagreement"]


def test_an_agent_without_a_summary_is_not_verified() -> None:
    row = _one([1, 2], None)
    assert not row["ok"] and row["sent"] is None
    assert row["disagreement"] == "agent '1': 2 recorded, no summary"


def test_totals_and_the_members_named() -> None:
    agents = [str(k) for k in range(1, 9)]
    seqs = {a: [1, 2, 3] for a in agents}
    sent = {a: 3 for a in agents} | {"2": 4, "4": 4, "5": 2, "6": 9, "7": 1, "8": 5}
    v = verify_counts(agents, seqs, sent)
    assert not v["ok"] and v["recorded_broadcasts"] == 24 and v["sent_broadcasts"] == 31
    assert v["disagreement"].startswith("agent '2': 3 recorded, 4 sent (1 missing); agent '4'")
    assert v["disagreement"].endswith("; and 1 more")
    assert [a for a in agents if not v["agents"][a]["ok"]] == ["2", "4", "5", "6", "7", "8"]


def test_a_huge_claimed_count_is_verified_in_bounded_time_and_memory() -> None:
    """A summary claiming 2^32 - 1 broadcasts: 1..N is never built (it would take 2.2 GB)."""
    n = 2**32 - 1
    tracemalloc.start()
    started = time.monotonic()
    try:
        v = verify_counts(["1", "2"], {"1": [1, 2, 3], "2": [1]}, {"1": n, "2": 1})
        _, peak = tracemalloc.get_traced_memory()
    finally:
        tracemalloc.stop()
    assert time.monotonic() - started < 1.0 and peak < 1 << 20
    row = v["agents"]["1"]
    assert not v["ok"] and row["missing"] == n - 3 and row["missing_seqs"] == list(range(4, 24))
    assert v["agents"]["2"]["ok"] and v["disagreement"].startswith("agent '1': 3 recorded, 4294967295 sent")
    assert "agent '2'" not in v["disagreement"]


def test_first_missing_stops_after_what_was_recorded() -> None:
    assert first_missing(set(range(1, 1001)), 10**18, 3) == [1001, 1002, 1003]
    assert first_missing({2, 3}, 3) == [1] and first_missing(set(), 0) == []


@settings(max_examples=300, deadline=None)
@given(recorded_counts())
def test_verified_means_every_agent_recorded_exactly_what_it_sent(
    case: tuple[list[str], dict[str, list[int]], dict[str, int]],
) -> None:
    """The property: ok implies recorded == sent and seqs == 1..sent for every agent (and the
    totals agree); and every count agrees with a plain oracle that builds 1..sent."""
    agents, seqs, sent = case
    v = verify_counts(agents, seqs, sent)
    exact = {a: a in sent and sorted(seqs[a]) == list(range(1, sent[a] + 1)) for a in agents}
    assert v["ok"] == all(exact.values())
    if v["ok"]:
        assert v["recorded_broadcasts"] == v["sent_broadcasts"] == sum(sent.values())
        for a in agents:
            assert v["agents"][a]["recorded"] == v["agents"][a]["sent"] == sent[a] == len(seqs[a])
    else:
        named = v["disagreement"]
        assert named and any(f"agent '{a}'" in named for a in agents if not exact[a])
    for a in agents:
        row, n = v["agents"][a], sent.get(a, 0)
        missing = sorted(set(range(1, n + 1)) - set(seqs[a]))
        assert row["ok"] == exact[a] and row["missing"] == len(missing)
        assert row["missing_seqs"] == missing[:20]
        assert row["repeated"] == len(seqs[a]) - len(set(seqs[a]))
        assert row["above_sent"] == len({s for s in seqs[a] if s > n})


# -- fault records: the receiver's claims, bounded -------------------------------------------------
NEAR = {"1": frozenset({"2", "3"}), "2": frozenset({"1"}), "3": frozenset({"1"})}


def _claims() -> FaultClaims:
    return FaultClaims(NEAR, {"3": 1.5}, t_end=4.0)


def _try(c: FaultClaims, receiver: str, kind: str, sender: str | None, seq: int, t: float = 1.0,
         t_apply: float | None = None) -> str | None:  # fmt: skip
    why = c.refuse(receiver, kind, sender, seq, t, t_apply)
    if why is None:
        c.take(receiver, kind, sender, seq)
    return why


@pytest.mark.parametrize(
    ("record", "needle"),
    [
        (("9", "drop", "1", 2), "not an agent of the run"),
        (("1", "drop", "9", 2), "not a neighbour of '1'"),
        (("2", "drop", "3", 2), "not a neighbour of '2'"),
        (("1", "drop", None, 2), "not a neighbour"),
        (("1", "drop", "2", 1), "the initial broadcast is never faulted"),
        (("1", "drop", "2", 2, 4.5), "after the horizon"),
        (("1", "drop", "2", 2, 1.0, 2.0), "drop record with an apply time"),
        (("1", "delay", "2", 2, 1.0, None), "not at or after its stamp"),
        (("1", "delay", "2", 2, 1.0, 0.5), "not at or after its stamp"),
        (("1", "stale", "2", 2), "never claimed delayed"),
        (("1", "crash", None, 0, 2.0), "which the fault plan does not crash"),
        (("3", "crash", None, 0, 1.0), "outside [1.5, 4.0]"),
    ],
)
def test_a_claim_no_inbox_can_make_is_refused(record: tuple[Any, ...], needle: str) -> None:
    why = _try(_claims(), *record)
    assert why is not None and needle in why


def test_each_copy_has_one_fate_and_a_crashed_receiver_claims_nothing_more() -> None:
    c = _claims()
    assert _try(c, "1", "drop", "2", 2) is None
    assert "claimed drop already" in (_try(c, "1", "drop", "2", 2) or "")
    assert "claimed drop already" in (_try(c, "1", "delay", "2", 2, 1.0, 1.5) or "")
    assert _try(c, "1", "delay", "2", 3, 1.0, 1.5) is None
    assert _try(c, "1", "stale", "2", 3) is None  # a held copy overtaken: delayed, then stale
    assert "claimed stale already" in (_try(c, "1", "stale", "2", 3) or "")
    assert _try(c, "2", "drop", "1", 2) is None  # another receiver's own copy
    assert _try(c, "3", "crash", None, 0, 1.5) is None
    assert "after its crash" in (_try(c, "3", "crash", None, 0, 1.5) or "")
    assert "after its crash" in (_try(c, "3", "drop", "1", 4) or "")
    assert c.taken == 5


def test_twenty_thousand_forged_drops_claim_at_most_one_per_copy() -> None:
    """A receiver flooding its own fault key: per sender, at most one drop per seq, so never more
    drops than copies that sender sent (the caller holds back seqs not recorded yet)."""
    c = _claims()
    taken = sum(_try(c, "1", "drop", "2", 2 + k % 50) is None for k in range(20_000))
    assert taken == 50 == c.taken


def test_the_run_description_gives_neighbours_and_crashes() -> None:
    topology = {"edges": [{"between": [1, 2]}, {"between": ["2", "3"]}, {"between": ["3", "x"]}, "junk"]}
    assert neighbours_of(["1", "2", "3"], topology) == {
        "1": frozenset({"2"}), "2": frozenset({"1", "3"}), "3": frozenset({"2"}),
    }  # fmt: skip
    assert neighbours_of(["1"], None) == {"1": frozenset()}
    plan = {"agents": [{"agent": "5", "crash": 2}, {"agent": "3", "pause": [1.0, 0.5]}, 7]}
    assert crashes_of(plan) == {"5": 2.0} and crashes_of(None) == {}


# -- the summary rule the coordinator and the recorder share --------------------------------------
def _summary(**fields: Any) -> Any:
    base = {"broadcasts": 2, "trigger_times": [0.0, 0.5], "final_state": [0.0, 1.0, 2.0],
            "since_saturation": [[0.1, 1.0, 2.0, 3.0, 0.5, 0.5, 0.5]], "crashed": None}  # fmt: skip
    return SimpleNamespace(**{**base, **fields})


def _judge(msg: Any, **kw: Any) -> str | None:
    args: dict[str, Any] = {"dimension": 3, "t_end": 6.0, "taken": False, "stopped": True,
                            "crash_at": None, "crash_due": False, **kw}  # fmt: skip
    return refuse_summary(msg, **args)


@pytest.mark.parametrize(
    ("msg", "kw", "needle"),
    [
        (_summary(), {"taken": True}, "a second summary"),
        (_summary(final_state=[0.0]), {}, "final_state has 1 entries, the network has d = 3"),
        (_summary(broadcasts=2**32 - 1), {}, "4294967295 broadcasts but 2 trigger times"),
        (_summary(since_saturation=[[0.1, 1.0]]), {}, "since_saturation row 0 has 2 entries"),
        (_summary(), {"stopped": False}, "a summary before the stop"),
        (_summary(crashed=2.0), {}, "the fault plan crashes no such agent"),
        (_summary(crashed=1.0), {"crash_at": 2.0, "crash_due": True}, "outside [2.0, 6.0]"),
        (_summary(crashed=2.0), {"crash_at": 2.0, "stopped": False}, "before its crash is due"),
    ],
)
def test_a_summary_out_of_turn_or_out_of_shape_is_refused(msg: Any, kw: dict[str, Any], needle: str) -> None:
    why = _judge(msg, **kw)
    assert why is not None and needle in why


def test_a_summary_is_taken_after_the_stop_and_a_due_crash_before_it() -> None:
    assert _judge(_summary()) is None
    assert _judge(_summary(crashed=2.0), crash_at=2.0, crash_due=True, stopped=False) is None
    assert _judge(_summary(final_state=[1.0], since_saturation=[]), dimension=None) is None


def test_real_time_comes_by_the_wall_clock_with_a_lead_for_clock_offsets() -> None:
    assert not come(3.0, t0=None, speed=1.0, wall=1e9)  # not started
    assert come(3.0, t0=100.0, speed=2.0, wall=101.5 - REPORT_LEAD_S)
    assert not come(3.0, t0=100.0, speed=2.0, wall=101.4 - REPORT_LEAD_S)


# -- the coordinator holds the recorder's verdict against the summaries it took --------------------
def _report(sent: dict[str, int]) -> dict[str, Any]:
    agents = list(sent)
    report = verify_counts(agents, {a: list(range(1, n + 1)) for a, n in sent.items()}, sent)
    return {**report, "rejected": 0, "complete": True, "recording": "r.mcap"}


def test_the_same_counts_stay_verified() -> None:
    report = _report({"1": 3, "2": 4})
    cross_check(report, {"1": 3, "2": 4}, ["1", "2"])
    assert report["ok"] and report["disagreement"] is None


def test_a_summary_the_coordinator_took_but_the_recorder_did_not_fails_naming_the_member() -> None:
    """The reviewer's case: the recorder verified 479 against agent 1's last summary, the
    coordinator took a forged first one of 384: ok must not survive."""
    report = _report({"1": 479, "2": 4})
    cross_check(report, {"1": 384, "2": 4}, ["1", "2"])
    assert report["ok"] is False
    assert report["disagreement"] == (
        "agent '1': the recorder verified 479 sent, the coordinator took a summary of 384; "
        "483 broadcasts recorded, 388 sent by the agents"
    )


def test_a_verdict_whose_rows_or_totals_disagree_is_not_ok() -> None:
    report = _report({"1": 3})
    report["agents"]["1"]["ok"] = False
    cross_check(report, {"1": 3}, ["1"])
    assert report["ok"] is False and "agent '1': its row is not verified" in report["disagreement"]
    report = _report({"1": 3})
    report["recorded_broadcasts"] = 2
    cross_check(report, {"1": 3}, ["1"])
    assert report["ok"] is False and report["disagreement"] == "2 broadcasts recorded, 3 sent by the agents"
    report = {**_report({"1": 3}), "ok": False, "disagreement": "agent '1': 2 recorded, 3 sent (1 missing)"}
    cross_check(report, {"1": 3, "2": 1}, ["1", "2"])
    assert report["disagreement"] == (
        "agent '1': 2 recorded, 3 sent (1 missing); agent '2': the recorder verified None sent, the "
        "coordinator took a summary of 1; 3 broadcasts recorded, 4 sent by the agents"
    )
