"""The lean codec (etswarm.bus.wire) and the models (etswarm.bus.messages) give one verdict: the same accepted
values, to the type, or the same one-line refusal, word for word, on drawn and on edge inputs."""

from __future__ import annotations

import math
from collections.abc import Callable
from typing import Any

import msgpack
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from pydantic_core import PydanticUndefined

from etswarm.agents.report import AgentReport
from etswarm.agents.summary import summary_fields
from etswarm.bus import wire
from etswarm.bus.messages import ControlMsg, GrantMsg, PlanMsg, StateMsg, SummaryMsg, WireMessage, decode
from tests.strategies import WIRE_EDGES, wire_maps

pytestmark = pytest.mark.pure

VALID: dict[str, tuple[type[WireMessage], Callable[[bytes], tuple[Any, ...]], dict[str, object]]] = {
    "state": (StateMsg, wire.decode_state, {"seq": 1, "t": 0.0, "x_hat": [0.0, 1.5], "wall": 1.0}),
    "grant": (GrantMsg, wire.decode_grant,
              {"step": 3, "agent": "7", "kind": "deliver", "t": 0.25, "seq": 2, "sender": "1", "wall": 2.0}),
    "control": (ControlMsg, wire.decode_control,
                {"kind": "start", "t_end": 6.0, "wall": 3.0, "t0": 4.0, "speed": 0.5}),
    "plan": (PlanMsg, wire.decode_plan,
             {"cause": "state", "cause_agent": "2", "cause_seq": 4, "t_next": 0.5, "next_kind": "fire",
              "next_sender": None, "next_seq": 0, "wall": 5.0}),
}  # fmt: skip


def verdict(decoder: Callable[[bytes], Any], payload: bytes) -> tuple[str, Any]:
    """('ok', the fields with their types) or ('refused', the line)."""
    try:
        msg = decoder(payload)
    except wire.BadMessage as exc:
        return "refused", str(exc)
    fields = msg.model_dump() if isinstance(msg, WireMessage) else msg._asdict()
    types = {k: [type(x) for x in v] if isinstance(v, list) else type(v) for k, v in fields.items()}
    return "ok", [(k, v, types[k]) for k, v in fields.items()]


def same_verdict(kind: str, payload: bytes) -> None:
    model, lean, _ = VALID[kind]
    want = verdict(lambda p: decode(model, p), payload)
    got = verdict(lean, payload)
    if want[0] == "ok" and got[0] == "ok":  # nan never equals itself: compare the fields' reprs
        assert repr(got[1]) == repr(want[1])
    else:
        assert got == want


@pytest.mark.parametrize("kind", sorted(VALID))
@settings(max_examples=400, deadline=None)
@given(data=st.data())
def test_the_lean_decoders_and_the_models_agree_on_drawn_maps(kind: str, data: st.DataObject) -> None:
    """A map near a valid message, with fields dropped, retyped, out of bounds or extra, in any
    order: both decoders accept it with the same values and types, or refuse it with one line."""
    fields = data.draw(wire_maps(VALID[kind][2]))
    same_verdict(kind, msgpack.packb(fields))


@pytest.mark.parametrize("kind", sorted(VALID))
# ids by position: the values' reprs (bytes, nan, an accent) are not node ids a test runner can pass back
@pytest.mark.parametrize("value", WIRE_EDGES, ids=[f"edge{k}" for k in range(len(WIRE_EDGES))])
def test_every_field_at_every_edge_value_gets_one_verdict(kind: str, value: object) -> None:
    """Each field of each hot message set to each edge value (a bool for an int, 2^63, -0.0,
    5e-324, nan, an id of 257 characters, a list of 65 numbers, bytes for a string ...)."""
    for field in VALID[kind][2]:
        same_verdict(kind, msgpack.packb({**VALID[kind][2], field: value}))


@pytest.mark.parametrize("kind", sorted(VALID))
def test_garbage_sizes_and_non_maps_get_one_verdict(kind: str) -> None:
    """Not msgpack, a list or a number, the byte limit and one past it, an empty payload."""
    limit = wire.MAX_PAYLOAD[VALID[kind][0].__name__]
    padded = msgpack.packb({**VALID[kind][2], "pad": "p" * limit})
    for payload in (b"", b"\xc1", b"\x91\x01", b"\x05", msgpack.packb("x"), b"\x00" * limit,
                    b"\x00" * (limit + 1), padded):  # fmt: skip
        same_verdict(kind, payload)


def test_a_valid_message_decodes_to_its_exact_fields() -> None:
    """Ints stay ints, an int time becomes a float, the floats are the ones sent, bit for bit."""
    got = wire.decode_state(msgpack.packb({"seq": 2, "t": 1, "x_hat": [0.1, 3], "wall": 5e-324}))
    assert got == wire.State(2, 1.0, [0.1, 3.0], 5e-324)
    assert type(got.t) is float and [type(x) for x in got.x_hat] == [float, float]
    assert wire.decode_control(msgpack.packb({"kind": "stop", "t_end": 2.0, "wall": 0.0})) == (
        wire.Control("stop", 2.0, 0.0, None, 1.0)
    )


@pytest.mark.parametrize(
    "msg",
    [
        wire.State(2, 1.0, [0.1, 3.0], 5.0),
        wire.Grant(3, "a", "fire", 0.5, 0, None, 1.0),
        wire.Control("start", 2.0, 1.0, 7.0, 1.0),
        wire.Answer("state", "b", 4, 0.25, "fire", None, 0, 1.0),
    ],
)
def test_as_dict_is_the_messages_fields_in_order(msg: Any) -> None:
    """The recorder's map of a decoded message: NamedTuple's own _asdict, key for key in order."""
    got = wire.as_dict(msg)
    assert got == msg._asdict() and list(got) == list(msg._fields)


def test_the_summary_fields_are_the_models_with_its_defaults() -> None:
    """etswarm.bus.wire.SUMMARY_FIELDS lists SummaryMsg's fields in order, with the model's defaults."""
    model = {}
    for name, f in SummaryMsg.model_fields.items():
        if f.default_factory is not None:
            model[name] = f.default_factory()  # type: ignore[call-arg]
        else:
            model[name] = wire.REQUIRED if f.default is PydanticUndefined else f.default
    assert list(wire.SUMMARY_FIELDS) == list(model)
    assert model == wire.SUMMARY_FIELDS


def test_an_agents_summary_validates_as_the_model_with_every_value() -> None:
    """What an agent packs without the model validates as a SummaryMsg holding the same values."""
    report = AgentReport(
        agent="3", broadcasts=4, trigger_times=[0.0, 0.5, 1.25, 2.0], final_state=[0.5, -0.25],
        psi=0.125, saturated_until=0.75, rejected=1, received=6, keepalives=2, crashed=None,
        finished_at=2.0, since_saturation=[(0.75, (0.5, 0.5), (0.1, -0.1))], psi_restarts=0,
    )  # fmt: skip
    fields = summary_fields(
        report, pid=42, received_from={"1": 3}, links={"1": {"delivered": 3}}, lateness=[0.001],
        delivery_delay=[], applied=[("1", 2, 0.5)], handled=9, handler_cpu_s=0.01, max_rss_kb=9000,
        rss_anon_kb=8000, wall=1.0,
    )  # fmt: skip
    msg = decode(SummaryMsg, wire.encode_obj(fields))
    assert msg.since_saturation == [[0.75, 0.5, 0.5, 0.1, -0.1]] and msg.applied == [("1", 2, 0.5)]
    assert msg.trigger_times == [0.0, 0.5, 1.25, 2.0] and msg.pid == 42 and msg.keepalives == 2
    assert list(fields) == list(SummaryMsg.model_fields)


def test_a_summary_with_a_field_the_model_has_not_is_a_bug_caught_at_once() -> None:
    """An unknown field (a caller's typo) raises TypeError instead of travelling."""
    report = AgentReport(agent="1", broadcasts=1, trigger_times=[0.0], final_state=[0.0], psi=1.0,
                         saturated_until=0.0, rejected=0, received=0)  # fmt: skip
    with pytest.raises(TypeError, match="lateness_ms"):
        summary_fields(report, lateness_ms=[], pid=1, received_from={}, lateness=[], max_rss_kb=1,
                       rss_anon_kb=1, wall=0.0)  # fmt: skip


def test_fault_records_encode_as_the_model_would() -> None:
    """A fault record packed without the model decodes as the same FaultMsg."""
    from etswarm.bus.messages import FaultMsg

    payload = wire.encode_fault("delay", "2", 5, 0.5, 0.75, 1.0)
    want = FaultMsg(kind="delay", sender="2", seq=5, t=0.5, t_apply=0.75, wall=1.0)
    assert decode(FaultMsg, payload) == want
    assert math.isfinite(decode(FaultMsg, wire.encode_fault("crash", None, 0, 1.0, None, 2.0)).t)
