"""Shared test helpers that start no process: topology documents to mutate, the CLI run
in-process, its one-line error contract, the exact clock's trigger times, polling to a deadline.

The helpers for real processes are in :mod:`tests.procs`; :mod:`tests.conftest` lists both and
holds the fixtures.
"""

from __future__ import annotations

import copy
import json
import re
import subprocess
import time
from collections.abc import Callable, Sequence
from typing import TYPE_CHECKING, Any

import yaml

from etswarm.topology.load import load_document

if TYPE_CHECKING:
    import pytest

PAPER_G1, _ = load_document("paper-g1")
PAPER_G1_LEADER, _ = load_document("paper-g1-leader")
ERROR_PREFIX = "etswarm: error: "


def paper_doc(leader: bool = False) -> dict[str, Any]:
    """A deep copy of a paper example's raw document, safe to mutate."""
    return copy.deepcopy(PAPER_G1_LEADER if leader else PAPER_G1)


def dump(doc: dict[str, Any]) -> str:
    return yaml.safe_dump(doc, sort_keys=False)


PROGRESS_LINE = re.compile(r"^etswarm: \[\d+ s\] ")


def assert_one_line_error(
    result: str | tuple[str, str] | subprocess.CompletedProcess[str],
    needle: str | None = None,
    *,
    status: int = 2,
) -> str:
    """The CLI's error contract: stderr is exactly one line ``etswarm: error: ...`` (holding
    ``needle``, if given) and no traceback; the line is returned, without its newline.

    ``result`` is the stderr text, a ``capsys.readouterr()`` (then stdout must be empty too),
    or a finished subprocess (then its exit status must be ``status`` and its stdout, if
    captured, empty).
    """
    if isinstance(result, subprocess.CompletedProcess):
        assert result.returncode == status, f"exit {result.returncode}, not {status}: {result.stderr}"
        out, err = result.stdout, result.stderr
    elif isinstance(result, tuple):
        out, err = result
    else:
        out, err = None, result
    assert "Traceback" not in err, err
    assert out is None or out == "", f"stdout is not empty: {out!r}"
    # a long run's plain progress lines (etswarm.cli.progress, "etswarm: [12 s] ...") may come before it
    err = "".join(line for line in err.splitlines(keepends=True) if not PROGRESS_LINE.match(line))
    assert err.endswith("\n") and err.count("\n") == 1, f"stderr is not one line: {err!r}"
    line = err[:-1]
    assert line.startswith(ERROR_PREFIX), line
    assert needle is None or needle in line, f"{needle!r} not in {line!r}"
    return line


def main_error(capsys: pytest.CaptureFixture[str], argv: Sequence[str], needle: str | None = None) -> str:
    """``etswarm argv`` in-process exits 2 with one line on stderr and nothing on stdout: the line."""
    from etswarm.cli.main import main

    assert main(list(argv)) == 2
    return assert_one_line_error(capsys.readouterr(), needle)


def main_json(capsys: pytest.CaptureFixture[str], argv: Sequence[str]) -> dict[str, Any]:
    """``etswarm argv`` in-process (``--json`` among them) exits 0: what it printed, parsed."""
    from etswarm.cli.main import main

    assert main(list(argv)) == 0
    doc = json.loads(capsys.readouterr().out)
    assert isinstance(doc, dict), doc
    return doc


def exact_trigger_times(name: str, t_end: float | None = None) -> dict[str, list[float]]:
    """Each agent's trigger times on the exact clock from x0 seed 0 (horizon ``t_end``, if given)."""
    from etswarm.coordinator.simulate import simulate
    from etswarm.topology import load_topology
    from etswarm.topology.initial import initial_states

    t = load_topology(name, {"horizon": t_end} if t_end is not None else None)
    return {r.agent: r.trigger_times for r in simulate(t, initial_states(t, 0)).reports}


def wait_until(cond: Callable[[], bool], timeout: float, what: str, every: float = 0.05) -> None:
    """Poll ``cond`` until it holds; AssertionError naming ``what`` after ``timeout`` seconds."""
    deadline = time.monotonic() + timeout
    while not cond():
        if time.monotonic() > deadline:
            raise AssertionError(f"timed out after {timeout} s waiting for {what}")
        time.sleep(every)
