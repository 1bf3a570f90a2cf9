"""Every exit bounded, whatever arrives when (issue 29): the signal handling of every process shell.

Rules:

1. The first SIGINT or SIGTERM interrupts the process where it is (``KeyboardInterrupt``, or
   :class:`Terminated` for SIGTERM, or what the shell asks for), and in the same handler turns
   both signals into a note: a second or third signal is counted, never raised. So it cannot land
   inside the ``finally`` that ends the processes and closes the zenoh session.
2. Clean-up runs shielded (:func:`shielded`): both signals noted while it runs (a first signal
   that comes during a normal clean-up is raised once it is done), an interruption that landed
   before the shield went up runs the clean-up again (it is idempotent), and a last-resort alarm
   ends the process (``os._exit``) after a bound, with one line saying what would not stop
   (SIGALRM, and faulthandler's C watchdog behind it: no Python thread). Only in a process whose
   shell called :func:`install` (the command line and the members): a program that uses the
   library (``etswarm.run`` in a notebook) is never ended by it, its clean-ups bounded by their own
   waits.
3. At the very end (:func:`leave`), threads that zenoh left behind (its non-daemon handler threads
   of a session that could not close) never keep the interpreter alive: after a bound, one line
   names them and the process exits with its status. Both signals are ignored from there on
   (the interpreter's finalization would put their default back: a late one would kill it).

Handlers are installed from the main thread (Python runs them there); elsewhere these do nothing.
"""

from __future__ import annotations

import contextlib
import faulthandler
import io
import os
import signal
import sys
import threading
from collections.abc import Callable
from typing import Any

SIGNALS = (signal.SIGINT, signal.SIGTERM)
CLEANUP_BOUND_S = 30.0  # the longest a shielded clean-up may take before the process is ended
THREADS_BOUND_S = 10.0  # the longest leftover threads may keep the interpreter once all is done


class Terminated(KeyboardInterrupt):
    """SIGTERM, ended like Ctrl-C but with its own status (128 + 15)."""

    status = 128 + signal.SIGTERM


def _raise_for(signum: int) -> None:
    if signum == signal.SIGTERM:
        raise Terminated
    raise KeyboardInterrupt


_noted: list[int] = []  # signals that came while interrupting was off (rule 1, 2)
_raise: list[Callable[[int], None]] = [_raise_for]
_installed: list[bool] = []  # install() ran: this process is an etswarm shell (rule 2's last resort)


def _note(signum: int, frame: object) -> None:
    _noted.append(signum)


def _quiet() -> bool:
    """Rule 1: both signals noted from now on; False off the main thread (nothing changed)."""
    if threading.current_thread() is not threading.main_thread():
        return False
    for sig in SIGNALS:
        signal.signal(sig, _note)
    return True


def _first(signum: int, frame: object) -> None:
    _quiet()
    _raise[0](signum)


def install(raising: Callable[[int], None] = _raise_for) -> None:
    """Rule 1 for this process: the first SIGINT or SIGTERM calls ``raising(signum)`` (which
    raises), every later one is only noted."""
    _raise[0] = raising
    _noted.clear()
    _installed[:] = [True]
    if threading.current_thread() is threading.main_thread():
        for sig in SIGNALS:
            signal.signal(sig, _first)


def exit_status(signum: int) -> None:
    """A ``raising`` for member processes: ``SystemExit(128 + signum)``, so ``finally`` runs."""
    raise SystemExit(128 + signum)


def _arm(what: str, status: int, bound: float) -> Callable[[], None]:
    """The last resort of rule 2, without a Python thread: SIGALRM after ``bound`` seconds writes
    the one line and ends the process; should the main thread be stuck in C code and never run
    that handler, faulthandler's own C thread ends it 5 s later (its traceback in the line's
    place). Returns the disarm. Nothing is armed in a process that did not :func:`install`: the
    library's caller owns its process (its alarm, its stderr, its life)."""
    if not _installed:
        return lambda: None
    main = threading.current_thread() is threading.main_thread()
    text = f"etswarm: error: {what} did not stop within {bound:g} s; exiting anyway\n"
    line = text.encode("utf-8", "replace")

    def alarm(signum: int, frame: object) -> None:
        try:
            os.write(2, line)
        finally:
            os._exit(status)

    before = signal.signal(signal.SIGALRM, alarm) if main else None
    if main:
        signal.setitimer(signal.ITIMER_REAL, bound)
    # the process's own stderr: a notebook's sys.stderr has no file descriptor (etswarm.run); with
    # none at all the alarm above still bounds the clean-up
    with contextlib.suppress(io.UnsupportedOperation, ValueError, AttributeError):
        faulthandler.dump_traceback_later(bound + 5.0, exit=True, file=sys.__stderr__ or sys.stderr)

    def disarm() -> None:
        faulthandler.cancel_dump_traceback_later()
        if main:
            signal.setitimer(signal.ITIMER_REAL, 0)
            signal.signal(signal.SIGALRM, before if before is not None else signal.SIG_DFL)

    return disarm


def shielded(cleanup: Callable[[], Any], what: str, bound: float = CLEANUP_BOUND_S, status: int = 1) -> None:
    """Rule 2: run ``cleanup`` with SIGINT and SIGTERM noted, again if an interruption lands in it
    before the shield is up, and end the process with ``status`` if it takes longer than
    ``bound`` seconds (``what`` names it in that line). A signal noted during a clean-up that no
    exception led to is raised (as its first) once the clean-up is done."""
    main = threading.current_thread() is threading.main_thread()
    before = [signal.getsignal(sig) for sig in SIGNALS] if main else []
    in_flight = sys.exc_info()[1] is not None
    disarm = _arm(what, status, bound)
    already = len(_noted)
    try:
        for _ in range(3):  # an interruption before _quiet() ran; after it none can come
            try:
                _quiet()
                cleanup()
                break
            except KeyboardInterrupt:
                in_flight = True
    finally:
        disarm()
        if main:
            for sig, handler in zip(SIGNALS, before, strict=True):
                if handler not in (None, _note):
                    signal.signal(sig, handler)
    fresh = _noted[already:]
    if fresh and not in_flight and before and before[0] is not _note:
        _raise[0](fresh[0])


def leave(status: int, bound: float = THREADS_BOUND_S) -> int:
    """Rule 3: ``status``, once every non-daemon thread has ended; if some are still alive after
    ``bound`` seconds, one line names them and the process exits at once with ``status``."""
    _quiet()
    others = [t for t in threading.enumerate() if t is not threading.current_thread() and not t.daemon]
    for t in others:
        t.join(timeout=bound / len(others))
    left = [t.name for t in others if t.is_alive()]
    if threading.current_thread() is threading.main_thread():
        # The interpreter's finalization puts SIG_DFL back in place of a Python handler: a signal
        # in the last milliseconds would end the process by it instead of with ``status``.
        for sig in SIGNALS:
            signal.signal(sig, signal.SIG_IGN)
    if left:
        with_names = ", ".join(left[:5]) + (f" and {len(left) - 5} more" if len(left) > 5 else "")
        try:
            sys.stdout.flush()
            sys.stderr.write(f"etswarm: warning: {len(left)} thread(s) would not end ({with_names})\n")
            sys.stderr.flush()
        finally:
            os._exit(status)
    return status
