"""zenoh's own log (RUST_LOG) is never on stdout and never blocks a run (issue 29, class 5): `run
--json` with RUST_LOG=debug prints JSON alone on stdout, zenoh's lines land in the launcher's
logs/launcher.log, and a run whose stdout and stderr are pipes nobody reads (a paused pager) still
finishes."""

from __future__ import annotations

import json
import os
import subprocess
from pathlib import Path

import pytest

from etswarm.bus.streams import DROPPED, write_bounded
from tests.procs import CLI, fresh_endpoint


@pytest.mark.processes
def test_rust_log_keeps_json_alone_on_stdout_and_zenohs_lines_in_the_launchers_log(tmp_path: Path) -> None:
    """RUST_LOG=debug: stdout parses as the summary; the launcher's zenoh log is in logs/."""
    out = tmp_path / "out"
    env = {**os.environ, "RUST_LOG": "debug"}
    argv = [*CLI, "run", "paper-g1", "--t-end", "0.3", "--json", "--listen", fresh_endpoint()]
    argv += ["--out", str(out)]
    proc = subprocess.run(argv, capture_output=True, text=True, timeout=180, env=env)
    assert proc.returncode == 0, proc.stderr[-2000:]
    assert json.loads(proc.stdout)["verification"]["ok"] is True
    assert "zenoh" in (out / "logs" / "launcher.log").read_text(errors="replace")


@pytest.mark.processes
@pytest.mark.slow
def test_a_run_whose_output_nobody_reads_still_finishes(tmp_path: Path) -> None:
    """stdout and stderr pipes never read until the end (a paused `2>&1 | less`), RUST_LOG=debug:
    the run ends by itself, verified, and its summary is all there when the reader comes back."""
    env = {**os.environ, "RUST_LOG": "debug"}
    argv = [*CLI, "run", "random-20", "--t-end", "1", "--json", "--listen", fresh_endpoint(), "--out",
            str(tmp_path / "out")]  # fmt: skip
    proc = subprocess.Popen(argv, stdout=subprocess.PIPE, stderr=subprocess.PIPE, env=env)
    try:
        status = proc.wait(timeout=240)  # nothing read meanwhile
        stdout = proc.stdout.read() if proc.stdout else b""
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
        for pipe in (proc.stdout, proc.stderr):
            if pipe:
                pipe.close()
    assert status == 0
    assert json.loads(stdout)["verification"]["ok"] is True


@pytest.mark.pure
def test_a_bounded_write_to_a_full_pipe_drops_and_counts_instead_of_blocking() -> None:
    """A pipe nobody reads takes 64 KiB; the rest of a write is dropped and counted, at once."""
    read_end, write_end = os.pipe()
    try:
        before = DROPPED[0]
        assert write_bounded(write_end, b"x" * (256 << 10), wait=0.01) is False
        assert DROPPED[0] - before == (256 << 10) - len(os.read(read_end, 1 << 20))
        assert write_bounded(write_end, b"y" * 10) is True
    finally:
        os.close(read_end)
        os.close(write_end)
