"""Key expressions and wire messages: exact round trips, and every bad payload refused."""

from __future__ import annotations

import math

import msgpack
import pytest
from hypothesis import given
from hypothesis import strategies as st

from etswarm.bus.keys import RunKeys, check_chunk, key_matches
from etswarm.bus.messages import (
    BadMessage,
    ControlMsg,
    GrantMsg,
    PlanMsg,
    ReportMsg,
    StateMsg,
    decode,
    encode,
)

pytestmark = pytest.mark.pure


def test_keys_put_the_sender_in_the_key() -> None:
    """Every per-agent key names the agent; the one parser reads every key of the run back."""
    k = RunKeys("r1")
    assert k.state("3") == "etswarm/r1/agent/3/state"
    assert k.clock("3") == "etswarm/r1/clock/3"
    assert k.parse(k.plan("a-b")) == ("plan", "a-b", None)
    assert k.parse(k.fault("2")) == ("fault", "2", None)
    assert k.parse(k.alive("agent", "7")) == ("alive", "7", "agent")
    assert k.parse(k.clock("4")) == ("clock", "4", None)
    assert k.parse(k.control) == ("control", None, None)
    assert k.parse(k.recorder_report) == ("report", None, None)
    assert k.parse("etswarm/other/agent/3/state") is None
    assert k.parse("etswarm/r1/agent/3/state/extra") is None
    assert k.parse("etswarm/r1/agent/3/bogus") is None


@pytest.mark.parametrize("bad", ["a/b", "x*", "$x", "a b", "", "q?", "h#"])
def test_ids_that_would_break_a_key_expression_are_refused(bad: str) -> None:
    """An id with a separator, wildcard or selector character cannot name a key chunk."""
    with pytest.raises(ValueError, match="cannot be used in a key expression"):
        check_chunk("agent id", bad)


@pytest.mark.parametrize(
    ("pattern", "key", "expected"),
    [
        ("a/*/c", "a/b/c", True),
        ("a/*/c", "a/b/x/c", False),
        ("a/**", "a/b/x/c", True),
        ("a/**/c", "a/c", True),
        ("a/b", "a/b/c", False),
    ],
)
def test_memory_bus_matches_like_zenoh(pattern: str, key: str, expected: bool) -> None:
    """The MemoryBus matcher follows zenoh's * (one chunk) and ** (any chunks)."""
    assert key_matches(pattern, key) is expected


@given(
    st.integers(1, 2**32 - 1),
    st.floats(0, 1e6, allow_nan=False),
    st.lists(st.floats(allow_nan=False, allow_infinity=False), min_size=1, max_size=6),
)
def test_state_round_trips_bit_for_bit(seq: int, t: float, x_hat: list[float]) -> None:
    """msgpack carries doubles exactly: what was broadcast is what arrives."""
    msg = StateMsg(seq=seq, t=t, x_hat=x_hat, wall=1.5)
    back = decode(StateMsg, encode(msg))
    assert back == msg
    assert [math.copysign(1, v) for v in back.x_hat] == [math.copysign(1, v) for v in x_hat]


@pytest.mark.parametrize(
    "payload",
    [
        b"\xc1",  # never valid msgpack
        b"\x93\x01\x02",  # truncated array
        msgpack.packb([1, 2, 3]),
        msgpack.packb({"seq": 1}),
        msgpack.packb({"seq": 0, "t": 0.0, "x_hat": [0.0], "wall": 0.0}),
        msgpack.packb({"seq": 1, "t": -1.0, "x_hat": [0.0], "wall": 0.0}),
        msgpack.packb({"seq": 1, "t": 0.0, "x_hat": [], "wall": 0.0}),
        msgpack.packb({"seq": 1, "t": 0.0, "x_hat": [float("nan")], "wall": 0.0}),
        msgpack.packb({"seq": 1, "t": float("inf"), "x_hat": [0.0], "wall": 0.0}),
        msgpack.packb({"seq": 1, "t": 0.0, "x_hat": [0.0], "wall": 0.0, "extra": 1}),
        msgpack.packb({"seq": "1", "t": 0.0, "x_hat": ["a"], "wall": 0.0}),
        msgpack.packb({"seq": 2**32, "t": 0.0, "x_hat": [0.0], "wall": 0.0}),  # past MCAP's 32 bits
        msgpack.packb({"seq": 1, "t": 0.0, "x_hat": [0.0] * 65, "wall": 0.0}),  # past any dimension
        msgpack.packb({"seq": 1, "t": 0.0, "x_hat": [0.0], "wall": 0.0, "pad": "x" * 5000}),  # too big
    ],
)
def test_bad_state_payloads_raise_bad_message(payload: bytes) -> None:
    """Garbage, wrong shape, wrong types, NaN/inf, negative time, unknown fields: refused."""
    with pytest.raises(BadMessage):
        decode(StateMsg, payload)


def test_control_and_grant_times_must_be_finite() -> None:
    """A NaN horizon or grant time would poison the law: refused at the edge."""
    with pytest.raises(BadMessage):
        decode(ControlMsg, msgpack.packb({"kind": "stop", "t_end": float("nan"), "wall": 0.0}))
    with pytest.raises(BadMessage):
        decode(GrantMsg, msgpack.packb({"step": 1, "agent": "1", "t": float("inf"), "seq": 2, "wall": 0.0}))
    plan = PlanMsg(cause="start", cause_agent=None, cause_seq=0, t_next=None, wall=0.0)
    assert decode(PlanMsg, encode(plan)) == plan


def test_messages_are_bounded_before_they_are_unpacked() -> None:
    """A 10 MB plan or summary-sized state is refused by size alone; ids longer than a chunk too."""
    huge = msgpack.packb({"cause": "start", "cause_agent": None, "cause_seq": 0, "t_next": None,
                          "wall": 0.0, "pad": b"\0" * (10 << 20)})  # fmt: skip
    with pytest.raises(BadMessage, match="more than the limit"):
        decode(PlanMsg, huge)
    long_id = msgpack.packb({"step": 1, "agent": "a" * 300, "t": 0.0, "seq": 2, "wall": 0.0})
    with pytest.raises(BadMessage):
        decode(GrantMsg, long_id)


def test_a_recorder_report_is_taken_only_in_its_schema() -> None:
    """A report missing fields, with wrong types or extra keys is not a verification."""
    check = {"recorded": 5, "sent": 5, "missing_seqs": [], "repeated": 0, "ok": True}
    good = {"ok": True, "recorded_broadcasts": 5, "sent_broadcasts": 5, "rejected": 0, "complete": True,
            "recording": "out/r.mcap", "agents": {"1": check}}  # fmt: skip
    assert decode(ReportMsg, msgpack.packb(good)).ok
    for bad in ({**good, "ok": "yes"}, {k: v for k, v in good.items() if k != "agents"},
                {**good, "path": "/etc/passwd"}, [good]):  # fmt: skip
        with pytest.raises(BadMessage):
            decode(ReportMsg, msgpack.packb(bad))


def test_the_hot_path_encoders_write_what_the_models_read() -> None:
    """encode_state, encode_plan and encode_grant skip the model on the way out: they must decode."""
    from etswarm.bus.messages import encode_grant, encode_plan, encode_state

    assert decode(StateMsg, encode_state(3, 0.5, [1.0, -2.0], 9.0)) == StateMsg(
        seq=3, t=0.5, x_hat=[1.0, -2.0], wall=9.0
    )
    plan = decode(PlanMsg, encode_plan("deliver", "2", 4, 1.25, "deliver", "3", 7, 1.0))
    assert (plan.cause, plan.cause_agent, plan.t_next, plan.next_sender, plan.next_seq) == (
        "deliver",
        "2",
        1.25,
        "3",
        7,
    )
    grant = decode(GrantMsg, encode_grant(5, "1", "fire", 0.75, 9, None, 2.0))
    assert (grant.step, grant.agent, grant.kind, grant.t, grant.seq) == (5, "1", "fire", 0.75, 9)
