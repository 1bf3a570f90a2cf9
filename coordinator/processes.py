"""The processes `etswarm run` starts: one process group, ended together by its id on any
exit path, and the fault plan's pauses (SIGSTOP, SIGCONT) on the real-time clock."""

from __future__ import annotations

import contextlib
import os
import signal
import subprocess
import threading
import time
from collections.abc import Collection
from dataclasses import dataclass, field
from pathlib import Path
from typing import IO

from etswarm.bus.files import refuse_unless_file
from etswarm.coordinator.lifecycle import LEASE_S
from etswarm.coordinator.spec import RunFailed


@dataclass
class ProcessGroup:
    """Child processes sharing one process group, ended together by its id."""

    logs: Path
    procs: dict[str, subprocess.Popen[bytes]] = field(default_factory=dict)
    pgid: int | None = None
    _files: list[IO[bytes]] = field(default_factory=list)

    def start(self, name: str, argv: list[str]) -> subprocess.Popen[bytes]:
        """Start ``argv`` logging to ``LOGS/name.log``; ValueError if a device, FIFO, socket or
        folder stands there (it would be written into, or block the open)."""
        self.logs.mkdir(parents=True, exist_ok=True)
        path = self.logs / f"{name}.log"
        refuse_unless_file(path, str(path))
        fd = os.open(path, os.O_WRONLY | os.O_CREAT | os.O_TRUNC | os.O_NOFOLLOW | os.O_CLOEXEC, 0o644)
        log = os.fdopen(fd, "wb")
        self._files.append(log)
        # The first child leads a new group in our session (a child in another session could
        # not join it); a terminal's Ctrl-C reaches only the foreground group, we end this one.
        group = 0 if self.pgid is None else self.pgid
        proc = subprocess.Popen(argv, stdin=subprocess.DEVNULL, stdout=log, stderr=log, process_group=group)
        if self.pgid is None:
            self.pgid = proc.pid
        self.procs[name] = proc
        return proc

    def cpu_seconds(self) -> float:
        """CPU time (user + system) used so far by this process and every child still running."""
        ticks = os.sysconf("SC_CLK_TCK")
        total = sum(os.times()[:2])
        for proc in self.procs.values():
            try:
                with open(f"/proc/{proc.pid}/stat") as f:
                    fields = f.read().rsplit(")", 1)[1].split()
            except OSError:
                continue  # already gone: not part of the swarm's steps any more
            total += (int(fields[11]) + int(fields[12])) / ticks  # utime, stime
        return total

    def check_alive(self, expected_gone: Collection[str] = ()) -> None:
        """RunFailed if a child exited early with an error (with the last line of its log);
        the children named in ``expected_gone`` (crashed by the fault plan) may be gone."""
        for name, proc in self.procs.items():
            code = proc.poll()
            if code not in (None, 0) and name not in expected_gone:
                raise RunFailed(f"{name} (pid {proc.pid}) exited with status {code}: {self.last_line(name)}")

    def stopped(self, name: str) -> str | None:
        """Why a live child is silent, if /proc says: stopped by a signal, or a zombie."""
        proc = self.procs.get(name)
        if proc is None or proc.poll() is not None:
            return None
        try:
            with open(f"/proc/{proc.pid}/stat") as f:
                state = f.read().rsplit(")", 1)[1].split()[0]
        except OSError:
            return None
        if state in ("T", "t"):
            return (
                f"its process is stopped (state {state}, e.g. SIGSTOP) and was silent for the zenoh "
                f"lease of {LEASE_S:g} s"
            )
        return None

    def last_line(self, name: str) -> str:
        try:
            lines = (self.logs / f"{name}.log").read_text(errors="replace").strip().splitlines()
        except OSError:
            return "(no log)"
        return lines[-1] if lines else "(empty log)"

    def wait(self, timeout: float) -> bool:
        deadline = time.monotonic() + timeout
        for proc in self.procs.values():
            try:
                proc.wait(timeout=max(deadline - time.monotonic(), 0.01))
            except subprocess.TimeoutExpired:
                return False
        return True

    def end(self) -> int:
        """SIGTERM the group, then SIGKILL what is left; the number of processes that needed it."""
        running = [p for p in self.procs.values() if p.poll() is None]
        if self.pgid is not None:
            for sig, grace in ((signal.SIGTERM, 3.0), (signal.SIGKILL, 3.0)):
                try:
                    os.killpg(self.pgid, sig)
                except ProcessLookupError:
                    break
                if self.wait(grace):
                    break
        for proc in self.procs.values():
            if proc.poll() is None:
                proc.kill()
                proc.wait()
        for f in self._files:
            f.close()
        return len(running)


class Pauses:
    """The plan's pauses on the real-time clock: SIGSTOP at ``at``, SIGCONT ``duration`` later
    (sim seconds), sent by the launcher, which owns the processes, on its own thread."""

    def __init__(self, group: ProcessGroup, pauses: tuple[tuple[str, float, float], ...]) -> None:
        self.group = group
        self.pauses = pauses
        self.started = False
        self._cancel = threading.Event()

    def start(self, t0: float, speed: float) -> None:
        self.started = True
        for agent, at, duration in self.pauses:
            proc = self.group.procs[f"agent-{agent}"]
            threading.Thread(
                target=self._pause, args=(proc, t0 + at / speed, duration / speed), daemon=True
            ).start()

    def _pause(self, proc: subprocess.Popen[bytes], at_wall: float, for_s: float) -> None:
        if self._cancel.wait(max(0.0, at_wall - time.time())):
            return
        with contextlib.suppress(ProcessLookupError):
            proc.send_signal(signal.SIGSTOP)
            self._cancel.wait(for_s)
            proc.send_signal(signal.SIGCONT)  # also when the run ends early: never leave it stopped

    def cancel(self) -> None:
        self._cancel.set()
