"""The recorder's proof of the message count, and the bounds on what a member may claim.

- :func:`verify_counts`: recorded broadcasts against each agent's own count, in time and memory
  bounded by what was recorded (never by what a summary claims).
- :class:`FaultClaims`: which fault records the recording takes. A fault record is the
  receiver's claim about its own inbox; one member can make at most one claim of each kind
  per copy it could have received, so it cannot inflate the record beyond its own links.
"""

from __future__ import annotations

from collections.abc import Iterable, Mapping, Sequence

from etswarm.recorder.records import AgentCheck, Verdict

SHOWN_MISSING = 20  # missing seqs listed per agent (all of them are counted)
SHOWN_AGENTS = 5  # members named in the one-line disagreement


def first_missing(seqs: set[int], n: int, limit: int = SHOWN_MISSING) -> list[int]:
    """The first ``limit`` numbers of 1..n not in ``seqs``: at most len(seqs) + limit steps."""
    out: list[int] = []
    k = 1
    while k <= n and len(out) < limit:
        if k not in seqs:
            out.append(k)
        k += 1
    return out


def check_agent(seqs: Sequence[int], n_sent: int | None) -> AgentCheck:
    """One agent's verdict: recorded == sent and the seqs are exactly 1..sent (no gap, no
    repeat, none above), without building 1..sent."""
    unique = set(seqs)
    n = n_sent or 0
    in_range = sum(1 for s in unique if 1 <= s <= n)
    missing = n - in_range
    above = len(unique) - in_range
    repeated = len(seqs) - len(unique)
    ok = n_sent is not None and len(seqs) == n_sent and missing == 0 and repeated == 0 and above == 0
    return {
        "recorded": len(seqs),
        "sent": n_sent,
        "missing_seqs": first_missing(unique, n) if missing else [],
        "repeated": repeated,
        "ok": ok,
        "missing": missing,
        "above_sent": above,
    }


def _why(agent: str, row: AgentCheck) -> str:
    if row["sent"] is None:
        return f"agent '{agent}': {row['recorded']} recorded, no summary"
    parts = [f"{row['missing']} missing"] if row["missing"] else []
    parts += [f"{row['repeated']} repeated"] if row["repeated"] else []
    parts += [f"{row['above_sent']} above its count"] if row["above_sent"] else []
    detail = f" ({', '.join(parts)})" if parts else ""
    return f"agent '{agent}': {row['recorded']} recorded, {row['sent']} sent{detail}"


def verify_counts(
    agents: Iterable[str], recorded_seqs: Mapping[str, Sequence[int]], sent: Mapping[str, int]
) -> Verdict:
    """Per agent: recorded == sent and the seqs are exactly 1..sent. ``ok`` holds only when
    every agent's does (so the totals, their sums, agree too); otherwise ``disagreement``
    names the members, in one line."""
    per: dict[str, AgentCheck] = {a: check_agent(recorded_seqs.get(a, []), sent.get(a)) for a in agents}
    recorded = sum(v["recorded"] for v in per.values())
    total_sent = sum(v["sent"] or 0 for v in per.values())
    bad = [a for a, v in per.items() if not v["ok"]]
    why = [_why(a, per[a]) for a in bad[:SHOWN_AGENTS]]
    if len(bad) > SHOWN_AGENTS:
        why.append(f"and {len(bad) - SHOWN_AGENTS} more")
    return {
        "ok": not bad,
        "recorded_broadcasts": recorded,
        "sent_broadcasts": total_sent,
        "agents": per,
        "disagreement": "; ".join(why) or None,
    }


FAULT_NOTE = (
    "fault records are claims of the receiver about its own inbox: taken at most once per "
    "(receiver, sender, seq) and kind, only for a neighbour's broadcast the recording holds"
)
_COPY_KINDS = ("drop", "delay", "stale")


class FaultClaims:
    """Which fault records the recording takes (``agent/<id>/fault``: receiver ``<id>``).

    A drop, delay or stale record names a copy (sender, seq) of a neighbour's broadcast other
    than the initial one, stamped within the horizon: each copy has one fate (dropped, or
    delayed and maybe then stale), so no receiver claims more drops from a sender than copies
    that sender sent. A crash record comes once, from an agent the fault plan crashes, at a time
    in [its crash, t_end]; a crashed receiver claims nothing after it. Whether the copy's
    broadcast is recorded yet is the caller's check (it may come just after the record).
    """

    def __init__(
        self, neighbours: Mapping[str, frozenset[str]], crashes: Mapping[str, float], t_end: float
    ) -> None:
        self.neighbours = neighbours
        self.crashes = crashes
        self.t_end = t_end
        self._fates: dict[tuple[str, str, int], str] = {}  # copy -> "drop" | "delay" | "stale"
        self._crashed: set[str] = set()
        self.taken = 0

    def refuse(
        self, receiver: str, kind: str, sender: str | None, seq: int, t: float, t_apply: float | None
    ) -> str | None:
        """Why this record cannot be taken, or None when it can (then :meth:`take` it)."""
        if receiver not in self.neighbours:
            return f"fault record of '{receiver}', not an agent of the run"
        if receiver in self._crashed:
            return f"fault record of '{receiver}' after its crash"
        if kind == "crash":
            at = self.crashes.get(receiver)
            if at is None:
                return f"crash record of '{receiver}', which the fault plan does not crash"
            if not (at <= t <= self.t_end):
                return f"crash record at {t!r}, outside [{at!r}, {self.t_end!r}]"
            return None
        if sender is None or sender not in self.neighbours[receiver]:
            return f"{kind} record of a copy from {sender!r}, not a neighbour of '{receiver}'"
        if seq < 2:
            return f"{kind} record of seq {seq}: the initial broadcast is never faulted"
        if t > self.t_end:
            return f"{kind} record stamped {t!r}, after the horizon {self.t_end!r}"
        if kind == "drop" and t_apply is not None:
            return f"drop record with an apply time, {t_apply!r}"
        if kind == "delay" and (t_apply is None or t_apply < t):
            return f"delay record applied at {t_apply!r}, not at or after its stamp {t!r}"
        before = self._fates.get((receiver, sender, seq))
        if before is not None and not (kind == "stale" and before == "delay"):
            return f"{kind} record of {sender}/{seq} at '{receiver}', which claimed {before} already"
        if before is None and kind == "stale":
            return f"stale record of {sender}/{seq} at '{receiver}', never claimed delayed"
        return None

    def take(self, receiver: str, kind: str, sender: str | None, seq: int) -> None:
        """Take a record :meth:`refuse` let through."""
        self.taken += 1
        if kind == "crash":
            self._crashed.add(receiver)
        elif sender is not None and kind in _COPY_KINDS:
            self._fates[(receiver, sender, seq)] = kind


def neighbours_of(agents: Sequence[str], topology: object) -> dict[str, frozenset[str]]:
    """Each agent's neighbours from a run description's topology document (its ``edges``)."""
    near: dict[str, set[str]] = {a: set() for a in agents}
    edges = topology.get("edges") if isinstance(topology, dict) else None
    for edge in edges if isinstance(edges, list) else []:
        pair = edge.get("between") if isinstance(edge, dict) else None
        if isinstance(pair, list) and len(pair) == 2:
            a, b = str(pair[0]), str(pair[1])
            if a in near and b in near:
                near[a].add(b)
                near[b].add(a)
    return {a: frozenset(s) for a, s in near.items()}


def crashes_of(faults: object) -> dict[str, float]:
    """The crashes of a run description's fault plan document (its ``agents`` entries)."""
    entries = faults.get("agents") if isinstance(faults, dict) else None
    out: dict[str, float] = {}
    for entry in entries if isinstance(entries, list) else []:
        if isinstance(entry, dict) and isinstance(entry.get("crash"), int | float):
            out[str(entry.get("agent"))] = float(entry["crash"])
    return out
