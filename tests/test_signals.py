"""Every exit bounded, whatever arrives when (issue 29, class 1), as users hit it: two Ctrl-Cs or
SIGTERMs 0 to 50 ms apart while the run joins, steps or draws its figures, and GNU `timeout`
around `run`. A few representative tries (bench/signals.py runs the sweep of 20 each): the
launcher exits with its first signal's status, and no process, zombie or open port is left."""

from __future__ import annotations

import signal
from pathlib import Path

import pytest

from tests.signals import signal_try, timeout_try

pytestmark = pytest.mark.processes


@pytest.mark.slow
@pytest.mark.parametrize(
    ("phase", "gap_ms", "sigs"),
    [("join", 0.0, (signal.SIGINT, signal.SIGINT)), ("steps", 20.0, (signal.SIGTERM, signal.SIGTERM)),
     ("steps", 1.0, (signal.SIGINT, signal.SIGTERM)), ("figures", 50.0, (signal.SIGINT, signal.SIGINT))],
)  # fmt: skip
def test_two_signals_end_the_run_and_leave_nothing(
    phase: str, gap_ms: float, sigs: tuple[int, int], tmp_path: Path
) -> None:
    """The second signal lands in the clean-up of the first: still one bounded exit, nothing left."""
    t = signal_try(phase, gap_ms, tmp_path / "out", sigs)
    assert t.status is not None, f"still running {t.seconds:.0f} s after the signals: {t.stderr}"
    assert t.status in (0, *(128 + s for s in sigs)), t.line() + "\n" + t.stderr  # 0: the run was over
    assert not t.left and not t.port_open, t.line()
    assert "Traceback" not in t.stderr, t.stderr


@pytest.mark.slow
def test_timeout_around_run_ends_it_and_leaves_nothing(tmp_path: Path) -> None:
    """`timeout 5 etswarm run random-50`: timeout's 124 in bounded time, nothing left."""
    t = timeout_try(5.0, tmp_path / "out")
    assert t.status == 124, t.line() + "\n" + t.stderr
    assert not t.left and not t.port_open, t.line()
    assert "Traceback" not in t.stderr, t.stderr


@pytest.mark.parametrize("stuck", ["time.sleep(60)", "threading.Event().wait()"])
def test_a_clean_up_that_never_ends_is_ended_after_its_bound_with_one_line(stuck: str) -> None:
    """The last resort: a shielded clean-up still running after its bound ends the process with
    the status given and one line naming what did not stop (no Python thread needed)."""
    import subprocess
    import sys

    code = ("import threading, time; from etswarm.bus.shutdown import install, shielded; install(); "
            f"shielded(lambda: {stuck}, 'the stuck part', bound=1.0, status=7)")  # fmt: skip
    proc = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=30)
    assert proc.returncode == 7
    assert proc.stderr == "etswarm: error: the stuck part did not stop within 1 s; exiting anyway\n"


def test_a_library_callers_process_is_never_ended_by_a_slow_clean_up() -> None:
    """In a program that uses the library (no shell installed the signal handling: etswarm.run in
    a notebook), a shielded clean-up past its bound is waited for, and the process lives on."""
    import subprocess
    import sys

    code = ("import time; from etswarm.bus.shutdown import shielded; "
            "shielded(lambda: time.sleep(2.0), 'the slow part', bound=0.5, status=7); "
            "print('alive')")  # fmt: skip
    proc = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=30)
    assert (proc.returncode, proc.stdout, proc.stderr) == (0, "alive\n", "")
