"""Key expressions of a run (docs/design.md): ``etswarm/<run-id>/...``; the sender is the key.

::

    agent/<id>/state     a broadcast at a triggering instant: the message that is counted
    agent/<id>/plan      virtual clock: the agent's next event time
    agent/<id>/summary   end-of-run report from each agent
    agent/<id>/fault     what the fault layer did at receiver <id> (drop, delay, stale, crash)
    agent/<id>/log       a line of agent <id>'s log (for the recording's /log), bounded
    clock/<id>           virtual clock: the coordinator's grants to agent <id> (one key per
                         agent, so that a grant wakes only the agent it names)
    control              start and stop
    config/<id>          queryable: the agent's local configuration
    run                  queryable: the topology and run parameters (for the recorder)
    recorder/report      the recorder's verification, published once it closed the file
    alive/<role>/<id>    liveliness tokens (roles: agent, coordinator, recorder)
"""

from __future__ import annotations

import re
from typing import Final, NamedTuple

PREFIX = "etswarm"
# One chunk of a key expression: no separators, wildcards or the verbatim/selector marks.
_CHUNK = re.compile(r"[A-Za-z0-9_.\-+=:@%~]+")  # used with fullmatch (a final $ passes "r1\n")


def check_chunk(kind: str, value: str) -> str:
    """``value`` if it can stand as one key-expression chunk, else ValueError naming it."""
    if value.startswith("@"):
        raise ValueError(
            f"{kind} '{value[:64]}' starts with '@', which zenoh reads as a verbatim chunk that no "
            "wildcard matches"
        )
    if not _CHUNK.fullmatch(value):
        raise ValueError(
            f"{kind} '{value}' cannot be used in a key expression "
            "(allowed: letters, digits and _ . - + = : @ % ~)"
        )
    return value


class KeyParts(NamedTuple):
    """A key of a run taken apart: its ``kind`` (state, plan, summary, fault, log, clock, control,
    config, run, claim, report, alive) and the agent (or token id) it names; ``role`` for tokens."""

    kind: str
    agent: str | None = None
    role: str | None = None


_AGENT_KINDS = frozenset({"state", "plan", "summary", "fault", "log"})
# The recorder and the coordinator parse a key per message: tuple.__new__ skips NamedTuple's
# __new__, a Python frame each.
_new_tuple: Final = tuple.__new__


def _parts(kind: str, agent: str | None = None, role: str | None = None) -> KeyParts:
    return _new_tuple(KeyParts, (kind, agent, role))


class RunKeys:
    """The keys of one run (equal, and hashed, by run id)."""

    def __init__(self, run_id: str) -> None:
        check_chunk("run id", run_id)
        self.run_id: Final = run_id

    def __eq__(self, other: object) -> bool:
        return isinstance(other, RunKeys) and self.run_id == other.run_id

    def __hash__(self) -> int:
        return hash(self.run_id)

    def __repr__(self) -> str:
        return f"RunKeys(run_id={self.run_id!r})"

    @property
    def root(self) -> str:
        return f"{PREFIX}/{self.run_id}"

    def state(self, agent: str) -> str:
        return f"{self.root}/agent/{agent}/state"

    def plan(self, agent: str) -> str:
        return f"{self.root}/agent/{agent}/plan"

    def summary(self, agent: str) -> str:
        return f"{self.root}/agent/{agent}/summary"

    def fault(self, agent: str) -> str:
        return f"{self.root}/agent/{agent}/fault"

    def log(self, agent: str) -> str:
        return f"{self.root}/agent/{agent}/log"

    def clock(self, agent: str) -> str:
        return f"{self.root}/clock/{agent}"

    @property
    def control(self) -> str:
        return f"{self.root}/control"

    def config(self, agent: str) -> str:
        return f"{self.root}/config/{agent}"

    @property
    def run(self) -> str:
        return f"{self.root}/run"

    @property
    def claim(self) -> str:
        """Queryable: the coordinator hands out the next agent id nobody has claimed."""
        return f"{self.root}/claim"

    @property
    def recorder_report(self) -> str:
        return f"{self.root}/recorder/report"

    def alive(self, role: str, ident: str) -> str:
        return f"{self.root}/alive/{role}/{ident}"

    @property
    def everything(self) -> str:
        return f"{self.root}/**"

    def parse(self, key: str) -> KeyParts | None:
        """The one key parser: what a key of this run is, or None for any other key."""
        parts = key.split("/")
        if len(parts) < 3 or parts[0] != PREFIX or parts[1] != self.run_id:
            return None
        rest = parts[2:]
        head = rest[0]
        if len(rest) == 3 and head == "agent" and rest[2] in _AGENT_KINDS:
            return _parts(rest[2], rest[1])
        if len(rest) == 3 and head == "alive":
            return _parts("alive", rest[2], rest[1])
        if len(rest) == 2 and head in ("clock", "config"):
            return _parts(head, rest[1])
        if len(rest) == 1 and head in ("control", "run", "claim"):
            return _parts(head)
        if rest == ["recorder", "report"]:
            return _parts("report")
        return None


def key_matches(pattern: str, key: str) -> bool:
    """Zenoh key-expression matching of a concrete ``key`` by ``pattern`` (``*`` and ``**``)."""
    pat, parts = pattern.split("/"), key.split("/")

    def match(i: int, j: int) -> bool:
        if i == len(pat):
            return j == len(parts)
        if pat[i] == "**":
            return any(match(i + 1, k) for k in range(j, len(parts) + 1))
        if j == len(parts):
            return False
        return (pat[i] == "*" or pat[i] == parts[j]) and match(i + 1, j + 1)

    return match(0, 0)
