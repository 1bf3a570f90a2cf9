"""Helpers for tests with real processes: the CLI in a subprocess and its --json summary, fresh
loopback endpoints, finding a run's processes, ending a process group.

The bench scripts use :func:`run_json` too (they put the repository root on ``sys.path``).
"""

from __future__ import annotations

import contextlib
import json
import os
import signal
import subprocess
import sys
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from etswarm.bus.session import free_tcp_endpoint

CLI = [sys.executable, "-m", "etswarm.cli.main"]


class CliFailed(AssertionError):
    """``etswarm`` exited non-zero where a summary was expected (the message ends with its stderr)."""

    def __init__(self, argv: Sequence[str], proc: subprocess.CompletedProcess[str]) -> None:
        self.returncode = proc.returncode
        self.stderr = proc.stderr
        super().__init__(f"etswarm {' '.join(argv)} exited {proc.returncode}: {proc.stderr.strip()}")


def run_cli(
    argv: Sequence[str], timeout: float = 60, cwd: Path | None = None
) -> subprocess.CompletedProcess[str]:
    """``etswarm argv`` in a subprocess to its end, stdout and stderr captured as text."""
    return subprocess.run([*CLI, *argv], capture_output=True, text=True, timeout=timeout, cwd=cwd)


def run_json(argv: Sequence[str], timeout: float = 300, cwd: Path | None = None) -> dict[str, Any]:
    """``etswarm argv --json`` in a subprocess (``--json`` added if missing): its summary, parsed
    from stdout (which holds nothing else); :class:`CliFailed` if it exits non-zero."""
    args = list(argv) if "--json" in argv else [*argv, "--json"]
    proc = run_cli(args, timeout, cwd)
    if proc.returncode != 0:
        raise CliFailed(args, proc)
    summary = json.loads(proc.stdout)
    if not isinstance(summary, dict):
        raise CliFailed(args, proc)
    return summary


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
            b"etswarm.agents.process" in cmd
            and agent.encode() in cmd[cmd.index(b"--id") + 1 : cmd.index(b"--id") + 2]
        ):
            return pid
    return None


def start_run(args: list[str], out: Path) -> subprocess.Popen[str]:
    return subprocess.Popen(
        [*CLI, "run", *args, "--out", str(out)],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )


def end_group(group: int, procs: list[subprocess.Popen[bytes]], sig: int = signal.SIGTERM) -> None:
    """End a test's process group: ``sig`` to the whole group by its id, then SIGKILL to any of
    ``procs`` still running 10 s later; reap them all and close their pipes."""
    with contextlib.suppress(ProcessLookupError):
        os.killpg(group, sig)
    for p in procs:
        try:
            p.wait(timeout=10)
        except subprocess.TimeoutExpired:
            p.kill()
            p.wait()
        for pipe in (p.stdout, p.stderr):
            if pipe:
                pipe.close()
