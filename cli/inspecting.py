"""`etswarm inspect`: what a recording holds, as ``mcap info`` shows a file and as the run saw it.

The verification comes first (the metadata's word, and whether the recorded messages bear it
out), then the file (size, start and end in sim and wall time, messages, compression), the
run's facts (broadcasts, control messages, faults, links, log, derived channels) and one row
per topic (messages, rate, schema and encoding). Past :data:`SMALL` agents the per-agent topics
are grouped (``/agent/*/state: 1000 topics``) and the broadcasts summarised; ``--verbose``
prints every topic, every agent's count and the links table. ``--json`` has every fact.
"""

from __future__ import annotations

import json
import statistics
from collections import Counter
from datetime import UTC, datetime
from pathlib import Path
from typing import TYPE_CHECKING, NotRequired, TypedDict, cast

from etswarm.coordinator.summary import LinkRow, Percentiles
from etswarm.recorder.records import Verdict
from etswarm.topology.laws import law_from_document, law_text

if TYPE_CHECKING:
    from etswarm.recorder.mcap_io import Recording

SMALL = 10  # up to this many agents, every topic and every agent's count
BUSIEST = 5
_LEVELS = ("unknown", "debug", "info", "warning", "error", "fatal")  # foxglove.LogLevel


def recorded_links(rec: Recording) -> list[LinkRow] | None:
    """The links table as the agents' recorded summaries give it (None: not every summary)."""
    from etswarm.coordinator.simulate import link_rows
    from etswarm.topology.load import topology_from_document

    agents = rec.run["agents"]
    if not agents or any(a not in rec.summaries for a in agents):
        return None
    topology = topology_from_document(rec.run["topology"], "the recording's topology")
    sums = rec.summaries
    sent = {a: int(s["broadcasts"]) for a, s in sums.items()}
    return link_rows(topology, sent, {a: s["links"] for a, s in sums.items()})


class TopicRow(TypedDict):
    """One row of inspect's topic table: a topic, or a group of per-agent topics."""

    topics: int
    messages: int
    rate_hz: float | None
    kind: str
    schema: str
    schema_encoding: str
    message_encoding: str


class Compression(TypedDict):
    chunks: int
    compressed_bytes: int
    uncompressed_bytes: int


class RecordedTiming(TypedDict, total=False):
    """A real-time run's figures, from its recorded summaries."""

    lateness_ms: Percentiles
    delivery_delay_ms: Percentiles


class FileFacts(TypedDict):
    """What ``mcap info`` shows of the file, and which conventions it follows."""

    file_bytes: int
    stable_topics: bool
    conventions: dict[str, str] | None
    duration_s: float
    sim_start_s: float | None
    sim_end_s: float | None
    wall_start_ns: int | None
    wall_end_ns: int | None
    wall_duration_s: float | None
    compression: dict[str, Compression]
    channels: dict[str, TopicRow]
    topic_groups: dict[str, TopicRow]
    log: dict[str, int]
    x_records: int
    derived_topics: int


class InspectInfo(RecordedTiming, FileFacts):
    """Everything ``etswarm inspect`` says (``--json``: all of it but ``verification_line``)."""

    recording: str
    run_id: str
    topology: object
    clock: str
    t_end: float
    messages: int
    topics: dict[str, int]
    broadcasts: dict[str, int]
    total_broadcasts: int
    control_messages: int
    rejected: int
    truncated: bool
    verification: Verdict | None
    recount: Verdict
    verification_agrees: bool
    security: str
    law: dict[str, object]
    faults: dict[str, int]
    links: list[LinkRow] | None
    verification_line: NotRequired[str]


def recorded_timing(rec: Recording) -> RecordedTiming:
    """lateness_ms and delivery_delay_ms {p50, p99, max} from a real-time run's recorded summaries."""
    from etswarm.coordinator.summary import percentiles

    if rec.run.get("clock") != "realtime":
        return {}
    sums = list(rec.summaries.values())
    return {
        "lateness_ms": percentiles([1e3 * float(v) for s in sums for v in s["lateness"]]),
        "delivery_delay_ms": percentiles([1e3 * float(v) for s in sums for v in s["delivery_delay"]]),
    }


def recount(rec: Recording) -> Verdict:
    """The verification as the recorded messages give it: each agent's recorded seqs against
    the count in its recorded summary (the recorder's own proof, redone from the file)."""
    from etswarm.recorder.verify import verify_counts

    agents = rec.run["agents"]
    seqs: dict[str, list[int]] = {a: [] for a in agents}
    for agent, m in rec.states:
        if agent in seqs:
            seqs[agent].append(int(m["seq"]))
    sent = {a: int(s["broadcasts"]) for a, s in rec.summaries.items()}
    out = verify_counts(agents, seqs, sent)
    out["rejected"] = rec.rejected
    return out


# Not ``rejected``: the recorder goes on recording (and refusing) after its verification, until
# the run's ``done``, so the file may hold more refusals than the metadata counted.
_COMPARED = ("recorded_broadcasts", "sent_broadcasts", "ok")


def disagreements(claimed: Verdict, counted: Verdict) -> list[str]:
    """What the verification metadata says that the messages do not, one phrase each."""

    def differ(what: str, said: object, found: object) -> str:
        return f"{what} {json.dumps(said)} in the metadata, {json.dumps(found)} in the messages"

    out = [differ(k, claimed[k], counted[k])  # type: ignore[literal-required]
           for k in _COMPARED if k in claimed and claimed[k] != counted[k]]  # type: ignore[literal-required]
    for agent, check in (claimed.get("agents") or {}).items():
        mine = counted["agents"].get(agent)
        if mine is None:
            out.append(f"the metadata checks agent {agent!r}, which the run does not have")
            continue
        out += [differ(f"agent {agent!r} {k}", check[k], mine[k]) for k in ("recorded", "sent", "ok")
                if check[k] != mine[k]]  # fmt: skip
    return out


def verification_line(v: Verdict, counted: Verdict, wrong: list[str], truncated: bool) -> str:
    said = "ok" if v["ok"] else "FAILED"
    line = f"{said} ({v['recorded_broadcasts']} recorded, {v['sent_broadcasts']} sent)"
    if not wrong:
        return line + ", as the messages give"
    mine = "ok" if counted["ok"] else "FAILED"
    found = f"{mine} ({counted['recorded_broadcasts']} recorded, {counted['sent_broadcasts']} sent)"
    if truncated:
        return f"the metadata says {line}; the file was cut short after it, and what is left gives {found}"
    return f"the metadata says {line}, which DISAGREES with the messages: they give {found}"


def _rows(rec: Recording, topics: dict[str, list[str]], duration: float) -> dict[str, TopicRow]:
    """One row per name: its topics, messages, rate (per second of log time), schema, encodings."""
    out: dict[str, TopicRow] = {}
    for name, members in topics.items():
        infos = {rec.channels[t] for t in members if t in rec.channels}
        info = next(iter(infos)) if len(infos) == 1 else None
        n = sum(rec.topic_counts[t] for t in members)
        out[name] = {
            "topics": len(members), "messages": n, "rate_hz": n / duration if duration > 0 else None,
            "kind": info.kind if info else "mixed", "schema": info.schema if info else "mixed",
            "schema_encoding": info.schema_encoding if info else "mixed",
            "message_encoding": info.message_encoding if info else "mixed",
        }  # fmt: skip
    return out


def file_facts(rec: Recording) -> FileFacts:
    """What ``mcap info`` shows of the file, and which conventions it follows."""
    from etswarm.recorder.topics import group_of_topic

    first, last = rec.first_ns, rec.last_ns
    duration = (last - first) / 1e9 if first is not None and last is not None else 0.0
    stable = rec.conventions is not None  # log time = sim time; else the receive time (older files)
    w0, w1 = (rec.first_publish_ns, rec.last_publish_ns) if stable else (first, last)
    agents = frozenset(rec.run["agents"])
    groups: dict[str, list[str]] = {}
    for topic in sorted(rec.topic_counts):
        groups.setdefault(group_of_topic(topic, agents), []).append(topic)
    kinds = Counter(info.kind for topic, info in rec.channels.items() if rec.topic_counts[topic])
    return {
        "file_bytes": rec.file_bytes,
        "stable_topics": stable,
        "conventions": rec.conventions,
        "duration_s": duration,
        "sim_start_s": first / 1e9 if stable and first is not None else None,
        "sim_end_s": last / 1e9 if stable and last is not None else None,
        "wall_start_ns": w0,
        "wall_end_ns": w1,
        "wall_duration_s": (w1 - w0) / 1e9 if w0 is not None and w1 is not None else None,
        "compression": {c: {"chunks": k, "compressed_bytes": z, "uncompressed_bytes": u}
                        for c, (k, z, u) in sorted(rec.chunks.items())},
        "channels": _rows(rec, {t: [t] for t in sorted(rec.topic_counts)}, duration),
        "topic_groups": _rows(rec, groups, duration),
        "log": {_LEVELS[k]: n for k, n in sorted(rec.log_levels.items())},
        "x_records": sum(rec.topic_counts[t] for t, i in rec.channels.items() if i.kind == "x"),
        "derived_topics": sum(kinds[k] for k in ("x", "swarm", "faults", "timing")),
    }  # fmt: skip


def inspect_info(rec: Recording, path: Path) -> tuple[InspectInfo, list[str]]:
    """Everything ``inspect`` says, and what the verification metadata says that the messages do not."""
    fault_counts = Counter(str(m["kind"]) for m in rec.faults)
    counts = dict(rec.broadcasts)
    counted = recount(rec)
    wrong = [] if rec.verification is None else disagreements(rec.verification, counted)
    info = cast(InspectInfo, {
        "recording": str(path),
        "run_id": rec.run["run_id"],
        "topology": rec.run["topology"].get("name"),
        "clock": rec.run["clock"],
        "law": law_from_document(rec.run.get("law")).as_dict(),  # checked on reading (mcap_checks)
        "t_end": rec.run["t_end"],
        "messages": sum(rec.topic_counts.values()),
        "topics": dict(sorted(rec.topic_counts.items())),
        "broadcasts": {a: counts.get(a, 0) for a in rec.run["agents"]},
        "total_broadcasts": sum(counts.values()),
        "control_messages": rec.control_messages,
        "rejected": rec.rejected,
        "truncated": rec.truncated,
        "verification": rec.verification,
        "recount": counted,
        "verification_agrees": not wrong,
        "security": rec.run.get("security", "off"),
        "faults": {k: fault_counts.get(k, 0) for k in ("drop", "delay", "stale", "crash")},
        "links": recorded_links(rec),
        **recorded_timing(rec),
        **file_facts(rec),
    })
    if rec.verification is not None:
        info["verification_line"] = verification_line(rec.verification, counted, wrong, rec.truncated)
    return info, wrong


# -- the text ------------------------------------------------------------------------------------
def _size(n: float) -> str:
    for unit in ("bytes", "KiB", "MiB", "GiB"):
        if n < 1024 or unit == "GiB":
            return f"{n:.0f} {unit}" if unit == "bytes" else f"{n:.1f} {unit}"
        n /= 1024
    raise AssertionError("unreachable")


def _wall(ns: int) -> str:
    return datetime.fromtimestamp(ns / 1e9, tz=UTC).strftime("%Y-%m-%d %H:%M:%S.%f")[:-3]


def _broadcasts(info: InspectInfo, verbose: bool) -> str:
    counts: dict[str, int] = info["broadcasts"]
    total = info["total_broadcasts"]
    if len(counts) <= SMALL or verbose:
        each = ", ".join(f"{a}: {c}" for a, c in counts.items())
        return f"broadcasts: {total} from {len(counts)} agents ({each})"
    values = sorted(counts.values())
    busiest = sorted(counts.items(), key=lambda item: -item[1])[:BUSIEST]
    named = ", ".join(f"{a[:12]} ({c})" for a, c in busiest)
    return (f"broadcasts: {total} from {len(counts)} agents; per agent min {values[0]}, median "
            f"{statistics.median(values):g}, max {values[-1]}; busiest {named}")  # fmt: skip


def _header(info: InspectInfo) -> list[str]:
    complete = "cut short (no footer)" if info["truncated"] else "complete"
    lines = [
        f"recording:   {info['recording']}: {info['file_bytes']:,} bytes ({_size(info['file_bytes'])}), "
        f"{info['messages']} messages on {len(info['topics'])} topics, {complete}",
        f"run:         {info['run_id']}: {info['topology']}, {len(info['broadcasts'])} agents, "
        f"{info['clock']} clock, t_end {info['t_end']:g}, security {info['security']}",
        f"law:         {law_text(info['law'])}",
    ]
    w0, w1 = info["wall_start_ns"], info["wall_end_ns"]
    if info["stable_topics"] and info["sim_start_s"] is not None:
        lines.append(f"sim time:    {info['sim_start_s']:g} to {info['sim_end_s']:g} s "
                     f"(duration {info['duration_s']:g} s; the log times)")  # fmt: skip
    elif not info["stable_topics"]:
        lines.append("format:      an older recording: the run id in every topic, log time = receive time")
    if w0 is not None and w1 is not None:
        lines.append(f"wall time:   {_wall(w0)} to {_wall(w1)[11:]} UTC ({info['wall_duration_s']:.3f} s; "
                     f"{'receive' if info['stable_topics'] else 'log'} times)")  # fmt: skip
    for name, c in info["compression"].items():
        size = c["uncompressed_bytes"]
        ratio = f" ({100 * c['compressed_bytes'] / size:.1f}%)" if size else ""
        lines.append(f"compression: {name}: {c['chunks']} chunks, {_size(c['uncompressed_bytes'])} to "
                     f"{_size(c['compressed_bytes'])}{ratio}")  # fmt: skip
    return lines


def _facts(info: InspectInfo, verbose: bool) -> list[str]:
    f = info["faults"]
    lines = [
        _broadcasts(info, verbose),
        f"control messages: {info['control_messages']}; rejected on the wire: {info['rejected']}",
        f"faults (each receiver's claim about its own inbox): {f['drop']} dropped, {f['delay']} delayed, "
        f"{f['stale']} stale, {f['crash']} crashed",
    ]
    late, delay = info.get("lateness_ms"), info.get("delivery_delay_ms")
    timing = ((late, "lateness (ms)"), (delay, "delivery delay (ms)"))
    for q, what in timing:
        if q and q["p50"] is not None:
            lines.append(f"{what}: p50 {q['p50']:.3f}, p99 {q['p99']:.3f}, max {q['max']:.3f}")
    if info["links"] is None:
        lines.append("links: not every agent's summary is recorded")
    elif not verbose:
        lines.append(f"links: {len(info['links'])} directed (the table: --verbose)")
    if info["log"]:
        levels = ", ".join(f"{n} {level}" for level, n in info["log"].items())
        lines.append(f"log: {levels} lines on /log")
    if info["stable_topics"]:
        x = f"{info['x_records']} x(t) records" if info["x_records"] else "no x(t) (/log says why)"
        lines.append(f"derived: {info['derived_topics']} topics ({x}), computed by the recorder")
    return lines


def _table(info: InspectInfo, verbose: bool) -> list[str]:
    grouped = len(info["broadcasts"]) > SMALL and not verbose
    rows = info["topic_groups"] if grouped else info["channels"]
    names = {t: (f"{t}: {r['topics']} topics" if r["topics"] > 1 else t) for t, r in rows.items()}
    width = min(48, max((len(n) for n in names.values()), default=5))
    rate = "per sim s" if info["stable_topics"] else "per s"
    out = [f"  {'topic':<{width}} {'messages':>9} {rate:>10}  schema [encoding]"]
    for topic, r in rows.items():
        hz = f"{r['rate_hz']:.1f}" if r["rate_hz"] is not None else "-"
        out.append(f"  {names[topic]:<{width}} {r['messages']:>9} {hz:>10}  {r['schema'] or '(none)'} "
                   f"[{r['schema_encoding'] or '-'}/{r['message_encoding']}]")  # fmt: skip
    return [f"topics{' (per agent: grouped; --verbose lists each)' if grouped else ''}:", *out]


def print_inspect(info: InspectInfo, verbose: bool = False) -> None:
    """``etswarm inspect`` without ``--json``: compact at any size (module docstring)."""
    if info["verification"] is None:
        cut = "the file was cut short (no footer)" if info["truncated"] else "the recorder did not finish"
        print(f"verification: none ({cut})")
    else:  # the metadata's word, and whether the recorded messages bear it out
        print(f"verification: {info['verification_line']}")
    for line in [*_header(info), *_facts(info, verbose), *_table(info, verbose)]:
        print(line)
    if verbose and info["links"] is not None:
        print("links:   from     to    sent  delivered  dropped  delayed  stale")
        for row in info["links"]:
            print(f"       {row['from']:>6} {row['to']:>6} {row['sent']:7d} {row['delivered']:10d} "
                  f"{row['dropped']:8d} {row['delayed']:8d} {row['stale']:6d}")  # fmt: skip


def json_text(info: InspectInfo) -> str:
    """``inspect --json``: every fact (the verification line is the text's)."""
    out = {k: v for k, v in info.items() if k != "verification_line"}
    return json.dumps(out, indent=2)
