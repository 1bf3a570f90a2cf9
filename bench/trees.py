"""Running another tree of the project beside this one (``bench/perf.py --baseline REV``).

A tree from before the one import package (commit 065cc5f and older) names its packages bare
(``cli.main``, ``coordinator.simulate``); one after it names them under ``etswarm.``. Run from its
own folder, each tree's packages come first on ``sys.path``, ahead of this venv's editable install.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path


def prefix(tree: Path) -> str:
    """``"etswarm."`` for a tree with the one import package, else ``""`` (its packages bare)."""
    return "etswarm." if (tree / "etswarm" / "__init__.py").exists() else ""


def cli(tree: Path) -> list[str]:
    """The tree's own command line, as ``python -m`` run from the tree's folder."""
    return [sys.executable, "-m", f"{prefix(tree)}cli.main"]


def code_for(tree: Path, code: str) -> str:
    """Python code written with ``etswarm.`` imports, for ``tree`` (bare names in an older tree)."""
    return code.replace("etswarm.", prefix(tree))


if __name__ == "__main__":  # a module the benchmarks import, not a benchmark: --help says so
    epilog = "imported by the bench/ scripts: runs nothing"
    argparse.ArgumentParser(description=__doc__, epilog=epilog).parse_args()
