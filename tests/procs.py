"""Helpers for tests with real processes: fresh loopback endpoints, finding a run's processes."""

from __future__ import annotations

import contextlib
import os
import signal
import subprocess
import sys
import time
from collections.abc import Callable
from pathlib import Path

from bus.session import free_tcp_endpoint

CLI = [sys.executable, "-m", "cli.main"]


def fresh_endpoint() -> str:
    """A loopback endpoint on a port that was free a moment ago."""
    return free_tcp_endpoint("127.0.0.1")


def processes_of_run(run_id: str) -> list[int]:
    """PIDs of live processes whose command line names ``run_id`` (agents, recorder)."""
    found = []
    for entry in Path("/proc").iterdir():
        if not entry.name.isdigit() or int(entry.name) == os.getpid():
            continue
        try:
            cmd = (entry / "cmdline").read_bytes().split(b"\0")
            state = (entry / "stat").read_text().split()[2]
        except OSError:
            continue
        if run_id.encode() in cmd and state != "Z":
            found.append(int(entry.name))
    return found


def pid_of_agent(run_id: str, agent: str) -> int | None:
    for pid in processes_of_run(run_id):
        try:
            cmd = Path(f"/proc/{pid}/cmdline").read_bytes().split(b"\0")
        except OSError:
            continue
        if (
            b"agents.process" in cmd
            and agent.encode() in cmd[cmd.index(b"--id") + 1 : cmd.index(b"--id") + 2]
        ):
            return pid
    return None


def wait_until(cond: Callable[[], bool], timeout: float, what: str) -> None:
    deadline = time.monotonic() + timeout
    while not cond():
        if time.monotonic() > deadline:
            raise AssertionError(f"timed out after {timeout} s waiting for {what}")
        time.sleep(0.05)


def start_run(args: list[str], out: Path) -> subprocess.Popen[str]:
    return subprocess.Popen(
        [*CLI, "run", *args, "--out", str(out)],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )


def end_group(group: int, procs: list[subprocess.Popen[bytes]], sig: int = signal.SIGTERM) -> None:
    """End a test's process group by its id (``sig``, then SIGKILL what is left) and reap all."""
    with contextlib.suppress(ProcessLookupError):
        os.killpg(group, sig)
    for p in procs:
        try:
            p.wait(timeout=10)
        except subprocess.TimeoutExpired:
            p.kill()
            p.wait()
        if p.stderr:
            p.stderr.close()
