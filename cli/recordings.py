"""`etswarm inspect` and `etswarm report`: what a recording holds, and its figures.

A recording is read once, in bounded time and memory (:mod:`recorder.mcap_records`), and every
message the commands use is validated on reading with the wire's models. ``inspect`` recounts
the broadcasts from the messages themselves and flags verification metadata that disagrees.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path
from typing import TYPE_CHECKING, Any

from bus.data import JSONObject
from cli.files import Staging, check_out_dir
from cli.options import Failed, UsageError, add_json
from cli.printing import print_inspect

if TYPE_CHECKING:
    from coordinator.summary import LinkRow
    from recorder.mcap_io import Recording

def add_parsers(sub: Any) -> None:
    p = sub.add_parser("inspect", help="what a recording holds: topics, counts, faults, verification")
    p.add_argument("recording", type=Path, metavar="FILE.mcap", help="a recording of `etswarm run`")
    add_json(p, "what the recording holds")
    p.set_defaults(handler=cmd_inspect)

    p = sub.add_parser("report", help="draw the figures of a run from its recording alone")
    p.add_argument("recording", type=Path, metavar="FILE.mcap", help="a recording of `etswarm run`")
    p.add_argument("--out", required=True, type=Path, metavar="DIR", help="where the figures go")
    p.set_defaults(handler=cmd_report)


def read_recording_or_fail(path: Path) -> Recording:
    from recorder.mcap_io import RecordingError, read_recording

    if not path.is_file():  # a FIFO or a device is never opened (a FIFO would block)
        raise UsageError(f"{path}: {'not a file' if path.exists() else 'no such file'}")
    try:
        rec = read_recording(path)
    except RecordingError as exc:  # not MCAP, not what the recorder writes, or over a limit
        raise UsageError(f"{path}: {exc}") from None
    except OSError as exc:
        raise UsageError(f"{path}: cannot read ({exc.strerror or exc.__class__.__name__})") from None
    if not rec.run:  # empty, foreign, or cut before the recorder wrote the run description
        raise UsageError(f"{path}: not an etswarm recording (no etswarm.run metadata)")
    return rec


def _recorded_links(rec: Recording) -> list[LinkRow] | None:
    """The links table as the agents' recorded summaries give it (None: not every summary)."""
    from coordinator.simulate import link_rows
    from topology.load import topology_from_document

    agents = rec.run["agents"]
    if not agents or any(a not in rec.summaries for a in agents):
        return None
    topology = topology_from_document(rec.run["topology"], "the recording's topology")
    sums = rec.summaries
    sent = {a: int(s["broadcasts"]) for a, s in sums.items()}
    return link_rows(topology, sent, {a: s["links"] for a, s in sums.items()})


def _recorded_timing(rec: Recording) -> JSONObject:
    """lateness_ms and delivery_delay_ms {p50, p99, max} from a real-time run's recorded summaries."""
    from coordinator.summary import percentiles

    if rec.run.get("clock") != "realtime":
        return {}
    sums = list(rec.summaries.values())
    return {
        key: percentiles([1e3 * float(v) for s in sums for v in s[name]])
        for key, name in (("lateness_ms", "lateness"), ("delivery_delay_ms", "delivery_delay"))
    }


def recount(rec: Recording) -> JSONObject:
    """The verification as the recorded messages give it: each agent's recorded seqs against
    the count in its recorded summary (the recorder's own proof, redone from the file)."""
    from recorder.verify import verify_counts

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


def disagreements(claimed: JSONObject, counted: JSONObject) -> list[str]:
    """What the verification metadata says that the messages do not, one phrase each."""

    def differ(what: str, said: object, found: object) -> str:
        return f"{what} {json.dumps(said)} in the metadata, {json.dumps(found)} in the messages"

    out = [differ(k, claimed[k], counted[k]) for k in _COMPARED if k in claimed and claimed[k] != counted[k]]
    for agent, check in (claimed.get("agents") or {}).items():
        mine = counted["agents"].get(agent)
        if mine is None:
            out.append(f"the metadata checks agent {agent!r}, which the run does not have")
            continue
        out += [differ(f"agent {agent!r} {k}", check[k], mine[k]) for k in ("recorded", "sent", "ok")
                if check[k] != mine[k]]  # fmt: skip
    return out


def _verification_line(v: JSONObject, counted: JSONObject, wrong: list[str], truncated: bool) -> str:
    said = "ok" if v["ok"] else "FAILED"
    line = f"{said} ({v['recorded_broadcasts']} recorded, {v['sent_broadcasts']} sent)"
    if not wrong:
        return line + ", as the messages give"
    mine = "ok" if counted["ok"] else "FAILED"
    found = f"{mine} ({counted['recorded_broadcasts']} recorded, {counted['sent_broadcasts']} sent)"
    if truncated:
        return f"the metadata says {line}; the file was cut short after it, and what is left gives {found}"
    return f"the metadata says {line}, which DISAGREES with the messages: they give {found}"


def cmd_inspect(args: argparse.Namespace) -> int:
    from collections import Counter

    rec = read_recording_or_fail(args.recording)
    fault_counts = Counter(str(m["kind"]) for m in rec.faults)
    first, last = rec.first_ns, rec.last_ns
    duration = (last - first) / 1e9 if first is not None and last is not None else 0.0
    counts = dict(rec.broadcasts)
    counted = recount(rec)
    wrong = [] if rec.verification is None else disagreements(rec.verification, counted)
    info = {
        "recording": str(args.recording),
        "run_id": rec.run["run_id"],
        "topology": rec.run["topology"].get("name"),
        "clock": rec.run["clock"],
        "t_end": rec.run["t_end"],
        "duration_s": duration,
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
        "links": _recorded_links(rec),
        **_recorded_timing(rec),
    }
    if rec.verification is not None:
        info["verification_line"] = _verification_line(rec.verification, counted, wrong, rec.truncated)
    if args.json:
        info.pop("verification_line", None)
        print(json.dumps(info, indent=2))
    else:
        print_inspect(info)
    if wrong and not rec.truncated:
        more = f" and {len(wrong) - 1} more" if len(wrong) > 1 else ""
        raise Failed(
            f"{args.recording}: the verification metadata disagrees with the recorded messages: "
            f"{wrong[0]}{more}"
        )
    return 0


def cmd_report(args: argparse.Namespace) -> int:
    from topology.limits import HORIZON

    check_out_dir(args.out)
    rec = read_recording_or_fail(args.recording)
    if rec.run["t_end"] > HORIZON.value():
        raise UsageError(
            f"{args.recording}: t_end {rec.run['t_end']:g} s is over the limit of {HORIZON.value():g} s "
            f"({HORIZON.hint()})"
        )
    with Staging(args.out) as stage:  # every figure, or none
        mismatches = draw_from_recording(args.recording, stage.folder, rec)
        stage.commit()
    print(f"wrote trajectories.png, inputs.png and triggers.png to {args.out}/")
    if mismatches:
        print(f"warning: replaying the recording disagreed with {mismatches} broadcast(s)")
    return 0


def draw_from_recording(recording: Path, out: Path, rec: Recording | None = None) -> int:
    """Figures from the recording alone (``rec``: already read); the number of broadcasts the
    replay disagreed with."""
    from agents.core import ProtocolViolation
    from recorder.plots import draw_figures, draw_timing
    from recorder.replay import replay, replay_applied
    from topology.load import topology_from_document

    rec = rec if rec is not None else read_recording_or_fail(recording)
    topology = topology_from_document(rec.run["topology"], str(recording))
    t_end = float(rec.run["t_end"])
    realtime = rec.run["clock"] == "realtime"
    silence = rec.run.get("max_silence")
    max_silence = None if silence is None else float(silence)
    try:
        if realtime:
            sums = rec.summaries
            applied = {a: [(str(r[0]), int(r[1]), float(r[2])) for r in s["applied"]]
                       for a, s in sums.items()}  # fmt: skip
            crashed = {a: float(s["crashed"]) for a, s in sums.items() if s["crashed"] is not None}
            rep = replay_applied(topology, rec.states, applied, t_end, crashed, max_silence)
        else:
            rep = replay(topology, rec.states, t_end, rec.faults, max_silence)
    except (ValueError, ProtocolViolation) as exc:  # e.g. cut before every initial broadcast, or
        # broadcasts that no run of the law can give (a copy applied before it was sent)
        raise UsageError(f"{recording}: cannot replay the broadcasts: {exc}") from None
    idle = [a for a, trace in zip(topology.agents, rep.traces, strict=True) if not trace]
    if idle:  # e.g. a real-time summary that never applied a neighbour's initial broadcast
        raise UsageError(f"{recording}: cannot replay the broadcasts: agent {idle[0]} never began to move")
    times = {r.agent: r.trigger_times for r in rep.reports}
    t_sf = max((r.saturated_until for r in rep.reports), default=0.0)
    draw_figures(topology, rep.traces, times, t_end, t_sf, out)
    if realtime:
        got = list(rec.summaries.values())
        draw_timing([1e3 * v for s in got for v in s["lateness"]],
                    [1e3 * v for s in got for v in s["delivery_delay"]], out)  # fmt: skip
    return rep.mismatches
