"""How often the library's source names ``typing.Any`` (issue 27: below 30), the tests and the
tools apart. Counts the word in annotations and expressions, not in imports or comments; each line
that names it is listed with ``--list``."""

from __future__ import annotations

import argparse
import io
import sys
import tokenize
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
PARTS = ("topology", "bus", "faults", "security", "agents", "figures", "recorder", "coordinator", "api",
         "cli")  # fmt: skip
LIMIT = 30


def uses(path: Path) -> list[int]:
    """The line of each ``Any`` name token in ``path`` outside its import statements."""
    lines = []
    importing = False
    for tok in tokenize.generate_tokens(io.StringIO(path.read_text()).readline):
        if tok.type == tokenize.NAME and tok.string in ("import", "from") and tok.start[1] == 0:
            importing = True
        elif tok.type == tokenize.NEWLINE:
            importing = False
        elif tok.type == tokenize.NAME and tok.string == "Any" and not importing:
            lines.append(tok.start[0])
    return lines


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--list", action="store_true", help="list every line that names Any")
    args = parser.parse_args()
    sources = sorted(p for part in PARTS for p in (ROOT / part).rglob("*.py"))
    files = [ROOT / "etswarm" / "__init__.py", *sources]
    total = 0
    for path in files:
        found = uses(path)
        total += len(found)
        if args.list:
            text = path.read_text().splitlines()
            for n in found:
                print(f"{path.relative_to(ROOT)}:{n}: {text[n - 1].strip()}")
    print(f"Any in the library: {total} (limit {LIMIT})")
    return 0 if total < LIMIT else 1


if __name__ == "__main__":
    sys.exit(main())
