"""How the recorder decodes each kind of key: agent/<id>/<kind>, and the run's clock and control.

The hot kinds (state, plan, grant, control) take the lean codec of :mod:`etswarm.bus.wire`, which gives
the models' verdicts and values word for word (tests/test_wire_lean.py) without building a
pydantic model per message; summaries, fault records and log lines are validated as their models.
"""

from __future__ import annotations

from collections.abc import Callable
from functools import partial

from etswarm.bus.messages import FaultMsg, LogMsg, SummaryMsg, WireMessage, decode
from etswarm.bus.wire import (
    Answer,
    Control,
    Grant,
    State,
    decode_control,
    decode_grant,
    decode_plan,
    decode_state,
)

Decoded = State | Answer | Grant | Control | WireMessage
DECODERS: dict[str, Callable[[bytes], Decoded]] = {
    "state": decode_state, "plan": decode_plan, "clock": decode_grant, "control": decode_control,
    "summary": partial(decode, SummaryMsg), "fault": partial(decode, FaultMsg),
    "log": partial(decode, LogMsg),
}  # fmt: skip
