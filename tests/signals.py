"""Signals the way users send them, for tests/test_signals.py and bench/signals.py: `etswarm run` in
a session of its own (as a shell's job), two signals some milliseconds apart at a phase of the
run (joining, stepping, drawing the figures), or GNU `timeout` around it; then what is left.

A try passes when the launcher exits within a bound with the status of its first signal (or 0 if
the run was already over), and nothing of the run is left: no process naming its run id, no
zombie among the launcher's children, and the router's port closed.
"""

from __future__ import annotations

import contextlib
import os
import shutil
import signal
import socket
import subprocess
import time
from dataclasses import dataclass
from pathlib import Path

from tests.procs import CLI, fresh_endpoint, processes_of_run

EXIT_BOUND_S = 40.0  # a launcher must be gone this long after its first signal
PHASES = ("join", "steps", "figures")


@dataclass
class Try:
    phase: str
    gap_ms: float
    status: int | None  # None: still running after the bound (then killed)
    seconds: float
    left: list[int]  # processes of the run still alive
    port_open: bool
    stderr: str

    @property
    def ok(self) -> bool:
        return self.status is not None and not self.left and not self.port_open

    def line(self) -> str:
        return (f"{self.phase:8s} gap {self.gap_ms:4.0f} ms: exit {self.status} in {self.seconds:.1f} s, "
                f"{len(self.left)} left, port {'OPEN' if self.port_open else 'closed'}")  # fmt: skip


def _port_open(endpoint: str) -> bool:
    host, port = endpoint.split("/", 1)[1].rsplit(":", 1)
    with socket.socket() as s:
        s.settimeout(0.5)
        return s.connect_ex((host, int(port))) == 0


def _wait_for(cond: object, timeout: float) -> bool:
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        if callable(cond) and cond():
            return True
        time.sleep(0.01)
    return False


def _reached(phase: str, out: Path) -> bool:
    logs = out / "logs"
    if phase == "join":
        return logs.is_dir() and sum(1 for _ in logs.glob("agent-*.log")) >= 3
    if phase == "steps":  # the recorder has written its first chunk: the steps are on
        rec = out / "recording.mcap"
        return rec.is_file() and rec.stat().st_size > 4096
    return any(p.name.startswith(".etswarm-staging-") for p in out.iterdir()) if out.is_dir() else False


ARGS = {  # long enough that each phase lasts a while on a busy machine
    "join": ["random-50", "--t-end", "30"],
    "steps": ["paper-g1", "--t-end", "400"],
    "figures": ["random-30", "--t-end", "3"],
}


def signal_try(phase: str, gap_ms: float, out: Path, sigs: tuple[int, int] = (signal.SIGINT, signal.SIGINT),
               run_id: str | None = None) -> Try:  # fmt: skip
    """One try: start the run, wait for ``phase``, send ``sigs`` ``gap_ms`` apart to its process
    group (a terminal's Ctrl-C reaches the whole foreground job), and look at what is left."""
    shutil.rmtree(out, ignore_errors=True)  # a fresh folder: its files say which phase the run is in
    endpoint = fresh_endpoint()
    run_id = run_id or f"sig{os.getpid()}{int(time.monotonic() * 1000) % 100000}"
    argv = [*CLI, "run", *ARGS[phase], "--run-id", run_id, "--listen", endpoint, "--out", str(out), "--force"]
    proc = subprocess.Popen(argv, stdin=subprocess.DEVNULL, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE,
                            text=True, start_new_session=True)  # fmt: skip
    try:
        _wait_for(lambda: _reached(phase, out) or proc.poll() is not None, 120.0)
        return _signal_and_look(proc, phase, gap_ms, sigs, run_id, endpoint)
    finally:
        _reap(proc, run_id)


def timeout_try(seconds: float, out: Path, topology: str = "random-50") -> Try:
    """`timeout SECONDS etswarm run TOPOLOGY` (GNU timeout: SIGTERM to its child, then to its own
    process group, which holds the launcher), and what is left once timeout returns."""
    shutil.rmtree(out, ignore_errors=True)
    endpoint = fresh_endpoint()
    run_id = f"to{os.getpid()}{int(time.monotonic() * 1000) % 100000}"
    argv = ["timeout", f"{seconds:g}", *CLI, "run", topology, "--run-id", run_id, "--listen", endpoint,
            "--out", str(out), "--force"]  # fmt: skip
    start = time.monotonic()
    proc = subprocess.Popen(argv, stdin=subprocess.DEVNULL, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE,
                            text=True, start_new_session=True)  # fmt: skip
    try:
        try:
            _, err = proc.communicate(timeout=seconds + EXIT_BOUND_S)
            status: int | None = proc.returncode
        except subprocess.TimeoutExpired:
            status, err = None, ""
        took = time.monotonic() - start - seconds
        time.sleep(0.5)
        return Try("timeout", 0.0, status, took, processes_of_run(run_id), _port_open(endpoint), err)
    finally:
        _reap(proc, run_id)


def _signal_and_look(
    proc: subprocess.Popen[str], phase: str, gap_ms: float, sigs: tuple[int, int], run_id: str, endpoint: str
) -> Try:
    start = time.monotonic()
    for k, sig in enumerate(sigs):
        if k:
            time.sleep(gap_ms / 1000)
        with contextlib.suppress(ProcessLookupError):
            os.killpg(proc.pid, sig)
    try:
        _, err = proc.communicate(timeout=EXIT_BOUND_S)
        status: int | None = proc.returncode
    except subprocess.TimeoutExpired:
        status, err = None, ""
    took = time.monotonic() - start
    time.sleep(0.5)  # the children's own exits after the launcher's SIGKILL
    return Try(phase, gap_ms, status, took, processes_of_run(run_id), _port_open(endpoint), err)


def _reap(proc: subprocess.Popen[str], run_id: str) -> None:
    """Whatever the try left, ended by its ids (the launcher's session, the run's processes)."""
    with contextlib.suppress(ProcessLookupError):
        os.killpg(proc.pid, signal.SIGKILL)
    for pid in processes_of_run(run_id):
        with contextlib.suppress(ProcessLookupError):
            os.kill(pid, signal.SIGKILL)
    with contextlib.suppress(subprocess.TimeoutExpired):
        proc.wait(timeout=10)
    if proc.stderr:
        proc.stderr.close()
