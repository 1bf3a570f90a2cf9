"""`etswarm record`: the recorder as its own OS process (a thin shell over RecorderNode)."""

from __future__ import annotations

import sys
from pathlib import Path

from recorder.node import RecorderFailed, RecorderNode, RecorderSetupError


def record_main(run_id: str, connect: str, out: Path, timeout: float, credentials: Path | None = None) -> int:
    from security.member import join_as

    if out.exists() and out.is_dir():
        print(f"etswarm: error: --out {out}: is a directory", file=sys.stderr)
        return 2
    bus = join_as("recorder", connect, timeout, {"run id": run_id}, credentials)
    if bus is None:
        return 2
    try:
        verification = RecorderNode(bus, run_id, out, run_timeout=timeout).run()
    except RecorderSetupError as exc:
        print(f"etswarm: error: recorder: {exc}", file=sys.stderr)
        return 2
    except RecorderFailed as exc:
        print(f"etswarm: error: recorder: {exc}", file=sys.stderr)
        return 1
    finally:
        bus.close()
    state = "verified" if verification["ok"] else "MISMATCH"
    print(
        f"recorder: {verification['recorded_broadcasts']} broadcasts recorded, "
        f"{verification['rejected']} rejected, {state}; wrote {out}",
        file=sys.stderr,
    )
    return 0
