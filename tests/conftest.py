"""The suite's shared helpers, its fixtures, and its three layers.

Helpers (plain functions; import them from their module):

- :mod:`tests.helpers`, nothing that starts a process: ``assert_one_line_error`` (the CLI's
  one line ``etswarm: error: ...`` on stderr, exit 2), ``main_error`` and ``main_json`` (the
  CLI in-process: its error line, its ``--json`` output), ``exact_trigger_times``,
  ``wait_until``, ``paper_doc`` and ``dump``;
- :mod:`tests.procs`, real processes: ``run_cli`` and ``run_json`` (the CLI in a subprocess,
  its ``--json`` summary; the bench scripts use it too), ``start_run``, ``fresh_endpoint``,
  ``processes_of_run``, ``pid_of_agent`` and ``end_group`` (end a process group, reap it);
- :mod:`tests.strategies` (hypothesis) and :mod:`tests.swarm_threads` (a swarm on a MemoryBus).

Fixtures: ``endpoint``, a fresh loopback endpoint.

Layers: every test has exactly one of the markers ``pure`` (no threads, no network),
``threads`` (in-process MemoryBus swarms or threads) and ``processes`` (real OS processes or
zenoh sessions), from its module's ``pytestmark`` (or a parameter's marks); collection fails
otherwise. A test below ``processes`` that opens a zenoh session or starts a Python process,
or a ``pure`` test that starts a thread, fails saying so. ``make test-fast`` runs the two
lower layers.

``source_only`` marks a test that patches the law's or the core's functions or classes (to count
evaluations): with the compiled kernel in use it is skipped here, and ``tests/test_native.py`` runs
every such test again on the Python sources (``ETSWARM_PURE=1``).
"""

from __future__ import annotations

import os
import subprocess
import sys
import threading
from collections.abc import Sequence
from typing import Any

import pytest
import zenoh
from hypothesis import settings

from etswarm.bus import native
from tests.procs import fresh_endpoint

LAYERS = ("pure", "threads", "processes")

# `make mutation` runs the fast tests with --hypothesis-profile=mutation: the same draws for every
# mutant and no example database, so no mutant's verdict depends on the mutants tried before it.
settings.register_profile("mutation", derandomize=True, database=None)


def layers_of(item: pytest.Item) -> set[str]:
    return {m.name for m in item.iter_markers() if m.name in LAYERS}


@pytest.hookimpl(tryfirst=True)  # before -m deselects: every collected test is checked
def pytest_collection_modifyitems(config: pytest.Config, items: list[pytest.Item]) -> None:
    wrong = [f"  {item.nodeid}: {', '.join(sorted(layers_of(item))) or 'none'}" for item in items
             if len(layers_of(item)) != 1]  # fmt: skip
    if native.status() == "compiled":
        # Patching the law's own functions or classes reaches only its Python source.
        skip = pytest.mark.skip(reason="patches the law: run on the sources by tests/test_native.py")
        for item in items:
            if item.get_closest_marker("source_only"):
                item.add_marker(skip)
    if wrong:
        raise pytest.UsageError(
            "each test needs exactly one layer marker (pure, threads or processes): give its module "
            "a pytestmark (see tests/conftest.py); these have\n" + "\n".join(wrong)
        )


def _refuse(layer: str, what: str, needs: str = "processes") -> Any:
    def refused(*args: object, **kwargs: object) -> None:
        raise AssertionError(f"a {layer} test {what}: its module's layer is `{needs}`")

    return refused


def _is_python(args: Any) -> bool:
    argv: Sequence[Any] = [args] if isinstance(args, str | bytes | os.PathLike) else args
    if not argv:
        return False
    return argv[0] == sys.executable or os.path.basename(os.fsdecode(argv[0])).startswith("python")


@pytest.fixture(autouse=True)
def _stay_in_layer(request: pytest.FixtureRequest, monkeypatch: pytest.MonkeyPatch) -> None:
    """Below ``processes``: no zenoh session, no Python process; ``pure``: no thread either."""
    (layer,) = layers_of(request.node)
    if layer == "processes":
        return
    monkeypatch.setattr(zenoh, "open", _refuse(layer, "opened a zenoh session"))
    refused = _refuse(layer, "started a Python process")

    class NoPython(subprocess.Popen):  # type: ignore[type-arg]
        def __init__(self, args: Any, *rest: Any, **kwargs: Any) -> None:
            if _is_python(args):
                refused()
            super().__init__(args, *rest, **kwargs)

    monkeypatch.setattr(subprocess, "Popen", NoPython)
    if layer == "pure":
        monkeypatch.setattr(threading.Thread, "start", _refuse(layer, "started a thread", "threads"))


@pytest.fixture
def endpoint() -> str:
    """A loopback endpoint (``tcp/127.0.0.1:port``) on a port that was free a moment ago."""
    return fresh_endpoint()
