"""`etswarm run`: the networked swarm, one OS process per agent, on the virtual or real-time clock."""

from __future__ import annotations

import argparse
import math
import signal
import sys
from pathlib import Path
from typing import TYPE_CHECKING

from etswarm.bus import shutdown
from etswarm.bus.clock import ClockKind
from etswarm.bus.options import endpoint_type, error_line, in_range, wait_seconds
from etswarm.bus.shutdown import Terminated
from etswarm.cli.files import Staging, check_out_dir, clear_run, make_dirs, remove_dirs, stage_run_outputs
from etswarm.cli.options import (
    Failed,
    SubParsers,
    UsageError,
    add_faults,
    add_force,
    add_initial_state,
    add_json,
    add_out,
    add_topology,
    add_verbose,
    faults_shown,
    request_of,
)
from etswarm.cli.printing import print_summary, wrote_line
from etswarm.cli.recordings import draw_from_recording

if TYPE_CHECKING:
    from etswarm.cli.progress import RunProgress

speed = in_range(
    float, lambda v: 0 < v <= 1000 and math.isfinite(v), "a number in (0, 1000]"
)


def add_parsers(sub: SubParsers) -> None:
    p = sub.add_parser("run", help="run the swarm as OS processes over zenoh (virtual or real-time clock)")
    add_topology(p)
    p.add_argument(
        "--clock", choices=(ClockKind.VIRTUAL, ClockKind.REALTIME), default=ClockKind.VIRTUAL,
        help="virtual (the coordinator grants each event; default) or realtime (every agent on wall time)",
    )  # fmt: skip
    p.add_argument(
        "--speed", type=speed, default=1.0, metavar="K", help="realtime: sim time = K x wall time (default 1)"
    )
    add_initial_state(p)
    add_out(p, "summary, recording, figures and logs (default out/RUN)")
    add_force(p)
    add_json(p, "the run summary")
    add_verbose(p, "a table of every agent")
    p.add_argument(
        "--live", nargs="?", type=int, const=8765, default=None, metavar="PORT",
        help="serve the running swarm to Foxglove on ws://127.0.0.1:PORT (default 8765; 0: any free port)",
    )  # fmt: skip
    p.add_argument("--run-id", metavar="RUN", help="run id (default: random)")
    p.add_argument(
        "--connect", type=endpoint_type("--connect"), metavar="ENDPOINT",
        help="use an existing zenoh router instead of embedding one",
    )  # fmt: skip
    p.add_argument(
        "--listen", type=endpoint_type("--listen", listen=True), metavar="ENDPOINT",
        help="embedded router endpoint (default tcp/127.0.0.1:free)",
    )  # fmt: skip
    p.add_argument("--external", action="store_true", help="start no processes: agents and recorder join")
    p.add_argument(
        "--secure", action="store_true",
        help="authenticated members, per-key access control on the router (credentials: OUT/credentials)",
    )  # fmt: skip
    p.add_argument(
        "--credentials", type=Path, metavar="DIR", help="with --secure: a folder from `etswarm credentials`"
    )
    p.add_argument("--tls", action="store_true", help="--secure over mutual TLS: a run CA, certificates")
    p.add_argument(
        "--step-timeout", type=wait_seconds, default=20.0, metavar="S",
        help="longest wait for one step, or any phase after joining, to make progress (default 20 s)",
    )  # fmt: skip
    add_faults(p)
    p.set_defaults(handler=cmd_run)


def cmd_run(args: argparse.Namespace) -> int:
    import uuid

    from etswarm.cli.checks import check_wall, listen_endpoint
    from etswarm.coordinator.launch import RunOptions, check_credentials, run_swarm
    from etswarm.coordinator.spec import RunFailed
    from etswarm.security.ids import check_run_id

    clock = ClockKind(args.clock)
    try:
        run_id = check_run_id(args.run_id) if args.run_id is not None else uuid.uuid4().hex[:8]
    except ValueError as exc:
        raise UsageError(f"--run-id: {exc}") from None
    request = request_of(args, clock, run_id, args.speed)
    topology, plan, t_end = request.topology, request.faults, request.t_end
    if args.speed != 1.0 and clock != ClockKind.REALTIME:
        raise UsageError("--speed: only the realtime clock has a speed")
    if clock == ClockKind.REALTIME:
        check_wall(t_end, args.speed)
    if plan is not None and plan.pauses and args.external:
        raise UsageError("--external: a pause needs the launcher to own the agent's process (SIGSTOP)")
    if args.credentials is not None and not (args.secure or args.tls):
        raise UsageError("--credentials: only a --secure run uses credentials")
    if args.live is not None and (args.secure or args.tls):
        from etswarm.recorder.live_server import NOT_SECURE

        raise UsageError(f"--live: {NOT_SECURE}")
    if args.live is not None and not 0 <= args.live <= 65535:
        raise UsageError(f"--live {args.live}: a port is from 0 to 65535")
    listen = None if args.listen is None else listen_endpoint("--listen", args.listen)
    out = args.out if args.out is not None else Path("out") / run_id
    check_out_dir(out, runs=True, force=args.force, keep=args.credentials)
    progress = None if args.json else _progress(t_end, topology.n, clock, args.speed)
    opts = RunOptions(
        out=out, connect=args.connect, listen=listen, external=args.external,
        step_timeout=args.step_timeout, progress=progress, secure=args.secure or args.tls,
        credentials=args.credentials, tls=args.tls, live=args.live,
        phase_progress=None if progress is None else progress.phase,
    )  # fmt: skip
    try:
        check_credentials(opts, run_id, topology)  # before anything is written
    except ValueError as exc:
        raise UsageError(str(exc)) from None
    made = _prepare(out, args.force, args.credentials)
    shutdown.install()  # the first SIGINT/SIGTERM interrupts, later ones are only noted
    if progress is not None:
        progress.start()
    try:
        summary = run_swarm(request, opts)
    except RunFailed as exc:
        _end(progress)
        print(error_line(f"run {run_id}:", f"{exc}; stopped every process of the run"), file=sys.stderr)
        return 1
    except KeyboardInterrupt as exc:
        _end(progress)
        if isinstance(exc, Terminated):
            print(f"etswarm: terminated (SIGTERM): stopped every process of run {run_id}", file=sys.stderr)
            return 128 + signal.SIGTERM
        print(f"etswarm: interrupted: stopped every process of run {run_id}", file=sys.stderr)
        return 130
    except ValueError as exc:  # found while setting up, before any process started
        _end(progress)
        _undo(out, made, generated=opts.secure and args.credentials is None)
        raise UsageError(str(exc)) from None
    finally:
        _end(progress)
    speed = args.speed if clock == ClockKind.REALTIME else None
    print_summary(summary, as_json=args.json, verbose=args.verbose, faults=faults_shown(request), speed=speed,
                  networked=True)  # fmt: skip
    # None with --external (the recorder is another command): then the figures are drawn from the
    # file a recorder was told to write in DIR, if there is one, and the "wrote" line does not name it
    recorded = summary.get("recording")
    own = None if recorded is None else Path(recorded)
    recording = own if own is not None else out / "recording.mcap"
    drawing = None if args.json else _progress(t_end, topology.n, clock, args.speed)
    try:
        with Staging(out) as stage:  # the summary and the figures appear together, or not at all
            stage_run_outputs(stage, summary, None)
            try:
                mismatches = _draw(recording, stage.folder, drawing) if recording.is_file() else None
            except UsageError as exc:  # the run itself is over and summarised: say so, and go on
                print(f"etswarm: warning: no figures: {exc}", file=sys.stderr)
                mismatches = None
            names = sorted(p.name for p in stage.folder.iterdir())
            stage.commit()
    except UsageError as exc:
        raise Failed(f"run {run_id}: {exc}") from None
    if not args.json:
        print(wrote_line(out, _written(out, names, own, opts.secure and args.credentials is None)))
        if mismatches:
            print(f"warning: replaying the recording disagreed with {mismatches} broadcast(s)")
    verification = summary["verification"]
    if not verification["ok"]:
        why = verification["disagreement"]
        print(error_line("the recording does not match the agents' counts" + (f": {why}" if why else "")),
              file=sys.stderr)  # fmt: skip
        return 1
    return 0


def _prepare(out: Path, force: bool, keep: Path | None) -> list[Path]:
    """The output folder, made (and with --force, cleared of the previous run); the folders made."""
    try:
        if force and out.is_dir():
            clear_run(out, keep)
        return make_dirs(out)
    except OSError as exc:
        raise UsageError(f"--out {out}: cannot write ({exc.strerror or exc})") from None


def _undo(out: Path, made: list[Path], generated: bool) -> None:
    """A run refused while it was set up leaves nothing: its generated credentials, the
    folders made for it."""
    import shutil

    if generated:
        shutil.rmtree(out / "credentials", ignore_errors=True)
    remove_dirs(made)


def _progress(t_end: float, n: int, clock: ClockKind, speed: float) -> RunProgress:
    """The run's progress display on stderr (etswarm.cli.progress)."""
    from etswarm.cli.progress import RunProgress

    if clock != ClockKind.REALTIME:
        return RunProgress(t_end)
    from etswarm.coordinator.realtime import start_lead

    return RunProgress(t_end, speed=speed, lead=start_lead(n))


def _draw(recording: Path, folder: Path, progress: RunProgress | None) -> int:
    """The figures from the recording, with their progress display."""
    if progress is None:
        return draw_from_recording(recording, folder)
    with progress.drawing(), progress:  # the phase first: the display opens on it
        return draw_from_recording(recording, folder)


def _written(out: Path, staged: list[str], recording: Path | None, credentials: bool) -> list[str]:
    """What this run wrote in ``out``: the staged files, and the recording (None: the run started
    no recorder), logs and generated credentials if there are any."""
    names = [n for n in staged if not n.endswith(".png")]
    if recording is not None and recording.is_file():
        names.append(recording.name if recording.parent == out else str(recording))
    if (out / "logs").is_dir() and any((out / "logs").iterdir()):
        names.append("logs/")
    if credentials and (out / "credentials").is_dir():
        names.append("credentials/")
    return names + [n for n in staged if n.endswith(".png")]


def _end(progress: RunProgress | None) -> None:
    if progress is not None:
        progress.stop()
