"""`etswarm record`: the recorder as its own OS process (a thin shell over RecorderNode)."""

from __future__ import annotations

import sys
from pathlib import Path

from bus.keys import check_chunk
from recorder.node import RecorderNode, RecorderSetupError


def record_main(run_id: str, connect: str, out: Path, timeout: float) -> int:
    from bus.session import RouterUnreachable, connect_bus, exit_on_sigterm

    try:
        check_chunk("run id", run_id)
    except ValueError as exc:
        print(f"etswarm: error: {exc}", file=sys.stderr)
        return 2
    if out.exists() and out.is_dir():
        print(f"etswarm: error: --out {out}: is a directory", file=sys.stderr)
        return 2
    exit_on_sigterm()
    try:
        bus = connect_bus(connect, timeout)
    except RouterUnreachable as exc:
        print(f"etswarm: error: recorder: {exc}", file=sys.stderr)
        return 2
    try:
        verification = RecorderNode(bus, run_id, out, run_timeout=timeout).run()
    except RecorderSetupError as exc:
        print(f"etswarm: error: recorder: {exc}", file=sys.stderr)
        return 2
    finally:
        bus.close()
    state = "verified" if verification["ok"] else "MISMATCH"
    print(
        f"recorder: {verification['recorded_broadcasts']} broadcasts recorded, "
        f"{verification['rejected']} rejected, {state}; wrote {out}",
        file=sys.stderr,
    )
    return 0
