"""The run id: what a run may be called, checked wherever one comes in (``run``, ``credentials``,
``agent``, ``record``), before anything is written or joined.

A run id becomes a key-expression chunk (``etswarm/<run-id>/...``), the name of the default
output folder (``out/<run-id>``) and the subject of a secure run's access control, so beyond
``etswarm.bus.keys.check_chunk`` (letters, digits and ``_ . - + = : @ % ~``) it must:

- not start with ``@``: zenoh reads such a chunk as *verbatim*, which no ``*`` or ``**``
  matches, so the members watching ``alive/coordinator/*`` would never see the run's
  coordinator (``alive/coordinator/<run-id>``): the run stalls at the join;
- not be ``.`` or ``..``: ``out/..`` is the current folder;
- be at most ``MAX_RUN_ID`` characters (a file name has at most 255 bytes).
"""

from __future__ import annotations

from etswarm.bus.keys import check_chunk

MAX_RUN_ID = 64


def _shown(value: str, limit: int = 40) -> str:
    text = repr(value)
    return text if len(text) <= limit else text[: limit - 4] + "...'"


def check_run_id(value: str, what: str = "run id") -> str:
    """``value`` if it can name a run, else a one-line ValueError naming it (module docstring)."""
    if len(value) > MAX_RUN_ID:
        count = len(value)
        raise ValueError(f"{what} {_shown(value)} has {count} characters, over the limit of {MAX_RUN_ID}")
    check_chunk(what, value)
    if value.startswith("@"):
        raise ValueError(
            f"{what} '{value}' starts with '@', which zenoh reads as a verbatim chunk that no wildcard "
            "matches (the members watching alive/coordinator/* would never see this run)"
        )
    if value in (".", ".."):
        raise ValueError(f"{what} '{value}' names a folder of its own (out/{value}); give a name")
    return value


def check_agent_id(value: str, what: str = "agent id") -> str:
    """An agent id given on a command line (``agent --id``): a key chunk of bounded length,
    not verbatim (the topology's own rule is ``etswarm.topology.checks``)."""
    if len(value) > 256:
        raise ValueError(f"{what} {_shown(value)} has {len(value)} characters, over the limit of 256")
    check_chunk(what, value)
    if value.startswith("@"):
        raise ValueError(f"{what} '{value}' starts with '@', which zenoh reads as a verbatim chunk")
    return value
