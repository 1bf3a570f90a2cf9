"""`etswarm`: the parser, the dispatch, and the exit-code contract.

- 0: done; 1: a run that broke off or did not verify (one line naming the cause);
- 2: bad input of any kind (one line ``etswarm: error: ...`` on stderr, naming the item);
- 130: Ctrl-C; 143: SIGTERM (``etswarm run``);
- 141 (128 + SIGPIPE), quietly: stdout (or stderr) closed under us, ``etswarm ... | head``.
``--json`` output goes alone on stdout. Each command group's module adds its parsers with
``set_defaults(handler=...)``; the handler returns the exit status.
"""

from __future__ import annotations

import contextlib
import os
import signal
import sys
from collections.abc import Sequence

from etswarm.bus.options import error_line
from etswarm.bus.shutdown import Terminated
from etswarm.cli import deploy, members, network, recordings, run, simulate
from etswarm.cli.options import Failed, Parser, UsageError
from etswarm.coordinator.sequencer import EventBudgetExceeded
from etswarm.faults.plan import FaultPlanError
from etswarm.recorder.mcap_checks import RecordingError
from etswarm.topology.errors import TopologyError

EXIT_USAGE = 2
EXIT_FAILED = 1
EXIT_PIPE = 128 + signal.SIGPIPE
DOCS = "the contracts (topology format, summary keys, key expressions, fault plans): docs/design.md"


def build_parser() -> Parser:
    parser = Parser(
        prog="etswarm",
        description="Event-triggered bipartite consensus swarms on matrix-weighted networks, over zenoh.",
        epilog=DOCS,
    )
    from importlib.metadata import PackageNotFoundError, version

    try:
        ours = version("etswarm")
    except PackageNotFoundError:  # run from a source tree that was never installed
        ours = "unknown"
    from etswarm.bus.native import status

    # The kernel's state says how fast the exact clock runs here (the results are the same).
    parser.add_argument("--version", action="version", version=f"etswarm {ours} (kernel: {status()})")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND", parser_class=Parser)
    for group in (network, simulate, run, members, recordings, deploy):
        group.add_parsers(sub)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of the `etswarm` console script (``argv`` None: the process is ours, and no
    thread zenoh left behind keeps it alive past a bound: etswarm.bus.shutdown, rule 3)."""
    status = _main(argv)
    if argv is None:
        from etswarm.bus.shutdown import leave

        return leave(status)
    return status


def _main(argv: Sequence[str] | None) -> int:
    try:
        parser = build_parser()
        args = parser.parse_args(argv)
        if args.command is None:  # bare `etswarm`: what it can do, not an error
            parser.print_help()
            return 0
        status: int = args.handler(args)
        sys.stdout.flush()  # a closed pipe shows here, not in the interpreter's exit
        return status
    except BrokenPipeError:
        return _closed_pipe()
    except (UsageError, TopologyError, FaultPlanError, RecordingError, EventBudgetExceeded, Failed) as exc:
        # One line whatever a file name or value held (a newline in a path, say).
        return _say(error_line(exc), EXIT_FAILED if isinstance(exc, Failed) else EXIT_USAGE)
    except Terminated:
        return _say("etswarm: terminated (SIGTERM)", Terminated.status)
    except KeyboardInterrupt:
        return _say("etswarm: interrupted", 130)


def _say(line: str, status: int) -> int:
    try:
        print(line, file=sys.stderr)
        sys.stdout.flush()
    except BrokenPipeError:
        return _closed_pipe()
    return status


def _closed_pipe() -> int:
    """The reader of our output went away (``| head``): end quietly, and keep the interpreter
    from complaining when it flushes the dead stream again at exit."""
    devnull = os.open(os.devnull, os.O_WRONLY)
    for stream in (sys.stdout, sys.stderr):
        with contextlib.suppress(OSError, ValueError):
            os.dup2(devnull, stream.fileno())
    os.close(devnull)
    return EXIT_PIPE


if __name__ == "__main__":
    sys.exit(main())
