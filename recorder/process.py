"""`etswarm record`: the recorder as its own OS process (a thin shell over RecorderNode)."""

from __future__ import annotations

import signal
import sys
from pathlib import Path
from types import FrameType

from bus.keys import check_chunk
from recorder.node import RecorderNode, RecorderSetupError


def _terminate(signum: int, frame: FrameType | None) -> None:
    raise SystemExit(128 + signum)


def record_main(run_id: str, connect: str, out: Path, timeout: float) -> int:
    from bus.session import open_session
    from bus.transport import ZenohBus

    try:
        check_chunk("run id", run_id)
    except ValueError as exc:
        print(f"etswarm: error: {exc}", file=sys.stderr)
        return 2
    if out.exists() and out.is_dir():
        print(f"etswarm: error: --out {out}: is a directory", file=sys.stderr)
        return 2
    signal.signal(signal.SIGTERM, _terminate)
    try:
        session = open_session("client", connect=[connect], connect_timeout_ms=int(timeout * 1000))
    except Exception as exc:
        first = str(exc).split(" at ", 1)[0]
        print(f"etswarm: error: recorder: cannot reach a router at {connect} ({first})", file=sys.stderr)
        return 2
    bus = ZenohBus(session)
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
