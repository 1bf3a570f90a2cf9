"""`etswarm record`: the recorder as its own OS process (a thin shell over RecorderNode).

``python -m etswarm.recorder.process`` is the entry point `run` starts.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from etswarm.bus.options import add_member_options, error_line, member_of
from etswarm.bus.shutdown import shielded
from etswarm.recorder.node import RecorderFailed, RecorderNode, RecorderSetupError


def record_main(run_id: str, connect: str, out: Path, timeout: float, credentials: Path | None = None) -> int:
    from etswarm.security.member import join_as

    why = _unwritable(out)
    if why is not None:
        print(error_line(f"--out {out}: {why}"), file=sys.stderr)
        return 2
    bus = join_as("recorder", connect, timeout, {"run id": run_id}, credentials)
    if bus is None:
        return 2
    try:
        verification = RecorderNode(bus, run_id, out, run_timeout=timeout).run()
    except RecorderSetupError as exc:
        print(error_line("recorder:", exc), file=sys.stderr)
        return 2
    except RecorderFailed as exc:
        print(error_line("recorder:", exc), file=sys.stderr)
        return 1
    finally:
        shielded(bus.close, "the recorder's zenoh session")
    state = "verified" if verification["ok"] else "MISMATCH"
    print(
        f"recorder: {verification['recorded_broadcasts']} broadcasts recorded, "
        f"{verification['rejected']} rejected, {state}; wrote {out}",
        file=sys.stderr,
    )
    return 0


def _unwritable(out: Path) -> str | None:
    """Why the recording cannot be written at ``out``, told before joining (None: it can be)."""
    import os

    from etswarm.bus.files import not_a_file

    if out.is_symlink():
        return "is a symbolic link (a recording is never written through one)"
    kind = not_a_file(out)
    if kind is not None:
        return f"is {kind}, not a regular file"
    folder = out.parent
    if not folder.is_dir():  # not yet: a launcher on another host may still be making it
        return None
    try:
        if os.statvfs(folder).f_flag & os.ST_RDONLY:
            return "cannot write (Read-only file system)"
    except OSError as exc:
        return f"cannot write ({exc.strerror})"
    if not os.access(folder, os.W_OK | os.X_OK):
        return "cannot write (Permission denied)"
    return None


def add_record_options(p: argparse.ArgumentParser) -> None:
    """The options of ``etswarm record`` (and of this module's entry point)."""
    p.add_argument("--out", required=True, type=Path, metavar="FILE.mcap", help="the recording to write")
    add_member_options(p)


def main(argv: list[str] | None = None) -> int:
    """``python -m etswarm.recorder.process --run-id R --connect E --out FILE``: the entry `run` uses."""
    parser = argparse.ArgumentParser(prog="etswarm record")
    add_record_options(parser)
    args = parser.parse_args(argv)
    m = member_of(args)
    return record_main(m.run_id, m.connect, args.out, m.timeout, m.credentials)


if __name__ == "__main__":
    sys.exit(main())
