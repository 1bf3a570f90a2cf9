"""`etswarm inspect` and `etswarm report`: what a recording holds, and its figures."""

from __future__ import annotations

import argparse
import json
from pathlib import Path
from typing import TYPE_CHECKING, Any

from bus.data import JSONObject
from cli.files import check_out_dir
from cli.options import UsageError, add_json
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

    if not path.is_file():
        raise UsageError(f"{path}: {'not a file' if path.exists() else 'no such file'}")
    try:
        rec = read_recording(path)
    except RecordingError as exc:  # not MCAP, or not what the recorder writes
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

    agents = rec.run.get("agents") or []
    if not agents or any(a not in rec.summaries for a in agents) or "topology" not in rec.run:
        return None
    topology = topology_from_document(rec.run["topology"], "the recording's topology")
    sums = rec.summaries
    sent = {a: int(s.get("broadcasts", 0)) for a, s in sums.items()}
    return link_rows(topology, sent, {a: s.get("links") or {} for a, s in sums.items()})


def _recorded_timing(rec: Recording) -> JSONObject:
    """lateness_ms and delivery_delay_ms {p50, p99, max} from a real-time run's recorded summaries."""
    from coordinator.summary import percentiles

    if rec.run.get("clock") != "realtime":
        return {}
    sums = list(rec.summaries.values())
    return {
        key: percentiles([1e3 * float(v) for s in sums for v in s.get(name) or []])
        for key, name in (("lateness_ms", "lateness"), ("delivery_delay_ms", "delivery_delay"))
    }


def cmd_inspect(args: argparse.Namespace) -> int:
    from collections import Counter

    rec = read_recording_or_fail(args.recording)
    fault_counts = Counter(str(m.get("kind")) for m in rec.faults)
    first, last = rec.first_ns, rec.last_ns
    duration = (last - first) / 1e9 if first is not None and last is not None else 0.0
    counts = dict(rec.broadcasts)
    info = {
        "recording": str(args.recording),
        "run_id": rec.run.get("run_id"),
        "topology": (rec.run.get("topology") or {}).get("name"),
        "clock": rec.run.get("clock"),
        "t_end": rec.run.get("t_end"),
        "duration_s": duration,
        "messages": sum(rec.topic_counts.values()),
        "topics": dict(sorted(rec.topic_counts.items())),
        "broadcasts": {a: counts.get(a, 0) for a in rec.run.get("agents", sorted(counts))},
        "total_broadcasts": sum(counts.values()),
        "control_messages": rec.control_messages,
        "rejected": rec.rejected,
        "truncated": rec.truncated,
        "verification": rec.verification,
        "security": rec.run.get("security", "off"),
        "faults": {k: fault_counts.get(k, 0) for k in ("drop", "delay", "stale", "crash")},
        "links": _recorded_links(rec),
        **_recorded_timing(rec),
    }
    if args.json:
        print(json.dumps(info, indent=2))
    else:
        print_inspect(info)
    return 0


def cmd_report(args: argparse.Namespace) -> int:
    from topology.limits import HORIZON

    rec = read_recording_or_fail(args.recording)
    if rec.run["t_end"] > HORIZON.value():
        raise UsageError(
            f"{args.recording}: t_end {rec.run['t_end']:g} s is over the limit of {HORIZON.value():g} s "
            f"({HORIZON.hint()})"
        )
    check_out_dir(args.out)
    mismatches = draw_from_recording(args.recording, args.out)
    print(f"wrote trajectories.png, inputs.png and triggers.png to {args.out}/")
    if mismatches:
        print(f"warning: replaying the recording disagreed with {mismatches} broadcast(s)")
    return 0


def draw_from_recording(recording: Path, out: Path) -> int:
    """Figures from the recording alone; the number of broadcasts the replay disagreed with."""
    from recorder.mcap_io import read_recording
    from recorder.plots import draw_figures, draw_timing
    from recorder.replay import replay, replay_applied
    from topology.load import topology_from_document

    rec = read_recording(recording)
    if "topology" not in rec.run or "t_end" not in rec.run:
        raise UsageError(f"{recording}: the recording holds no run description (topology, t_end)")
    topology = topology_from_document(rec.run["topology"], str(recording))
    t_end = float(rec.run["t_end"])
    realtime = rec.run.get("clock") == "realtime"
    silence = rec.run.get("max_silence")
    max_silence = None if silence is None else float(silence)
    try:
        if realtime:
            sums = rec.summaries
            applied = {a: [(str(r[0]), int(r[1]), float(r[2])) for r in s.get("applied") or []]
                       for a, s in sums.items()}  # fmt: skip
            crashed = {a: float(s["crashed"]) for a, s in sums.items() if s.get("crashed") is not None}
            rep = replay_applied(topology, rec.states, applied, t_end, crashed, max_silence)
        else:
            rep = replay(topology, rec.states, t_end, rec.faults, max_silence)
    except ValueError as exc:  # e.g. a file cut short before every initial broadcast
        raise UsageError(f"{recording}: cannot replay the broadcasts: {exc}") from None
    times = {r.agent: r.trigger_times for r in rep.reports}
    t_sf = max((r.saturated_until for r in rep.reports), default=0.0)
    draw_figures(topology, rep.traces, times, t_end, t_sf, out)
    if realtime:
        got = list(rec.summaries.values())
        draw_timing([1e3 * v for s in got for v in s.get("lateness") or []],
                    [1e3 * v for s in got for v in s.get("delivery_delay") or []], out)  # fmt: skip
    return rep.mismatches
