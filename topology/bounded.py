"""Parse YAML, and walk any parsed document, within the nesting and size limits.

The YAML is first read as a stream of events (libyaml's parser keeps its own stacks: no
recursion, nothing built), counting the nodes each anchor stands for so that an alias counts
as the nodes it expands to, and the nesting depth with aliases expanded. Only a document within
:data:`etswarm.topology.limits.MAX_DEPTH` and the value limit is then constructed (the constructor
recurses once per level and shares aliased objects, but everything after it walks them whole).
"""

from __future__ import annotations

import gc
from collections.abc import Iterator
from typing import Any

import yaml

from etswarm.topology.errors import TopologyError
from etswarm.topology.limits import MAX_DEPTH, VALUES

# The C loader (libyaml) parses about thirty times faster than the pure-Python one.
_Loader = yaml.CSafeLoader if hasattr(yaml, "CSafeLoader") else yaml.SafeLoader


def _too_many(label: str, limit: int) -> TopologyError:
    return TopologyError(
        f"{label}: holds more than the limit of {limit} values, aliases expanded ({VALUES.hint()})"
    )


def _too_deep(label: str) -> TopologyError:
    return TopologyError(f"{label}: nested more than {MAX_DEPTH} levels deep (the limit)")


def _scan(text: str, label: str) -> None:
    """Refuse ``text`` if it nests deeper than MAX_DEPTH or holds more values than the limit."""
    limit = int(VALUES.value())
    loader = _Loader(text)
    # One frame per open collection: [anchor, nodes before it, height of its deepest child].
    stack: list[list[Any]] = []
    nodes = 0
    sizes: dict[str, tuple[int, int]] = {}  # anchor -> (nodes, height)
    try:
        while loader.check_event():
            event = loader.get_event()
            if isinstance(event, yaml.CollectionStartEvent):
                if len(stack) >= MAX_DEPTH:
                    raise _too_deep(label)
                stack.append([event.anchor, nodes, 0])
                nodes += 1
                continue
            if isinstance(event, yaml.CollectionEndEvent):
                anchor, before, child_height = stack.pop()
                size, height = nodes - before, child_height + 1
                if anchor is not None:
                    sizes[anchor] = (size, height)
            elif isinstance(event, yaml.ScalarEvent):
                size, height = 1, 1
                nodes += 1
                if event.anchor is not None:
                    sizes[event.anchor] = (size, height)
            elif isinstance(event, yaml.AliasEvent):
                # an unknown alias fails in the loader
                size, height = sizes.get(event.anchor or "", (1, 1))
                nodes += size
            else:  # stream and document start and end
                continue
            if len(stack) + height > MAX_DEPTH:
                raise _too_deep(label)
            if stack:
                stack[-1][2] = max(stack[-1][2], height)
            if nodes > limit:
                raise _too_many(label, limit)
    finally:
        loader.dispose()


def _load(text: str) -> object:
    # The loader builds a node per value before the data: collecting garbage among a million
    # young objects made loading quadratic (6 MB: 9 s with the collector, 3.5 s without).
    enabled = gc.isenabled()
    gc.disable()
    try:
        data: object = yaml.load(text, Loader=_Loader)  # a safe loader: plain data only
        return data
    finally:
        if enabled:
            gc.enable()


def parse_yaml(text: str, label: str) -> object:
    """The YAML document in ``text``, or a one-line TopologyError (syntax, depth, size)."""
    try:
        _scan(text, label)
        return _load(text)
    except yaml.YAMLError as exc:
        if "nesting depth" in str(getattr(exc, "problem", "")):  # libyaml's own limit, ahead of ours
            raise _too_deep(label) from None
        mark = getattr(exc, "problem_mark", None)
        where = f" at line {mark.line + 1}" if mark is not None else ""
        raise TopologyError(f"{label}: not valid YAML{where}") from None
    except ValueError as exc:
        # The constructor converting a scalar: an int of more than 4300 digits, a bad date.
        if isinstance(exc, TopologyError):
            raise
        reason = str(exc).split(";")[0]  # not Python's advice to raise its own digit limit
        raise TopologyError(f"{label}: a value cannot be read ({reason})") from None


def _children(value: object) -> Iterator[object]:
    if isinstance(value, dict):
        yield from value.keys()
        yield from value.values()
    elif isinstance(value, list | tuple):
        yield from value


def check_document(doc: object, label: str) -> None:
    """Refuse a parsed document (YAML, JSON, or built) deeper or larger than the limits.

    Walks without recursion and stops at the first limit, so a shared or self-referencing
    structure costs no more than the limit.
    """
    limit = int(VALUES.value())
    nodes = 0
    stack: list[tuple[object, int]] = [(doc, 1)]
    while stack:
        value, depth = stack.pop()
        nodes += 1
        if nodes > limit:
            raise _too_many(label, limit)
        if isinstance(value, dict | list | tuple):
            if depth > MAX_DEPTH:
                raise _too_deep(label)
            stack.extend((child, depth + 1) for child in _children(value))
