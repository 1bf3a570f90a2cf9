"""The recording's JSON text is json.dumps's, byte for byte (recorder/mcap_writer.py)."""

from __future__ import annotations

import json
from typing import Any

import pytest
from hypothesis import given

from etswarm.recorder.mcap_writer import _to_json
from tests.strategies import json_data

pytestmark = pytest.mark.pure


@given(json_data)
def test_each_message_is_written_as_json_dumps_writes_it(data: Any) -> None:
    """The encoder made once gives the text json.dumps gives, on any decoded data."""
    assert _to_json(data) == json.dumps(data)


def test_a_state_is_written_as_json_dumps_writes_it() -> None:
    """A broadcast as the recorder writes it: floats, a list, a non-finite value, non-ASCII."""
    state = {"seq": 3, "t": 0.1 + 0.2, "x_hat": [1e-300, -0.0, float("inf")], "wall": 1.7e9, "id": "é"}
    assert _to_json(state) == json.dumps(state)
