"""Shared test helpers: topology documents to mutate, and the CLI run in-process."""

from __future__ import annotations

import copy
from typing import Any

import yaml

from topology.load import load_document

PAPER_G1, _ = load_document("paper-g1")
PAPER_G1_LEADER, _ = load_document("paper-g1-leader")


def paper_doc(leader: bool = False) -> dict[str, Any]:
    """A deep copy of a paper example's raw document, safe to mutate."""
    return copy.deepcopy(PAPER_G1_LEADER if leader else PAPER_G1)


def dump(doc: dict[str, Any]) -> str:
    return yaml.safe_dump(doc, sort_keys=False)
