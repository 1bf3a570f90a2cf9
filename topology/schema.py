"""The YAML topology format (docs/design.md) as pydantic models: the validating edge."""

from __future__ import annotations

from typing import Literal

from pydantic import BaseModel, ConfigDict, Field, field_validator

Matrix = list[list[float]]
Vector = list[float]


class _Strict(BaseModel):
    model_config = ConfigDict(extra="forbid", frozen=True)


class EdgeSpec(_Strict):
    between: tuple[str, str]
    weight: Matrix


class InputEdgeSpec(_Strict):
    agent: str
    input: str
    weight: Matrix


class ProtocolSpec(_Strict):
    saturation: float
    rho: float
    delta: float
    beta: float
    theta: float
    psi0: float
    gain: Literal["paper", "local"] = "paper"


class TopologySpec(_Strict):
    name: str
    dimension: int = Field(ge=1)
    agents: list[str] = Field(min_length=1)
    edges: list[EdgeSpec] = Field(default_factory=list)
    inputs: dict[str, Vector] = Field(default_factory=dict)
    input_edges: list[InputEdgeSpec] = Field(default_factory=list)
    protocol: ProtocolSpec
    horizon: float = Field(gt=0)
    law: object = None  # checked by etswarm.topology.laws (one line per parameter)

    @field_validator("agents", mode="before")
    @classmethod
    def _ids_are_strings(cls, value: object) -> object:
        # YAML reads `agents: [1, 2]` as ints; ids are strings everywhere else, so accept and say so.
        if isinstance(value, list):
            return [str(v) if isinstance(v, int) and not isinstance(v, bool) else v for v in value]
        return value
