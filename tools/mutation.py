"""`make mutation`: mutmut 3 over the pure cores, then the score per module.

    python tools/mutation.py [--jobs N] MODULE ...          run what has no verdict yet, then the table
    python tools/mutation.py --each [--last M] MODULE ...   every mutant again, one run per module, timed
    python tools/mutation.py --report MODULE ...            the table from the verdicts already there
    python tools/mutation.py --survivors MODULE ...         the table, then every survivor's diff

By default one plain ``mutmut run``, after one that tests no mutant but makes them all, and the
listed equivalents marked survived without running them (no test can fail on them; each would run
every test that reaches its function): mutmut keeps each mutant's verdict in mutants/ and tests again
only the mutants that have none (all of them on the first run; afterwards those of a changed
function, or of a function whose tests changed). ``--each`` re-runs every mutant of each module in
a run of its own and prints its time; ``--last MODULE`` does that for MODULE after the others.
mutmut's configuration is ``[tool.mutmut]`` in pyproject.toml (the fast tests only, derandomized
Hypothesis). Its working files are in mutants/ (one .meta file of verdicts per mutated source
file); mutmut's output goes to mutants/logs/ (cores.log for a run of several modules).

A mutant counts as killed when a test failed (or it ran past its CPU limit: a timeout, or was
killed by it). A mutant listed in tools/mutation_equivalents.txt, matched by its function and
the lines it changes (not by its number, which moves when the source does), is equivalent: no
output can differ (docs/architecture.md, "Equivalent mutants"), so its verdict, survived or not
yet retested, does not count. The score is killed over the mutants that are not equivalent;
"other" are mutants without a verdict (not run yet, or reset by mutmut after a test changed).
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import time
from dataclasses import dataclass, field
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
MUTANTS = ROOT / "mutants"
EQUIVALENTS = Path(__file__).resolve().parent / "mutation_equivalents.txt"
MUTMUT = Path(sys.executable).parent / "mutmut"
# mutmut's exit codes (mutmut.stats.status_by_exit_code): 1 and 3 a failing test, 24, 36, 152,
# 255 and -24 a timeout, -9 and -11 killed by a signal (the CPU limit's SIGKILL).
KILLED = {1, 3, 24, 36, 152, 255, -24, -9, -11}
SURVIVED = {0}
NO_TESTS = {5, 33}
WIDTHS = (7, 9, 11, 6, 6, 7)


@dataclass
class Score:
    module: str
    killed: int = 0
    survived: list[str] = field(default_factory=list)
    equivalent: list[str] = field(default_factory=list)
    other: list[str] = field(default_factory=list)  # not checked, skipped, suspicious
    seconds: float | None = None

    @property
    def total(self) -> int:
        return self.killed + len(self.survived) + len(self.equivalent) + len(self.other)

    @property
    def score(self) -> float:
        live = self.total - len(self.equivalent)
        return self.killed / live if live else 1.0


def meta_path(module: str) -> Path:
    return MUTANTS / (module.replace(".", "/") + ".py.meta")


def load_equivalents() -> set[tuple[str, str, str]]:
    """(function, removed line, added line) of each equivalent mutant, stripped of blanks."""
    out = set()
    for raw in EQUIVALENTS.read_text().splitlines():
        if not raw.strip() or raw.startswith("#"):
            continue
        function, removed, added, _why = (part.strip() for part in raw.split(" || "))
        out.add((function, removed, added))
    return out


def diff_of(name: str, module: str) -> str:
    """The mutant's diff against its function, as ``mutmut show`` prints it."""
    from mutmut.mutation.diff_apply import get_diff_for_mutant  # the venv's mutmut (the test extra)

    return get_diff_for_mutant(name, path=module.replace(".", "/") + ".py")


def signature(name: str, diff: str) -> tuple[str, str, str]:
    """A survivor as the equivalents file names it: its function and the one line it changes."""
    removed = " ".join(
        x[1:].strip() for x in diff.splitlines() if x.startswith("-") and not x.startswith("---")
    )
    added = " ".join(
        x[1:].strip() for x in diff.splitlines() if x.startswith("+") and not x.startswith("+++")
    )
    return name.partition("__mutmut_")[0], removed, added


def score_of(module: str, equivalents: set[tuple[str, str, str]], diffs: dict[str, str]) -> Score:
    s = Score(module)
    path = meta_path(module)
    if not path.exists():
        return s
    codes: dict[str, int | None] = json.loads(path.read_text())["exit_code_by_key"]
    for name, code in sorted(codes.items()):
        if code in KILLED:
            s.killed += 1
            continue
        diffs[name] = diff_of(name, module)
        if signature(name, diffs[name]) in equivalents:  # whatever its last verdict (none: not rerun yet)
            s.equivalent.append(name)
        elif code in SURVIVED or code in NO_TESTS:
            s.survived.append(name)
        else:
            s.other.append(name)
    return s


def configured_modules() -> list[str]:
    """The modules mutmut mutates, as ``[tool.mutmut] only_mutate`` names them (one list: the
    Makefile and the docs take it from there): ``etswarm/agents/law.py`` -> ``etswarm.agents.law``."""
    import tomllib

    config = tomllib.loads((ROOT / "pyproject.toml").read_text())["tool"]["mutmut"]
    return [path.removesuffix(".py").replace("/", ".") for path in config["only_mutate"]]


def mark_equivalents(modules: list[str], equivalents: set[tuple[str, str, str]]) -> int:
    """Give each listed equivalent mutant that has no verdict yet the verdict it would earn,
    survived, so that ``mutmut run`` does not spend the whole of its tests' time on it (an
    equivalent runs every test that reaches its function, and none can fail); the count marked.
    Only mutants of a function named in the list are diffed."""
    functions = {function for function, _removed, _added in equivalents}
    marked = 0
    for module in modules:
        path = meta_path(module)
        if not path.exists():
            continue
        meta = json.loads(path.read_text())
        codes: dict[str, int | None] = meta["exit_code_by_key"]
        for name, code in codes.items():
            listed = code is None and name.partition("__mutmut_")[0] in functions
            if listed and signature(name, diff_of(name, module)) in equivalents:
                codes[name] = 0
                marked += 1
        path.write_text(json.dumps(meta, indent=4))
    return marked


NO_MUTANT = "zz_no_such_module"  # a filter that matches no mutant: mutmut makes them all, tests none


def run_mutmut(modules: list[str], jobs: int, log_name: str) -> float:
    """One ``mutmut run``: every mutant of ``modules`` again, or (none given) those without a verdict;
    its output to mutants/logs/LOG_NAME.log. With ``[NO_MUTANT]`` mutmut makes the mutants and
    the tests' coverage, then stops at its filter ("nothing matches"): expected, not a failure."""
    logs = MUTANTS / "logs"
    logs.mkdir(parents=True, exist_ok=True)
    start = time.monotonic()
    with (logs / f"{log_name}.log").open("w") as log:
        proc = subprocess.run(
            [MUTMUT, "run", "--max-children", str(jobs), *(f"{m}.*" for m in modules)],
            cwd=ROOT,
            stdout=log,
            stderr=log,
            check=False,
        )
    seconds = time.monotonic() - start
    if modules == [NO_MUTANT] and "nothing matches" in (logs / f"{log_name}.log").read_text()[-2000:]:
        print(f"mutants made: {seconds:.0f} s", flush=True)
        return seconds
    if proc.returncode != 0:
        print(
            f"{log_name}: mutmut failed (exit {proc.returncode}), see {logs / log_name}.log", file=sys.stderr
        )
    print(f"{', '.join(modules) or 'mutmut run'}: {seconds:.0f} s", flush=True)
    return seconds


def _row(s: Score) -> str:
    cells = (s.killed, len(s.survived), len(s.equivalent), len(s.other), s.total, f"{100 * s.score:.1f}%")
    line = f"{s.module:<24} " + " ".join(f"{c:>{w}}" for c, w in zip(cells, WIDTHS, strict=True))
    return line + (f"   ({s.seconds:.0f} s)" if s.seconds is not None else "")


def table(scores: list[Score]) -> str:
    """killed / survived / equivalent / other / total / score per module, then all of them."""
    names = ("killed", "survived", "equivalent", "other", "total", "score")
    head = f"{'module':<24} " + " ".join(f"{k:>{w}}" for k, w in zip(names, WIDTHS, strict=True))
    total = Score("all", sum(s.killed for s in scores))
    for s in scores:
        total.survived += s.survived
        total.equivalent += s.equivalent
        total.other += s.other
    rule = "-" * len(head)
    return "\n".join([head, rule, *(_row(s) for s in scores), rule, _row(total)])


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument(
        "modules", nargs="*",
        help="dotted module names, e.g. etswarm.agents.law (default: pyproject.toml's only_mutate)",
    )  # fmt: skip
    parser.add_argument("--jobs", type=int, default=1, help="mutmut's --max-children (default 1)")
    parser.add_argument("--each", action="store_true", help="every mutant again, one timed run per module")
    parser.add_argument(
        "--last", action="append", default=[], help="every mutant of this module again, after"
    )
    parser.add_argument("--report", action="store_true", help="print the table of the last run only")
    parser.add_argument("--survivors", action="store_true", help="print the table and every survivor's diff")
    parser.add_argument(
        "--min-score", type=float, default=90.0, help="fail below this score in a module (%%)"
    )
    args = parser.parse_args(argv)
    os.chdir(ROOT)  # mutmut reads pyproject.toml and mutants/ relative to the working directory
    args.modules = args.modules or configured_modules()
    seconds: dict[str, float] = {}
    if not (args.report or args.survivors):
        started = time.monotonic()
        if args.each:
            for module in [m for m in args.modules if m not in args.last]:
                seconds[module] = run_mutmut([module], args.jobs, module)
        else:
            # First a run that tests no mutant (it makes them and the tests' coverage), then the
            # listed equivalents get their verdict without running, then the run itself.
            run_mutmut([NO_MUTANT], args.jobs, "generate")
            marked = mark_equivalents(args.modules, load_equivalents())
            print(f"{marked} equivalent mutants not run (tools/mutation_equivalents.txt)", flush=True)
            run_mutmut([], args.jobs, "run")
        for module in args.last:
            seconds[module] = run_mutmut([module], args.jobs, module)
        print(f"all: {time.monotonic() - started:.0f} s")
    equivalents = load_equivalents()
    diffs: dict[str, str] = {}
    scores = [score_of(m, equivalents, diffs) for m in args.modules]
    for s in scores:
        s.seconds = seconds.get(s.module)
    print(table(scores))
    if args.survivors:
        for s in scores:
            for name in s.survived + s.other:
                print(f"\n{name}\n{diffs.get(name) or diff_of(name, s.module)}")
    low = [s.module for s in scores if s.other or 100 * s.score < args.min_score]
    if low:
        print(f"below {args.min_score:g}% or without verdicts: {', '.join(low)}", file=sys.stderr)
    # No mutants at all is not a score of 100%: mutmut made none (seen when a module's files in
    # mutants/ were removed by hand; `rm -rf mutants` and a clean run make them again).
    empty = [s.module for s in scores if s.total == 0]
    if empty:
        print(f"no mutants made of: {', '.join(empty)} (run clean: rm -rf mutants)", file=sys.stderr)
    return 1 if low or empty else 0


if __name__ == "__main__":
    sys.exit(main())
