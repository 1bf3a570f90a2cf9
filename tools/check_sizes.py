"""Fails when a source file outside tests/ is over 400 lines: a module that large holds more than
one thing. Prints the offenders, one line each."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

LIMIT = 400
ROOT = Path(__file__).resolve().parent.parent
# mutants/: mutmut's copy (make mutation); .tools/ and node_modules/: the tests' outside tools
SKIP = {"tests", ".venv", ".git", "out", "build", "mutants", ".tools", "node_modules"}


def main() -> int:
    argparse.ArgumentParser(description=__doc__).parse_args()  # --help, and nothing else
    over = []
    for path in sorted(ROOT.rglob("*.py")):
        if SKIP & set(path.relative_to(ROOT).parts):
            continue
        lines = len(path.read_text().splitlines())
        if lines > LIMIT:
            over.append(f"{path.relative_to(ROOT)}: {lines} lines (limit {LIMIT})")
    for line in over:
        print(line)
    return 1 if over else 0


if __name__ == "__main__":
    sys.exit(main())
