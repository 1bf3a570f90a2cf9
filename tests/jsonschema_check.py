"""A small JSON Schema checker for the tests (no tests here): the keywords the recording's schemas
use (pydantic's and the hand-written ones): type, properties, required, additionalProperties,
propertyNames, items, prefixItems, minItems, maxItems, minLength, maxLength, minimum, maximum,
exclusiveMinimum, exclusiveMaximum, enum, const, anyOf, oneOf, $ref to #/$defs. A keyword it
does not know fails loudly, so a schema cannot pass by using one it skips."""

from __future__ import annotations

from typing import Any

_TYPES = {
    "object": lambda v: isinstance(v, dict),
    "array": lambda v: isinstance(v, list),
    "string": lambda v: isinstance(v, str),
    "integer": lambda v: isinstance(v, int) and not isinstance(v, bool),
    "number": lambda v: isinstance(v, int | float) and not isinstance(v, bool),
    "boolean": lambda v: isinstance(v, bool),
    "null": lambda v: v is None,
}
_NOTES = {"title", "description", "default", "$comment", "$defs"}


_OBJECT = ("properties", "required", "additionalProperties", "propertyNames")
_ARRAY = ("items", "prefixItems", "minItems", "maxItems")
_NUMBER = ("minimum", "maximum", "exclusiveMinimum", "exclusiveMaximum")


def errors(value: Any, schema: dict[str, Any], root: dict[str, Any] | None = None, at: str = "") -> list[str]:
    """What is wrong with ``value`` under ``schema`` (empty: it matches)."""
    root = root if root is not None else schema
    where = at or "the value"
    out: list[str] = []
    if isinstance(value, dict):
        out += _object(schema, value, root, at)
    for key, want in schema.items():
        if key in _NOTES or key in _OBJECT:
            continue
        if key == "$ref":
            out += errors(value, root["$defs"][want.removeprefix("#/$defs/")], root, at)
        elif key == "type":
            kinds = want if isinstance(want, list) else [want]
            if not any(_TYPES[k](value) for k in kinds):
                out.append(f"{where}: {value!r} is not {want}")
        elif key in ("anyOf", "oneOf"):
            matching = sum(not errors(value, s, root, at) for s in want)
            if matching == 0 or (key == "oneOf" and matching > 1):
                out.append(f"{where}: {value!r} matches {matching} of its {key}")
        elif key == "const":
            if value != want or type(value) is not type(want):
                out.append(f"{where}: {value!r} is not {want!r}")
        elif key == "enum":
            if value not in want:
                out.append(f"{where}: {value!r} not in {want}")
        elif key in _ARRAY:
            out += _array(key, want, value, root, at) if isinstance(value, list) else []
        elif key in ("minLength", "maxLength"):
            short = isinstance(value, str) and len(value) < want
            if (short if key == "minLength" else isinstance(value, str) and len(value) > want):
                out.append(f"{where}: {len(value)} characters, {key} {want}")
        elif key in _NUMBER:
            if _TYPES["number"](value) and {"minimum": value < want, "maximum": value > want,
                                            "exclusiveMinimum": value <= want,
                                            "exclusiveMaximum": value >= want}[key]:  # fmt: skip
                out.append(f"{where}: {value!r} breaks {key} {want}")
        else:
            raise AssertionError(f"the checker does not know the keyword {key!r}")
    return out


def _object(schema: dict[str, Any], value: dict[str, Any], root: dict[str, Any], at: str) -> list[str]:
    props = schema.get("properties", {})
    out = [f"{at or 'the value'}: no {name!r}" for name in schema.get("required", []) if name not in value]
    extra = schema.get("additionalProperties", True)
    for name, item in value.items():
        if "propertyNames" in schema:
            out += errors(name, schema["propertyNames"], root, f"{at}[key {name!r}]")
        if name in props:
            out += errors(item, props[name], root, f"{at}.{name}")
        elif extra is False:
            out.append(f"{at or 'the value'}: {name!r} is not allowed")
        elif isinstance(extra, dict):
            out += errors(item, extra, root, f"{at}.{name}")
    return out


def _array(key: str, want: Any, value: list[Any], root: dict[str, Any], at: str) -> list[str]:
    if key == "items":
        return [e for k, item in enumerate(value) for e in errors(item, want, root, f"{at}[{k}]")]
    if key == "prefixItems":
        return [e for k, (item, sub) in enumerate(zip(value, want, strict=False))
                for e in errors(item, sub, root, f"{at}[{k}]")]  # fmt: skip
    if (len(value) < want) if key == "minItems" else (len(value) > want):
        return [f"{at}: {len(value)} items, {key} {want}"]
    return []
