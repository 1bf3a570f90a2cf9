"""Names for plain data: what JSON and msgpack carry, with no wire and no validation attached."""

from __future__ import annotations

from collections.abc import Mapping
from typing import TypeAlias

# A decoded JSON or msgpack value: what a document holds before it is checked against its type
# (a topology document, a fault plan, a description read off the wire or out of a file).
JSONValue: TypeAlias = "bool | int | float | str | list[JSONValue] | dict[str, JSONValue] | None"


def at(doc: object, *keys: str) -> object:
    """``doc[k1][k2]...`` through maps: KeyError naming the key where one is missing or the value
    on the way is not a map."""
    for key in keys:
        if not isinstance(doc, dict) or key not in doc:
            raise KeyError(key)
        doc = doc[key]
    return doc


def list_at(doc: Mapping[str, object], key: str) -> list[object]:
    """The list at ``doc[key]`` ([] when the key is missing): TypeError naming it if not a list."""
    value = doc.get(key, [])
    if not isinstance(value, list):
        raise TypeError(f"{key} is not a list")
    return value
