"""Which modules run compiled: mypyc builds of their own sources, used only while those are current.

:mod:`etswarm.bus.build` (``make native``) compiles the modules each package names in its
``COMPILED`` (the exact clock, the agent's and the recorder's message paths) into
``native/<package>/`` (in an installed etswarm, ``etswarm/_native/``) and writes there a checksum
of their sources. A package whose ``__init__``
calls :func:`extend` then finds a compiled module ahead of its source, but only while every source
still checksums as at the build (an edited law is never shadowed by an old one) and
``ETSWARM_PURE`` is unset. Compiled or not, the results are the same bit for bit
(``tests/test_native.py``); only the speed differs.
"""

from __future__ import annotations

import os
import zlib
from collections.abc import Sequence
from functools import cache
from pathlib import Path

# Plain C extensions built beside them: module -> its C source (both kinds share the stamp)
C_EXTENSIONS = {"etswarm.bus._threadstate": "etswarm/bus/threadstate.c"}
# The folder holding the etswarm package (not resolved: in a checkout etswarm/bus is a link to bus/,
# and the sources are named through the package, as mypyc names the modules).
ROOT = Path(__file__).parents[2]
# A checkout builds into native/ beside the sources (git ignores it; `make native`); an installed
# etswarm (a wheel) into its own package folder, so that site-packages holds etswarm alone.
CHECKOUT = (ROOT / "pyproject.toml").is_file()
NATIVE_DIR = ROOT / "native" if CHECKOUT else ROOT / "etswarm" / "_native"
STAMP_FILE = NATIVE_DIR / "sources.txt"
# How to build it where it is missing: what `etswarm --version` tells
HOW_TO_BUILD = "make native" if CHECKOUT else "pip install mypy, then python -m etswarm.bus.build (needs cc)"


def source_of(module: str) -> Path:
    """The source file of a compiled module (``etswarm.agents.law`` -> ``etswarm/agents/law.py``)."""
    return ROOT / (module.replace(".", "/") + ".py")


def source_stamp(modules: Sequence[str]) -> str:
    """A checksum of ``modules``' sources as they are now: per module its name, size and CRC-32.
    Not hashlib: OpenSSL would cost every agent process 0.6 MiB of its own memory."""
    parts = []
    files = [(m, ROOT / C_EXTENSIONS[m] if m in C_EXTENSIONS else source_of(m)) for m in modules]
    for module, path in files:
        source = path.read_bytes()
        parts.append(f"{module}:{len(source)}:{zlib.crc32(source):08x}")
    return " ".join(parts)


@cache
def status() -> str:
    """``compiled``, or ``pure`` with the reason (``etswarm --version`` prints it)."""
    if os.environ.get("ETSWARM_PURE"):
        return "pure (ETSWARM_PURE is set)"
    try:
        built = STAMP_FILE.read_text().strip()
    except OSError:
        return f"pure (not built: {HOW_TO_BUILD})"
    try:  # the modules the build names, as they are now
        current = source_stamp([entry.rsplit(":", 2)[0] for entry in built.split()])
    except OSError:  # an installed copy without its sources beside it: nothing to compare
        return "pure (sources not found)"
    return "compiled" if built == current else f"pure (the sources changed since the build: {HOW_TO_BUILD})"


def extend(path: list[str], package: str) -> None:
    """Put ``native/<package as a path>`` ahead of ``package``'s own folder in its ``__path__`` when
    current (``package`` is the package's ``__name__``, e.g. ``etswarm.agents``)."""
    folder = NATIVE_DIR.joinpath(*package.split("."))
    if status() == "compiled" and folder.is_dir():
        path.insert(0, str(folder))
