"""The wire's bounds and codecs, exactly: each limit at its value and one past it, the size limits
to the byte, the refusal messages word for word, and the plan codec both ways."""

from __future__ import annotations

import math
from typing import Any

import msgpack
import pytest

from etswarm.bus.messages import (
    MAX_ID,
    MAX_LOG_LINES,
    MAX_LOG_TEXT,
    MAX_PAYLOAD,
    MAX_SEQ,
    MAX_VECTOR,
    AgentCheck,
    BadMessage,
    ControlMsg,
    GrantMsg,
    LogMsg,
    PlanMsg,
    StateMsg,
    SummaryMsg,
    decode,
    decode_answer,
    decode_obj,
    encode,
    encode_answer,
    encode_grant,
    encode_obj,
    encode_plan,
    encode_state,
)
from etswarm.bus.plan import Cause, EventKind, Plan, Tag
from etswarm.bus.wire import Answer, decode_plan

pytestmark = pytest.mark.pure

STATE = {"seq": 1, "t": 0.0, "x_hat": [0.0], "wall": 0.0}
GRANT = {"step": 1, "agent": "1", "kind": "fire", "t": 0.0, "seq": 2, "sender": None, "wall": 0.0}


def _why(model: type, data: object) -> str:
    with pytest.raises(BadMessage) as info:
        decode(model, msgpack.packb(data))
    return str(info.value)


def test_the_bounds_are_the_documented_ones() -> None:
    """seq fits MCAP's 32-bit sequence, x_hat the largest dimension, an id a key chunk."""
    assert (MAX_SEQ, MAX_VECTOR, MAX_ID) == (2**32 - 1, 64, 256)
    assert MAX_PAYLOAD["StateMsg"] == 4096 and MAX_PAYLOAD["SummaryMsg"] == 64 << 20


@pytest.mark.parametrize(
    ("field", "good", "bad", "why"),
    [
        ("seq", MAX_SEQ, MAX_SEQ + 1, "StateMsg.seq: Input should be less than or equal to 4294967295"),
        ("seq", 1, 0, "StateMsg.seq: Input should be greater than or equal to 1"),
        ("t", 0.0, -5e-324, "StateMsg.t: Input should be greater than or equal to 0"),
        ("x_hat", [0.5] * MAX_VECTOR, [0.5] * (MAX_VECTOR + 1),
         "StateMsg.x_hat: List should have at most 64 items after validation, not 65"),
        ("x_hat", [0.5], [], "StateMsg.x_hat: List should have at least 1 item after validation, not 0"),
        ("x_hat", [1.7976931348623157e308], [math.inf], "StateMsg.x_hat.0: Input should be a finite number"),
    ],
)  # fmt: skip
def test_each_state_bound_at_its_value_and_one_past(field: str, good: Any, bad: Any, why: str) -> None:
    """A broadcast at the bound decodes, exactly; one past it is refused with the field and the rule."""
    ok = decode(StateMsg, msgpack.packb({**STATE, field: good}))
    assert getattr(ok, field) == good
    assert _why(StateMsg, {**STATE, field: bad}) == why


@pytest.mark.parametrize(
    ("field", "good", "bad"),
    [("agent", "a" * MAX_ID, "a" * (MAX_ID + 1)), ("agent", "a", ""), ("seq", MAX_SEQ, MAX_SEQ + 1),
     ("step", 2**63 - 1, 2**63), ("step", 0, -1), ("t", 0.0, -1.0), ("sender", "s" * MAX_ID, "s" * 257)],
)  # fmt: skip
def test_each_grant_bound_at_its_value_and_one_past(field: str, good: Any, bad: Any) -> None:
    """Ids of 1 to 256 characters, seqs to 2^32 - 1, counts to 2^63 - 1, times from 0."""
    assert getattr(decode(GrantMsg, msgpack.packb({**GRANT, field: good})), field) == good
    assert _why(GrantMsg, {**GRANT, field: bad}).startswith(f"GrantMsg.{field}: ")


def test_control_times_and_speeds_are_positive() -> None:
    """t_end and speed must be > 0: the smallest positive float is taken, zero is not."""
    ok = decode(ControlMsg, msgpack.packb({"kind": "stop", "t_end": 5e-324, "wall": 0.0, "speed": 5e-324}))
    assert (ok.t_end, ok.speed, ok.t0) == (5e-324, 5e-324, None)
    assert _why(ControlMsg, {"kind": "stop", "t_end": 0.0, "wall": 0.0}) == (
        "ControlMsg.t_end: Input should be greater than 0"
    )
    assert _why(ControlMsg, {"kind": "stop", "t_end": 1.0, "wall": 0.0, "speed": 0.0}) == (
        "ControlMsg.speed: Input should be greater than 0"
    )


@pytest.mark.parametrize(
    "model", ["StateMsg", "PlanMsg", "GrantMsg", "ControlMsg", "FaultMsg", "LogMsg", "ReportMsg"]
)
def test_the_size_limit_is_checked_to_the_byte_before_unpacking(model: str) -> None:
    """A payload of exactly the limit is unpacked (and here refused as garbage); one byte more is
    refused by its size alone."""
    import etswarm.bus.messages as m

    cls = getattr(m, model)
    limit = MAX_PAYLOAD[model]
    with pytest.raises(BadMessage) as at_limit:
        decode(cls, b"\xc1" * limit)
    assert str(at_limit.value) == "not msgpack (FormatError)"
    with pytest.raises(BadMessage) as over:
        decode(cls, b"\xc1" * (limit + 1))
    assert str(over.value) == f"{model}: {limit + 1} bytes, more than the limit of {limit}"


def test_a_model_without_a_limit_of_its_own_gets_one_mebibyte() -> None:
    """AgentCheck has no entry in MAX_PAYLOAD: 1 MiB."""
    with pytest.raises(BadMessage, match=r"^AgentCheck: 1048577 bytes, more than the limit of 1048576$"):
        decode(AgentCheck, b"\x00" * ((1 << 20) + 1))


def test_a_summary_of_a_long_run_fits() -> None:
    """A summary with 100,000 trigger times (under 64 MiB) decodes, exactly."""
    times = [k / 1000.0 for k in range(100_000)]
    msg = SummaryMsg(pid=1, broadcasts=100_000, trigger_times=times, final_state=[0.5], psi=0.25,
                     saturated_until=1.0, rejected=0, received=3, received_from={"2": 3}, lateness=[],
                     max_rss_kb=1, rss_anon_kb=1, wall=1.0)  # fmt: skip
    back = decode(SummaryMsg, encode(msg))
    assert back == msg and back.trigger_times[-1] == 99.999


@pytest.mark.parametrize(
    ("payload", "why"),
    [
        (msgpack.packb([1, 2]), "expected a map for StateMsg, got list"),
        (msgpack.packb(3), "expected a map for StateMsg, got int"),
        (msgpack.packb("x"), "expected a map for StateMsg, got str"),
        (b"\xc1", "not msgpack (FormatError)"),
        (b"\x92\x01", "not msgpack (ValueError)"),
        (msgpack.packb({1: 2}), "not msgpack (ValueError)"),  # map keys must be strings
        (msgpack.packb({**STATE, "extra": 1}), "StateMsg.extra: Extra inputs are not permitted"),
        (msgpack.packb({"t": 0.0, "x_hat": [0.0], "wall": 0.0}), "StateMsg.seq: Field required"),
    ],
)
def test_each_refusal_names_the_model_and_the_field(payload: bytes, why: str) -> None:
    """BadMessage's one line: not msgpack (the error's type), not a map (what it was), or the
    model and the first field at fault, with pydantic's sentence."""
    with pytest.raises(BadMessage) as info:
        decode(StateMsg, payload)
    assert str(info.value) == why


def test_plain_data_round_trips() -> None:
    """encode_obj / decode_obj: nested plain data back as it was (bytes as bytes, floats exact)."""
    obj = {"a": [1, 2.5, None, True], "b": {"c": "d"}, "e": b"\x00\x01", "f": 0.1 + 0.2}
    assert decode_obj(encode_obj(obj)) == obj


def test_the_hot_path_encoders_are_the_models_exactly() -> None:
    """encode_state, encode_plan and encode_grant decode to the model built from the same fields."""
    assert decode(StateMsg, encode_state(7, 0.5, [1.0, -2.0], 9.0)) == StateMsg(
        seq=7, t=0.5, x_hat=[1.0, -2.0], wall=9.0
    )
    assert decode(PlanMsg, encode_plan("state", "2", 4, None, None, None, 0, 1.5)) == PlanMsg(
        cause="state", cause_agent="2", cause_seq=4, t_next=None, wall=1.5
    )
    assert decode(PlanMsg, encode_plan("deliver", "2", 4, 1.25, "deliver", "3", 7, 1.0)) == PlanMsg(
        cause="deliver", cause_agent="2", cause_seq=4, t_next=1.25, next_kind="deliver", next_sender="3",
        next_seq=7, wall=1.0,
    )  # fmt: skip
    assert decode(GrantMsg, encode_grant(5, "1", "deliver", 0.75, 9, "4", 2.0)) == GrantMsg(
        step=5, agent="1", kind="deliver", t=0.75, seq=9, sender="4", wall=2.0
    )
    assert set(msgpack.unpackb(encode_grant(5, "1", "fire", 0.75, 9, None, 2.0))) == set(GRANT)


@pytest.mark.parametrize(
    ("field", "good", "bad", "why"),
    [
        ("text", "é" * MAX_LOG_TEXT, "a" * (MAX_LOG_TEXT + 1),
         "LogMsg.text: String should have at most 1000 characters"),
        ("t", 0.0, -5e-324, "LogMsg.t: Input should be greater than or equal to 0"),
        ("t", None, math.nan, "LogMsg.t: Input should be a finite number"),
        ("level", "error", "debug", "LogMsg.level: Input should be 'info', 'warning' or 'error'"),
        ("text", "", 5, "LogMsg.text: Input should be a valid string"),
    ],
)  # fmt: skip
def test_each_log_line_bound_at_its_value_and_one_past(field: str, good: Any, bad: Any, why: str) -> None:
    """An agent's log line: 1000 characters of text (of any width: the limit is in characters),
    a sim time from 0 or None, one of three levels; 1000 four-byte characters fit the payload limit."""
    line = {"t": 0.5, "level": "info", "text": "x"}
    assert getattr(decode(LogMsg, msgpack.packb({**line, field: good})), field) == good
    assert _why(LogMsg, {**line, field: bad}) == why
    widest = msgpack.packb({**line, "text": "\U0001f600" * MAX_LOG_TEXT})
    assert len(widest) <= MAX_PAYLOAD["LogMsg"] and decode(LogMsg, widest).text[0] == "\U0001f600"


class _Published(list[tuple[str, bytes]]):
    def publish(self, key: str, payload: bytes) -> None:
        self.append((key, payload))


def test_an_agent_sends_at_most_its_bound_of_log_lines_then_how_many_more() -> None:
    """etswarm.agents.log: 250 lines give 200 messages, then at close one "50 more lines not sent" (once);
    each is a LogMsg, its text cut to 1000 characters by the agent's codec (etswarm.bus.wire)."""
    from etswarm.agents.log import AgentLog

    bus = _Published()
    log = AgentLog(bus, "etswarm/r/agent/3/log")  # type: ignore[arg-type]
    log.line("info", "claimed from the coordinator")  # before the start: no sim time
    log.line("warning", "y" * 5000, 0.25)
    for k in range(248):
        log.line("warning", f"rejected: {k}", 0.5)
    assert len(bus) == MAX_LOG_LINES == 200 and log.unsent == 50
    log.close(1.0)
    log.close(1.0)
    log.line("warning", "after the summary", 1.0)
    lines = [decode(LogMsg, payload) for key, payload in bus if key == "etswarm/r/agent/3/log"]
    assert len(lines) == len(bus) == MAX_LOG_LINES + 1
    assert lines[0] == LogMsg(t=None, level="info", text="claimed from the coordinator")
    assert lines[1].text == "y" * MAX_LOG_TEXT and lines[199].text == "rejected: 197"
    assert lines[-1] == LogMsg(t=1.0, level="warning", text="50 more lines not sent")
    quiet = _Published()
    AgentLog(quiet, "k").close()  # type: ignore[arg-type]
    assert quiet == []


# --- the plan codec ------------------------------------------------------------------------------

INDEX = {"a": 0, "b": 1, "c": 2}
SENDER_OF = {0: "a", 1: "b", 2: "c"}


@pytest.mark.parametrize(
    ("cause", "agent", "seq", "plan", "tag"),
    [
        (Cause.START, None, 0, Plan(0.5, EventKind.FIRE, -1, 0), Tag(Cause.START, -1, 0)),
        (Cause.STATE, "b", 3, Plan(1.5, EventKind.DELIVER, 2, 8), Tag(Cause.STATE, 1, 3)),
        (Cause.DELIVER, "c", 8, None, Tag(Cause.DELIVER, 2, 8)),
        (Cause.STATE, "a", 2, Plan(2.0, EventKind.DELIVER, 0, 1), Tag(Cause.STATE, 0, 2)),
    ],
)
def test_an_answer_travels_by_id_and_comes_back_by_rank(
    cause: Cause, agent: str | None, seq: int, plan: Plan | None, tag: Tag
) -> None:
    """encode_answer then decode_answer gives the tag and plan back, ranks turned into ids and back."""
    wire = encode_answer(cause, agent, seq, plan, SENDER_OF, 4.5)
    msg = decode(PlanMsg, wire)
    assert msg.wall == 4.5 and msg.cause_agent == agent and msg.cause_seq == seq
    if plan is None:
        assert (msg.t_next, msg.next_kind, msg.next_sender, msg.next_seq) == (None, None, None, 0)
    elif plan.kind == EventKind.DELIVER:
        assert (msg.next_kind, msg.next_sender, msg.next_seq) == ("deliver", SENDER_OF[plan.sender], plan.seq)
    else:
        assert (msg.next_kind, msg.next_sender, msg.next_seq) == ("fire", None, 0)
    assert decode_answer(decode_plan(wire), INDEX) == (tag, plan)  # the coordinator's path


def _answer(**fields: Any) -> Answer:
    """A decoded plan (etswarm.bus.wire.Answer), its delivery fields empty unless given."""
    return Answer(**{"next_kind": None, "next_sender": None, "next_seq": 0, **fields})


def test_an_answer_naming_an_agent_the_run_does_not_have_is_refused() -> None:
    """An unknown cause agent or delivery sender: None (the coordinator counts it as rejected)."""
    unknown_cause = _answer(cause="state", cause_agent="z", cause_seq=2, t_next=None, wall=0.0)
    assert decode_answer(unknown_cause, INDEX) is None
    unknown_sender = _answer(cause="state", cause_agent="a", cause_seq=2, t_next=1.0, next_kind="deliver",
                            next_sender="z", next_seq=3, wall=0.0)  # fmt: skip
    assert decode_answer(unknown_sender, INDEX) is None
    no_sender = _answer(cause="state", cause_agent="a", cause_seq=2, t_next=1.0, next_kind="deliver",
                       next_sender=None, next_seq=3, wall=0.0)  # fmt: skip
    assert decode_answer(no_sender, INDEX) is None
    fire = _answer(cause="deliver", cause_agent="c", cause_seq=5, t_next=1.0, wall=0.0)
    assert decode_answer(fire, INDEX) == (Tag(Cause.DELIVER, 2, 5), Plan(1.0, EventKind.FIRE, -1, 0))
