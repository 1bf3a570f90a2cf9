"""YAML the project writes (the compose files): a document built as data and dumped by PyYAML's
safe dumper, never text pasted together, so no value can become a key, a comment or an anchor.

Two marks beyond plain data: :class:`Flow` (a list or map written on one line, as a compose file's
per-agent services are) and :func:`anchored` (one map written once under an anchor and merged into
each service with ``<<: *id001``, compose's own way of sharing parts). libyaml's emitter when
PyYAML has it (a thousand agents' file in 0.6 s instead of 1.4 s).
"""

from __future__ import annotations

from collections.abc import Iterable, Mapping
from typing import TYPE_CHECKING

import yaml

MERGE_TAG = "tag:yaml.org,2002:merge"


class Flow(list[object]):
    """A list, or (made from a dict) a map, written in flow style on one line."""

    def __init__(self, items: Iterable[object] | Mapping[str, object]) -> None:
        self.mapping = dict(items) if isinstance(items, Mapping) else None
        super().__init__([] if self.mapping is not None else items)


class _Anchored(dict[str, object]):
    """A map that appears several times: written once with its anchor, then as its alias."""


def anchored(mapping: Mapping[str, object]) -> dict[str, object]:
    return _Anchored(mapping)


if TYPE_CHECKING:
    _Base = yaml.SafeDumper
else:  # libyaml's emitter where PyYAML was built with it
    _Base = getattr(yaml, "CSafeDumper", yaml.SafeDumper)


class _Dumper(_Base):
    def ignore_aliases(self, data: object) -> bool:
        return not isinstance(data, _Anchored)  # only the shared map is an alias; the rest is data


def _flow(dumper: _Dumper, data: Flow) -> yaml.Node:
    if data.mapping is not None:
        return dumper.represent_mapping("tag:yaml.org,2002:map", _merge_first(data.mapping), flow_style=True)
    return dumper.represent_sequence("tag:yaml.org,2002:seq", list(data), flow_style=True)


class _MergeKey(str):
    """The key ``<<`` as YAML's merge, not the string '<<' (which the dumper would quote)."""


def _merge_first(mapping: Mapping[str, object]) -> dict[object, object]:
    return {(_MergeKey("<<") if k == "<<" else k): v for k, v in mapping.items()}


def _map(dumper: _Dumper, data: Mapping[str, object]) -> yaml.Node:
    return dumper.represent_mapping("tag:yaml.org,2002:map", _merge_first(data))


_Dumper.add_representer(Flow, _flow)
_Dumper.add_representer(dict, _map)
_Dumper.add_representer(_Anchored, _map)
_Dumper.add_representer(_MergeKey, lambda d, data: yaml.ScalarNode(MERGE_TAG, "<<"))


def dump_compose(doc: Mapping[str, object]) -> str:
    """``doc`` as YAML: block style, flow where marked, keys in their order, lines never wrapped."""
    text: str = yaml.dump(doc, Dumper=_Dumper, sort_keys=False, default_flow_style=False, width=1 << 30,
                          allow_unicode=False)  # fmt: skip
    return text
