"""Which modules run compiled: the mypyc build of the exact clock's own sources, when it is current.

``tools/native.py`` compiles :data:`COMPILED` into ``native/<package>/`` and writes there a hash of
their sources. A package whose ``__init__`` calls :func:`extend` then finds a compiled module ahead
of its source, but only while every source still hashes as it did at the build (an edited law is
never shadowed by an old one) and ``ETSWARM_PURE`` is unset. Compiled or not, the results are the
same bit for bit (``tests/test_native.py``); only the speed differs.
"""

from __future__ import annotations

import hashlib
import os
from functools import cache
from pathlib import Path

COMPILED = (
    "agents.law",
    "agents.vectors",
    "agents.acceptance",
    "agents.config",
    "agents.core",
    "agents.runtime",
    "agents.driver",
    "agents.virtual",
    "agents.realtime",
    "agents.node",
    "bus.wire",
    "bus.keys",
    "bus.plan",
    "faults.inbox",
    "coordinator.sequencer",
    "coordinator.simulate",
)
ROOT = Path(__file__).resolve().parents[1]
NATIVE_DIR = ROOT / "native"
STAMP_FILE = NATIVE_DIR / "sources.sha256"


def source_stamp() -> str:
    """A hash of the compiled modules' sources as they are now."""
    digest = hashlib.sha256()
    for module in COMPILED:
        digest.update(module.encode() + b"\0")
        digest.update((ROOT / (module.replace(".", "/") + ".py")).read_bytes())
    return digest.hexdigest()


@cache
def status() -> str:
    """``compiled``, or ``pure`` with the reason (``etswarm --version`` prints it)."""
    if os.environ.get("ETSWARM_PURE"):
        return "pure (ETSWARM_PURE is set)"
    try:
        built = STAMP_FILE.read_text().strip()
    except OSError:
        return "pure (not built: make native)"
    try:
        current = source_stamp()
    except OSError:  # an installed copy without its sources beside it: nothing to compare
        return "pure (sources not found)"
    return "compiled" if built == current else "pure (the sources changed since the build: make native)"


def extend(path: list[str], package: str) -> None:
    """Put ``native/<package>`` ahead of ``package``'s own folder in its ``__path__`` when current."""
    folder = NATIVE_DIR / package
    if status() == "compiled" and folder.is_dir():
        path.insert(0, str(folder))
