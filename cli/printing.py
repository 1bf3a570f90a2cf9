"""Everything the CLI prints (stdout for results, stderr for progress): one place, so that a
summary reads the same after ``simulate``, ``run`` and ``inspect``."""

from __future__ import annotations

import json
import re
import statistics
import sys
from collections import Counter
from collections.abc import Callable
from pathlib import Path
from typing import TYPE_CHECKING

from etswarm.topology.laws import LawError, law_from_document, law_text, zeno_free

if TYPE_CHECKING:
    from rich.console import Console

    from etswarm.coordinator.summary import Summary
    from etswarm.topology.report import CheckReport, EdgeReport, InputEdgeReport

SMALL = 10  # up to this many agents, a summary names each one
BUSIEST = 5  # beyond, it names the busiest few
LINE = 100  # a summary line stays shorter than this, at any size (ids cut to 12 characters)


def print_check(rep: CheckReport) -> None:
    print(f"topology {rep['topology']}: {rep['n']} agents, d = {rep['dimension']}, {rep['kind']}")
    print("edges:")
    rows: list[tuple[str, EdgeReport | InputEdgeReport]] = [
        (f"{e['between'][0]}-{e['between'][1]}", e) for e in rep["edges"]
    ] + [(f"{e['input']}->{e['agent']}", e) for e in rep["input_edges"]]
    for name, e in rows:
        kind = ("positive" if e["sign"] > 0 else "negative") + (
            " definite" if e["definite"] else " semi-definite"
        )
        eig = ", ".join(f"{v:.4g}" for v in e["eigenvalues"])
        print(f"  {name:>8}  {kind:<24} eigenvalues [{eig}]")
    plus = [a for a, s in rep["bipartition"].items() if s > 0]
    minus = [a for a, s in rep["bipartition"].items() if s < 0]
    print(f"bipartition: V1 = {{{', '.join(plus)}}}, V2 = {{{', '.join(minus)}}}")
    print("structurally balanced: yes; Assumption 1 (null(D* L D*) = range(1 (x) I_d)): holds")
    if rep["assumption2"] is not None:
        print("Assumption 2 (balanced with inputs, sum |B_il| > 0): holds")
    symbol = "omega" if rep["kind"] == "leader-follower" else "varpi"
    print(f"gains ({symbol}, rule {rep['gain_rule']}):")
    for a, g in rep["gains"].items():
        print(f"  agent {a:>4}: {g:.6g}")
    law = rep["law"]
    print(f"law {law_text(law)}: fire when {law['rule']}")
    print(f"  conditions: {law['conditions']}: hold; {law['zeno']}")


def print_summary(
    summary: Summary, *, as_json: bool, verbose: bool, faults: bool, speed: float | None = None,
    networked: bool = False,
) -> None:  # fmt: skip
    """A run's summary on stdout, flushed: before any figure is drawn (that takes seconds for a
    large swarm). ``speed``: a real-time run's; ``networked``: a run of processes (its recorder's
    verification and its processes)."""
    if as_json:
        print(json.dumps(summary), flush=True)
        return
    print_run(summary, verbose)
    if faults:
        print_faults(summary)
    if speed is not None:
        print_realtime(summary, speed)
    if networked:
        print_verification(summary)
    sys.stdout.flush()


def print_run(summary: Summary, verbose: bool = False) -> None:
    """The run's summary; past :data:`SMALL` agents, the broadcasts as statistics (``verbose``:
    a table of every agent first)."""
    print(f"{summary['topology']} on the {summary['clock']} clock to t = {summary['t_end']:g}")
    print(f"law: {law_text(summary.get('law') or {'kind': 'dynamic'})}")
    if verbose:
        print_agents(summary)
    for line in broadcast_lines(summary, verbose):
        print(line)
    mins = [v for v in summary["min_inter_event"].values() if v is not None]
    if mins:
        proven = " (Zeno-free)" if _proven_zeno_free(summary.get("law")) else ""
        print(f"shortest inter-event time: {min(mins):.6g} s{proven}")
    print(f"T_sf = {summary['t_sf']:.6g}; consensus error at t_end = {summary['consensus_error']:.3g}")


def _proven_zeno_free(law: object) -> bool:
    """Whether the law of a summary is Zeno-free by proof or by construction (no law: the paper's)."""
    try:
        return zeno_free(law_from_document(law))
    except LawError:
        return False


def broadcast_stats(counts: dict[str, int]) -> tuple[int, float, int, list[tuple[str, int]]]:
    """Min, median and max broadcasts per agent, and the :data:`BUSIEST` busiest agents with
    their counts (most first; ties in file order)."""
    values = sorted(counts.values())
    busiest = sorted(counts.items(), key=lambda item: -item[1])[:BUSIEST]  # stable: file order
    return values[0], statistics.median(values), values[-1], busiest


def broadcast_lines(summary: Summary, verbose: bool = False) -> list[str]:
    """Up to :data:`SMALL` agents each agent's count; beyond, min / median / max and the busiest."""
    counts: dict[str, int] = summary["broadcasts"]
    total = summary["total_broadcasts"]
    if len(counts) <= SMALL:
        each = ", ".join(f"{a}: {c}" for a, c in counts.items())
        return [f"broadcasts per agent: {each} (total {total})"]
    lo, median, hi, busiest = broadcast_stats(counts)
    named = "busiest: " + ", ".join(f"{short_id(a)} ({c})" for a, c in busiest)
    hint = "; --verbose lists all"
    return [
        f"broadcasts: {total} from {len(counts)} agents; per agent min {lo}, median {median:g}, max {hi}",
        named + hint if not verbose and len(named + hint) < LINE else named,
    ]


def short_id(agent: str, width: int = 12) -> str:
    """An agent id cut to ``width`` characters (ids may be long; a line stays short)."""
    return agent if len(agent) <= width else agent[: width - 3] + "..."


def wrote_line(out: Path, names: list[str]) -> str:
    """``wrote ...`` naming exactly ``names`` (files and ``folder/``s in ``out``), figures counted."""
    figures = sorted(Path(n).stem for n in names if n.endswith(".png"))
    rest = [n for n in names if not n.endswith(".png")]
    if figures:
        rest.append(f"{len(figures)} figure{'s' * (len(figures) != 1)} ({', '.join(figures)})")
    return f"wrote {and_list(rest)} in {out}/"


def and_list(items: list[str]) -> str:
    """``a``, ``a and b``, ``a, b and c`` (empty: the empty string)."""
    return ", ".join(items[:-1]) + " and " + items[-1] if len(items) > 1 else "".join(items)


def print_faults(summary: Summary) -> None:
    """What the fault layer did (when a plan or a keepalive was active): one line; past
    :data:`SMALL` agents the crashes on a line of their own, the first few named."""
    links = summary["links"]
    total = {k: sum(row[k] for row in links) for k in ("dropped", "delayed", "stale")}
    crashed = [f"{short_id(a)} at t = {t:g}" for a, t in summary["crashed"].items()]
    keepalives = sum(summary["keepalives"].values())
    copies = f"faults: {total['dropped']} copies dropped, {total['delayed']} delayed, {total['stale']} stale"
    rest = f"keepalives: {keepalives}; gauge drift {summary['gauge_drift']:.3g}"
    if len(summary["agents"]) <= SMALL:
        print(f"{copies}; crashed: {', '.join(crashed) or 'none'}; {rest}")
        return
    if len(crashed) > 3:
        crashed = [f"{len(crashed)} agents ({', '.join(crashed[:2])} and {len(crashed) - 2} more)"]
    print(f"{copies}; {rest}")
    print(f"crashed: {', '.join(crashed) or 'none'}")


def print_realtime(summary: Summary, speed: float) -> None:
    late, delay = summary["lateness_ms"], summary["delivery_delay_ms"]
    if late["p50"] is not None and delay["p50"] is not None:
        print(f"real time at speed {speed:g}: lateness p50 {late['p50']:.2f} ms, p99 {late['p99']:.2f} ms, "
              f"max {late['max']:.2f} ms")  # fmt: skip
        print(f"delivery delay (sim time): p50 {delay['p50']:.2f} ms, p99 {delay['p99']:.2f} ms, "
              f"max {delay['max']:.2f} ms")  # fmt: skip


def print_verification(summary: Summary) -> None:
    ok = summary["verification"]["ok"]
    print(
        f"recorder: {summary['recorded_broadcasts']} broadcasts recorded, "
        f"{summary['total_broadcasts']} sent by the agents: {'verified' if ok else 'MISMATCH'}"
    )
    print(processes_line(summary["processes"]))
    print(f"control messages (grants, plans, start/stop/done): {summary['control_messages']}")


def processes_line(processes: dict[str, int]) -> str:
    """Up to :data:`SMALL` processes each pid; beyond, their count and the range of their pids."""
    pids = list(processes.values())
    if len(pids) <= SMALL:
        return f"{len(pids)} agent processes (pids {', '.join(str(p) for p in pids)})"
    return f"{len(pids)} agent processes (pids {min(pids)} to {max(pids)})"


def agent_rows(summary: Summary) -> tuple[list[str], list[list[str]]]:
    """The ``--verbose`` table of a summary: its header and one row per agent, in file order."""
    header = ["agent", "sigma", "broadcasts", "shortest gap (s)", "gain"]
    run = "processes" in summary
    keep, crashed = any(summary["keepalives"].values()), bool(summary["crashed"])
    lateness = summary.get("lateness_ms")
    late = None if lateness is None else lateness.get("per_agent")
    header += ["keepalives"] * keep + ["crashed at"] * crashed
    header += ["pid", "rejected", "peak RSS (kB)"] * run + ["lateness p99 (ms)"] * bool(late)
    rows = []
    for a in summary["agents"]:
        gap = summary["min_inter_event"][a]
        row = [a, f"{summary['bipartition'][a]:+d}", str(summary["broadcasts"][a]),
               "-" if gap is None else f"{gap:.4g}", f"{summary['gains'][a]:.6g}"]  # fmt: skip
        row += [str(summary["keepalives"][a])] * keep
        row += [f"{summary['crashed'][a]:g}" if a in summary["crashed"] else "-"] * crashed
        if run:
            rss = summary.get("max_rss_kb", {}).get(a)
            row += [str(summary["processes"].get(a, "-")), str(summary["rejected"].get(a, "-")),
                    "-" if rss is None else str(rss)]  # fmt: skip
        if late:
            mine = late.get(a)
            p99 = None if mine is None else mine["p99"]
            row.append("-" if p99 is None else f"{p99:.3g}")
        rows.append(row)
    return header, rows


def print_agents(summary: Summary, console: Console | None = None) -> None:
    header, rows = agent_rows(summary)
    print_table(header, rows, console)


def print_table(header: list[str], rows: list[list[str]], console: Console | None = None) -> None:
    """A table on stdout (``console``): rich's on a terminal, else plain text in aligned columns
    (the first column left, the others right)."""
    from rich.console import Console

    console = console if console is not None else Console()
    if console.is_terminal:
        from rich import box
        from rich.table import Table

        table = Table(*header, box=box.SIMPLE_HEAD, pad_edge=False)
        for col in table.columns[1:]:
            col.justify = "right"
        for row in rows:
            table.add_row(*row)
        console.print(table)
        return
    widths = [max(len(r[k]) for r in [header, *rows]) for k in range(len(header))]
    for row in [header, *rows]:
        cells = [row[0].ljust(widths[0])] + [c.rjust(w) for c, w in zip(row[1:], widths[1:], strict=True)]
        console.file.write("  ".join(cells).rstrip() + "\n")


_EXIT = re.compile(
    r"agent (?P<agent>.+?) \(pid \d+\) (?P<how>exited with status -?\d+|was killed by signal \d+): "
)
_TALLY = re.compile(r"\d+ of \d+ agents exited 0")


class GroupReport:
    """The ``etswarm agents`` group's report lines (its ``say``): each agent's exit that was not
    0, as it happens, up to :data:`SMALL` of them (``verbose``: all); the rest are tallied by
    how they ended, in one line before the group's last ("K of N agents exited 0")."""

    def __init__(self, verbose: bool = False, write: Callable[[str], None] | None = None) -> None:
        self.verbose = verbose
        self.write = write if write is not None else lambda line: print(line, file=sys.stderr, flush=True)
        self.shown = 0
        self.held: Counter[str] = Counter()  # how the agents not shown ended: how many
        self.held_ids: list[str] = []

    def __call__(self, line: str) -> None:
        exit_ = _EXIT.match(line)
        if exit_ is not None and not self.verbose and self.shown >= SMALL:
            self.held[exit_["how"]] += 1
            self.held_ids.append(exit_["agent"])
            return
        self.shown += exit_ is not None
        if _TALLY.fullmatch(line.rstrip("\n")) and self.held:
            self.write(self.tally())
        self.write(line)

    def tally(self) -> str:
        """One line for the exits not shown."""
        n = sum(self.held.values())
        hows = ", ".join(f"{k} {how.replace('was killed', 'killed')}" for how, k in self.held.most_common())
        first = ", ".join(short_id(a) for a in self.held_ids[:3]) + ", ..." * (n > 3)
        return f"and {n} more agents did not exit 0 ({first}): {hows} (--verbose shows each)"
