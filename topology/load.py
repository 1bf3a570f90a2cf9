"""Load a topology by path or built-in name, apply overrides, check it.

Names: the YAML files in ``topology/builtin`` (``paper-g1``, ``paper-g1-leader``) and
``random-N`` / ``random-N-SEED`` (a random balanced network, :mod:`etswarm.topology.generate`).
"""

from __future__ import annotations

import dataclasses
import re
from collections.abc import Mapping
from importlib import resources
from pathlib import Path

from pydantic import ValidationError

from etswarm.bus.data import JSONValue
from etswarm.topology.bounded import check_document, parse_yaml
from etswarm.topology.checks import build_topology
from etswarm.topology.errors import TopologyError
from etswarm.topology.generate import random_network_document
from etswarm.topology.limits import check_agents, check_dimension, check_file_size, file_limit
from etswarm.topology.model import Document, Topology
from etswarm.topology.schema import TopologySpec

_RANDOM = re.compile(r"random-([0-9]+)(?:-([0-9]+))?")  # fullmatch
MAX_SEED = 2**64 - 1


def builtin_names() -> list[str]:
    """Names of the built-in YAML topologies."""
    folder = resources.files("etswarm.topology.builtin")
    return sorted(p.name[: -len(".yaml")] for p in folder.iterdir() if p.name.endswith(".yaml"))


def is_builtin(ref: str) -> bool:
    """Whether ``ref`` names a built-in topology (``random-N[-SEED]`` or a built-in YAML), not a file."""
    return _RANDOM.fullmatch(ref) is not None or ref in builtin_names()


def load_document(ref: str) -> tuple[Document, str]:
    """The raw document for a path or name, and a label for messages."""
    match = _RANDOM.fullmatch(ref)
    if match:
        # Count digits before int(): Python refuses to convert more than 4300 of them.
        digits, seed_digits = match.group(1).lstrip("0") or "0", match.group(2) or "0"
        check_agents(ref, int(digits) if len(digits) <= 20 else 10**20)
        if len(seed_digits) > 20 or int(seed_digits) > MAX_SEED:
            raise TopologyError(f"{ref}: the seed must be at most 2^64 - 1 = {MAX_SEED}")
        n, seed = int(digits), int(seed_digits)
        if n < 2:
            raise TopologyError(f"{ref}: a random network needs at least 2 agents")
        return random_network_document(n, seed=seed), ref
    if ref in builtin_names():
        text = resources.files("etswarm.topology.builtin").joinpath(f"{ref}.yaml").read_text()
        return _parse(text, ref), ref
    path = Path(ref)
    if not path.is_file():
        known = ", ".join(builtin_names())
        raise TopologyError(f"{ref}: no such file or built-in topology (built-ins: {known}, random-N)")
    return _parse(read_text_bounded(path, ref), ref), ref


def read_text_bounded(path: Path, label: str) -> str:
    """The text of a regular file of at most the file limit, or a one-line TopologyError."""
    try:
        check_file_size(label, path.stat().st_size)
        with path.open("rb") as f:
            data = f.read(file_limit() + 1)  # the file may grow after the stat
        check_file_size(label, len(data))
        return data.decode()
    except (OSError, UnicodeDecodeError) as exc:
        raise TopologyError(f"{label}: cannot read ({exc})") from None


def _parse(text: str, label: str) -> Document:
    doc = parse_yaml(text, label)
    if not isinstance(doc, dict):
        raise TopologyError(f"{label}: expected a mapping at the top level")
    return doc


def _first_error(exc: ValidationError) -> str:
    err = exc.errors()[0]
    where = ".".join(str(p) for p in err["loc"]) or "document"
    return f"{where}: {err['msg']}"


def effective_document(doc: Document, overrides: Mapping[str, JSONValue] | None = None) -> Document:
    """The document with protocol/horizon overrides applied (the input is not changed)."""
    doc = dict(doc)
    for key, value in (overrides or {}).items():
        if value is None:
            continue
        if key in ("horizon", "law"):  # the law: a LawSpec's as_dict(), checked with the rest
            doc[key] = value
        else:
            given = doc.get("protocol")
            protocol = dict(given) if isinstance(given, dict) else {}
            protocol[key] = value
            doc["protocol"] = protocol
    return doc


def topology_from_document(
    doc: Document, label: str, overrides: Mapping[str, JSONValue] | None = None
) -> Topology:
    """Validate a raw document (with protocol/horizon overrides) and build the Topology."""
    doc = effective_document(doc, overrides)
    check_document(doc, label)
    _check_sizes(doc, label)
    try:
        spec = TopologySpec.model_validate(doc)
    except ValidationError as exc:
        raise TopologyError(f"{label}: {_first_error(exc)}") from None
    try:
        return dataclasses.replace(build_topology(spec, source=label), document=doc)
    except TopologyError as exc:
        raise TopologyError(f"{label}: {exc}") from None


def _check_sizes(doc: Document, label: str) -> None:
    """The dimension and agent limits, before validation builds anything of their size."""
    d, agents = doc.get("dimension"), doc.get("agents")
    if isinstance(d, int | float) and not isinstance(d, bool) and d == d:
        check_dimension(label, int(min(d, 2**63)))
    if isinstance(agents, list):
        check_agents(label, len(agents))


def load_topology(ref: str, overrides: Mapping[str, JSONValue] | None = None) -> Topology:
    """Load, override and check the topology at path or built-in name ``ref``.

    ``overrides`` maps protocol keys (``saturation``, ``rho``, ``delta``, ``beta``, ``theta``,
    ``psi0``, ``gain``), ``horizon`` and ``law`` (the ``law:`` section, ``LawSpec.as_dict()``) to
    values; ``None`` values are ignored.
    """
    doc, label = load_document(ref)
    return topology_from_document(doc, label, overrides)
