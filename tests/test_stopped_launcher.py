"""A stopped launcher gives the right cause (issue 29, class 6): SIGSTOP `etswarm run` past the
zenoh lease mid-run. The members that lose their coordinator leave with one line naming it (no
traceback: ``bus.close()`` absorbs zenoh's "close operation timed out"), and the run's one line
names the launcher that was stopped, not the agents."""

from __future__ import annotations

import contextlib
import os
import signal
import subprocess
import time
from pathlib import Path

import pytest

from tests.procs import CLI, fresh_endpoint, processes_of_run


@pytest.mark.processes
@pytest.mark.slow
def test_a_launcher_stopped_past_the_lease_is_named_and_no_member_prints_a_traceback(tmp_path: Path) -> None:
    """SIGSTOP for 14 s (the lease is 10 s), then SIGCONT: exit 1, the line names the launcher."""
    out, run_id = tmp_path / "out", f"stop{os.getpid()}"
    argv = [*CLI, "run", "paper-g1", "--t-end", "400", "--run-id", run_id, "--listen", fresh_endpoint(),
            "--out", str(out)]  # fmt: skip
    proc = subprocess.Popen(argv, stdin=subprocess.DEVNULL, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE,
                            text=True, start_new_session=True)  # fmt: skip
    try:
        deadline = time.monotonic() + 60
        rec = out / "recording.mcap"
        while not (rec.is_file() and rec.stat().st_size > 4096) and time.monotonic() < deadline:
            time.sleep(0.1)
        assert proc.poll() is None, proc.stderr.read() if proc.stderr else ""
        os.kill(proc.pid, signal.SIGSTOP)
        time.sleep(14)
        os.kill(proc.pid, signal.SIGCONT)
        _, err = proc.communicate(timeout=90)
    finally:
        with contextlib.suppress(ProcessLookupError):
            os.killpg(proc.pid, signal.SIGKILL)
        proc.wait(timeout=10)
    lines = [line for line in err.splitlines() if line.startswith("etswarm: error:")]
    assert proc.returncode == 1 and len(lines) == 1, err
    assert "this launcher" in lines[0] and "stopped" in lines[0], lines[0]
    for log in (out / "logs").glob("*.log"):
        text = log.read_text(errors="replace")
        assert "Traceback" not in text, f"{log.name}: {text[-600:]}"
    assert not processes_of_run(run_id)


class _Stuck:
    """A session whose router is gone: zenoh's close gives up with its own error."""

    def close(self) -> None:
        raise RuntimeError("close operation timed out! at /rust/zenoh/src/api/session.rs:123")


@pytest.mark.pure
def test_bus_close_absorbs_zenohs_close_timeout() -> None:
    """ZenohBus.close never raises: zenoh's error is kept (without its Rust location) for a line."""
    from etswarm.bus.transport import ZenohBus

    bus = ZenohBus(_Stuck())  # type: ignore[arg-type]
    bus.close()
    assert bus.close_error == "close operation timed out!"
