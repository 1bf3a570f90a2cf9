"""Output that never stalls a run (issue 29): zenoh's own log kept off stdout, and writes to a
stream nobody reads (a paused ``| less``) bounded, dropped and counted instead of blocking.

Rules:

1. zenoh's log (with ``RUST_LOG`` set) is written by its Rust side to file descriptor 1. Once a
   process turns it on (:func:`divert_native_stdout`), fd 1 is a pipe drained by a thread of its
   own into the process's log file (the launcher's ``logs/launcher.log``) or, without one, into
   stderr; Python's ``sys.stdout`` keeps the real standard output, which then carries only the
   project's output (``--json`` stays JSON).
2. The drain writes to a file as it comes; to stderr (which a pipe may block) only what it can
   take within :data:`WAIT_S` (:func:`write_bounded`), the rest dropped and counted in
   :data:`DROPPED`: zenoh's threads never wait for a reader.
"""

from __future__ import annotations

import io
import os
import select
import sys
import threading
from pathlib import Path

WAIT_S = 0.05  # how long a write may wait for a blocked reader before its bytes are dropped
CHUNK = 4096  # a pipe that polls writable takes at least PIPE_BUF (4096 on Linux) without blocking
DROPPED = [0]  # bytes dropped because their reader did not take them (rule 2)


def write_bounded(fd: int, data: bytes, wait: float = WAIT_S) -> bool:
    """Write ``data`` to ``fd`` in chunks it can take without blocking, waiting at most ``wait``
    for each; what it cannot take is dropped and counted. True if everything was written."""
    view = memoryview(data)
    while view:
        try:
            _, ready, _ = select.select([], [fd], [], wait)
        except (OSError, ValueError):
            ready = []
        if not ready:
            DROPPED[0] += len(view)
            return False
        try:
            view = view[os.write(fd, view[:CHUNK]) :]
        except OSError:
            DROPPED[0] += len(view)
            return False
    return True


def _drain(source: int, dest: int, bounded: bool) -> None:
    while True:
        try:
            data = os.read(source, 1 << 16)
        except OSError:
            return
        if not data:
            return
        if bounded:
            write_bounded(dest, data)
        else:
            try:
                os.write(dest, data)
            except OSError:
                DROPPED[0] += len(data)


def divert_native_stdout(log: Path | None = None) -> None:
    """Rule 1: native writes to fd 1 go to ``log`` (appended; made if missing) or to stderr,
    bounded; ``sys.stdout`` is the real standard output from now on."""
    sys.stdout.flush()
    own = os.dup(1)
    read_end, write_end = os.pipe()
    os.dup2(write_end, 1)
    os.close(write_end)
    old = sys.stdout
    sys.stdout = io.TextIOWrapper(
        io.FileIO(own, "w"), encoding=getattr(old, "encoding", None) or "utf-8",
        errors=getattr(old, "errors", None) or "strict", line_buffering=getattr(old, "line_buffering", False),
    )  # fmt: skip
    if log is not None:
        log.parent.mkdir(parents=True, exist_ok=True)
        dest = os.open(log, os.O_WRONLY | os.O_CREAT | os.O_APPEND | os.O_NOFOLLOW | os.O_CLOEXEC, 0o644)
        bounded = False
    else:
        dest, bounded = 2, True
    threading.Thread(target=_drain, args=(read_end, dest, bounded), name="zenoh-log", daemon=True).start()
