"""The JSON schemas of the recording's channels and of the live view's (one set for both).

Every channel is JSON (``json``) with a JSON schema (``jsonschema``), which Foxglove and
PlotJuggler plot without configuration. Recorded messages use the wire's models
(:mod:`etswarm.bus.messages`), with the fields the recorder adds from the key or the topology
(``receiver``, ``to``, ``sigma_x_hat``); the derived channels say so in their descriptions;
``/log`` is Foxglove's well-known ``foxglove.Log``.
"""

from __future__ import annotations

import copy

from pydantic import BaseModel

from etswarm.bus.data import JSONValue
from etswarm.bus.messages import ControlMsg, FaultMsg, GrantMsg, PlanMsg, StateMsg, SummaryMsg

_NUMBERS: dict[str, JSONValue] = {"type": "array", "items": {"type": "number"}}
_DERIVED = "DERIVED (computed by the recorder from the recorded messages, never received): "


def _model(model: type[BaseModel], **extra: dict[str, JSONValue]) -> dict[str, JSONValue]:
    schema: dict[str, JSONValue] = model.model_json_schema()
    properties = schema["properties"]
    assert isinstance(properties, dict)  # pydantic's schema of a model has its fields there
    properties.update(copy.deepcopy(extra))
    return schema


def _state() -> dict[str, JSONValue]:
    gauged = {**_NUMBERS, "description": "sigma_i x_hat (the gauge-transformed state; added by the recorder)"}
    return _model(StateMsg, sigma_x_hat=gauged)


# kind -> (schema name, schema). The kind is each channel's ``kind`` metadata.
SCHEMAS: dict[str, tuple[str, dict[str, JSONValue]]] = {
    "state": ("etswarm.StateMsg", _state()),
    "plan": ("etswarm.PlanMsg", _model(PlanMsg)),
    "clock": ("etswarm.GrantMsg", _model(GrantMsg, to={"type": "string", "description": "the key's id"})),
    "control": ("etswarm.ControlMsg", _model(ControlMsg)),
    "summary": ("etswarm.SummaryMsg", _model(SummaryMsg)),
    "fault": ("etswarm.FaultMsg", _model(FaultMsg, receiver={"type": "string"})),
    "rejected": ("etswarm.Rejected", {
        "type": "object",
        "title": "etswarm.Rejected",
        "description": "A message the recorder refused: never counted",
        "properties": {"error": {"type": "string"}, "size": {"type": "integer"},
                       "head_hex": {"type": "string"}, "key": {"type": "string"}},
    }),
    "swarm": ("etswarm.Swarm", {
        "type": "object",
        "title": "etswarm.Swarm",
        "description": _DERIVED + "one per accepted broadcast, as the live view shows it",
        "properties": {
            "t": {"type": "number"},
            "broadcasts": {"type": "integer"},
            "consensus_error": {"type": "number", "description": "of the last broadcasts' sigma_i x_hat_i"},
            "rejected": {"type": "integer"},
            "agent": {"type": "string", "description": "the agent that broadcast"},
        },
    }),
    "faults": ("etswarm.Faults", {
        "type": "object",
        "title": "etswarm.Faults",
        "description": _DERIVED + "running totals of the fault records (each the receiver's claim)",
        "properties": {
            "t": {"type": "number"},
            "dropped": {"type": "integer"},
            "delayed": {"type": "integer"},
            "stale": {"type": "integer"},
            "crashed": {"type": "integer"},
            "receiver": {"type": "string", "description": "whose inbox the record is about"},
        },
    }),
    "timing": ("etswarm.AgentTiming", {
        "type": "object",
        "title": "etswarm.AgentTiming",
        "description": _DERIVED + "an agent's summary at its end (crash or horizon)",
        "properties": {
            "broadcasts": {"type": "integer"},
            "lateness_ms": {"type": "object"},
            "delivery_delay_ms": {"type": "object"},
            "crashed": {"type": ["number", "null"]},
        },
    }),
    "x": ("etswarm.DerivedX", {
        "type": "object",
        "title": "etswarm.DerivedX",
        "description": _DERIVED + "agent i's x_i at each change of its input and at its end, from replaying "
        "the recorded broadcasts through the law; x_i is linear in between, dx_i/dt = sat_D(u_hat)",
        "properties": {
            "t": {"type": "number", "description": "sim time (s)"},
            "x": {**_NUMBERS, "description": "x_i(t)"},
            "sigma_x": {**_NUMBERS, "description": "sigma_i x_i(t), the gauge-transformed state"},
            "u_hat": {**_NUMBERS, "description": "the law's input from t on (unsaturated)"},
        },
        "required": ["t", "x", "sigma_x", "u_hat"],
    }),
    # Foxglove's well-known schema (https://docs.foxglove.dev/docs/visualization/message-schemas/log):
    # the name must be exactly foxglove.Log for its Log panel.
    "log": ("foxglove.Log", {
        "title": "foxglove.Log",
        "description": "A log message",
        "type": "object",
        "properties": {
            "timestamp": {
                "type": "object", "title": "time", "description": "Timestamp of log message",
                "properties": {"sec": {"type": "integer", "minimum": 0},
                               "nsec": {"type": "integer", "minimum": 0, "maximum": 999_999_999}},
            },
            "level": {
                "title": "foxglove.LogLevel", "description": "Log level",
                "oneOf": [{"title": name, "const": k} for k, name in
                          enumerate(("UNKNOWN", "DEBUG", "INFO", "WARNING", "ERROR", "FATAL"))],
            },
            "message": {"type": "string", "description": "Log message"},
            "name": {"type": "string", "description": "Process or node name"},
            "file": {"type": "string", "description": "Filename"},
            "line": {"type": "integer", "minimum": 0, "description": "Line number in the file"},
        },
        "required": ["timestamp", "level", "message", "name", "file", "line"],
    }),
}  # fmt: skip

for _name, _schema in SCHEMAS.values():
    _schema["title"] = _name  # what a player shows as the schema's name

# The channels whose messages the recorder computes (a channel metadata ``derived`` says how).
DERIVED_KINDS = frozenset({"swarm", "faults", "timing", "x"})
INFO, WARNING, ERROR = 2, 3, 4  # foxglove.LogLevel


def schema_of(kind: str) -> tuple[str, dict[str, JSONValue]]:
    """The schema name and JSON schema of a channel of ``kind``."""
    return SCHEMAS[kind]
