"""`etswarm inspect` and `etswarm report`: what a recording holds, and its figures.

A recording is read once, in bounded time and memory (:mod:`etswarm.recorder.mcap_records`), and every
message the commands use is validated on reading with the wire's models. ``inspect`` recounts
the broadcasts from the messages themselves and flags verification metadata that disagrees.
"""

from __future__ import annotations

import argparse
from pathlib import Path
from typing import TYPE_CHECKING

from etswarm.cli.files import FIGURES, Staging, check_out_files
from etswarm.cli.options import Failed, SubParsers, UsageError, add_json, add_verbose

if TYPE_CHECKING:
    from etswarm.faults.plan import FaultPlan
    from etswarm.recorder.mcap_io import Recording

def add_parsers(sub: SubParsers) -> None:
    p = sub.add_parser("inspect", help="what a recording holds: topics, counts, faults, verification")
    p.add_argument("recording", type=Path, metavar="FILE.mcap", help="a recording of `etswarm run`")
    add_json(p, "what the recording holds")
    add_verbose(p, "every topic, every agent's broadcasts and the links table")
    p.set_defaults(handler=cmd_inspect)

    p = sub.add_parser("report", help="draw the figures of a run from its recording alone")
    p.add_argument("recording", type=Path, metavar="FILE.mcap", help="a recording of `etswarm run`")
    p.add_argument("--out", required=True, type=Path, metavar="DIR", help="where the figures go")
    p.set_defaults(handler=cmd_report)


def read_recording_or_fail(path: Path) -> Recording:
    from etswarm.recorder.mcap_io import RecordingError, read_recording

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


def cmd_inspect(args: argparse.Namespace) -> int:
    from etswarm.cli.inspecting import inspect_info, json_text, print_inspect

    rec = read_recording_or_fail(args.recording)
    info, wrong = inspect_info(rec, args.recording)
    if args.json:
        print(json_text(info))
    else:
        print_inspect(info, args.verbose)
    if wrong and not rec.truncated:
        more = f" and {len(wrong) - 1} more" if len(wrong) > 1 else ""
        raise Failed(
            f"{args.recording}: the verification metadata disagrees with the recorded messages: "
            f"{wrong[0]}{more}"
        )
    return 0


def cmd_report(args: argparse.Namespace) -> int:
    from etswarm.topology.limits import HORIZON

    check_out_files(args.out, FIGURES)  # before the recording is read
    rec = read_recording_or_fail(args.recording)
    if rec.run["t_end"] > HORIZON.value():
        raise UsageError(
            f"{args.recording}: t_end {rec.run['t_end']:g} s is over the limit of {HORIZON.value():g} s "
            f"({HORIZON.hint()})"
        )
    with Staging(args.out) as stage:  # every figure, or none
        mismatches = draw_from_recording(args.recording, stage.folder, rec)
        line = wrote_line(stage, args.out)
        stage.commit()
    print(line)
    if mismatches:
        print(f"warning: replaying the recording disagreed with {mismatches} broadcast(s)")
    return 0


def wrote_line(stage: Staging, out: Path) -> str:
    """``wrote A, B and C to OUT/``: exactly the files staged, in the order of a run's files."""
    from etswarm.cli.files import RUN_FILES
    from etswarm.cli.printing import and_list

    names = sorted((p.name for p in stage.folder.iterdir()),
                   key=lambda n: (RUN_FILES.index(n) if n in RUN_FILES else len(RUN_FILES), n))  # fmt: skip
    return f"wrote {and_list(names) or 'nothing'} to {out}/"


def _recorded_plan(recording: Path, rec: Recording, agents: list[str], horizon: float) -> FaultPlan | None:
    """The run's fault plan as its recording holds it (for the windows the figures shade)."""
    from etswarm.faults.parse import parse_fault_plan
    from etswarm.faults.plan import FaultPlanError

    doc = rec.run.get("faults")
    if doc is None:
        return None
    try:
        return parse_fault_plan(doc, agents=agents, horizon=horizon, clock=str(rec.run["clock"]),
                                label=f"{recording}: the recorded fault plan")  # fmt: skip
    except FaultPlanError as exc:
        raise UsageError(str(exc)) from None


def draw_from_recording(recording: Path, out: Path, rec: Recording | None = None) -> int:
    """Figures from the recording alone (``rec``: already read); the number of broadcasts the
    replay disagreed with."""
    from etswarm.agents.core import ProtocolViolation
    from etswarm.figures.data import figure_data
    from etswarm.figures.plots import draw_figures, draw_timing
    from etswarm.recorder.replay import replay_recording
    from etswarm.topology.errors import TopologyError

    rec = rec if rec is not None else read_recording_or_fail(recording)
    try:
        topology, t_end, rep = replay_recording(rec, str(recording))
    except TopologyError:
        raise  # the recorded topology is not one: its own line, naming the file
    except (ValueError, ProtocolViolation) as exc:  # e.g. cut before every initial broadcast, or
        # broadcasts that no run of the law can give (a copy applied before it was sent)
        raise UsageError(f"{recording}: cannot replay the broadcasts: {exc}") from None
    realtime = rec.run["clock"] == "realtime"
    times = {r.agent: r.trigger_times for r in rep.reports}
    t_sf = max((r.saturated_until for r in rep.reports), default=0.0)
    plan = _recorded_plan(recording, rec, list(topology.agents), max(t_end, topology.horizon))
    crashes = {r.agent: r.crashed for r in rep.reports if r.crashed is not None}
    draw_figures(figure_data(topology, rep.traces, times, t_end, t_sf, crashes=crashes, faults=plan), out)
    if realtime:
        got = list(rec.summaries.values())
        draw_timing([1e3 * v for s in got for v in s["lateness"]],
                    [1e3 * v for s in got for v in s["delivery_delay"]], out)  # fmt: skip
    return rep.mismatches
