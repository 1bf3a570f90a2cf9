"""Everything the CLI prints (stdout for results, stderr for progress): one place, so that a
summary reads the same after ``simulate``, ``run`` and ``inspect``."""

from __future__ import annotations

import sys
import time
from pathlib import Path
from typing import TYPE_CHECKING

from bus.data import JSONObject

if TYPE_CHECKING:
    from coordinator.summary import Summary


def print_check(rep: JSONObject) -> None:
    print(f"topology {rep['topology']}: {rep['n']} agents, d = {rep['dimension']}, {rep['kind']}")
    print("edges:")
    for e in rep["edges"] + rep["input_edges"]:
        name = f"{e['between'][0]}-{e['between'][1]}" if "between" in e else f"{e['input']}->{e['agent']}"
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


def print_run(summary: Summary, out: Path | None) -> None:
    counts = ", ".join(f"{a}: {c}" for a, c in summary["broadcasts"].items())
    print(f"{summary['topology']} on the {summary['clock']} clock to t = {summary['t_end']:g}")
    print(f"broadcasts per agent: {counts} (total {summary['total_broadcasts']})")
    mins = [v for v in summary["min_inter_event"].values() if v is not None]
    if mins:
        print(f"shortest inter-event time: {min(mins):.6g} s (Zeno-free)")
    print(f"T_sf = {summary['t_sf']:.6g}; consensus error at t_end = {summary['consensus_error']:.3g}")
    if out is not None:
        print(f"wrote {out}/summary.json, {out}/events.jsonl and figures in {out}/")


def print_faults(summary: Summary) -> None:
    """One line of what the fault layer did (when a plan or a keepalive was active)."""
    links = summary["links"]
    total = {k: sum(row[k] for row in links) for k in ("dropped", "delayed", "stale")}
    crashed = ", ".join(f"{a} at t = {t:g}" for a, t in summary["crashed"].items()) or "none"
    keepalives = sum(summary["keepalives"].values())
    print(
        f"faults: {total['dropped']} copies dropped, {total['delayed']} delayed, {total['stale']} stale; "
        f"crashed: {crashed}; keepalives: {keepalives}; gauge drift {summary['gauge_drift']:.3g}"
    )


def print_realtime(summary: Summary, speed: float) -> None:
    late, delay = summary["lateness_ms"], summary["delivery_delay_ms"]
    if late["p50"] is not None and delay["p50"] is not None:
        print(
            f"real time at speed {speed:g}: lateness p50 {late['p50']:.2f} ms, p99 "
            f"{late['p99']:.2f} ms, max {late['max']:.2f} ms; delivery delay p50 "
            f"{delay['p50']:.2f} ms, p99 {delay['p99']:.2f} ms, max {delay['max']:.2f} ms (sim time)"
        )


def print_verification(summary: Summary) -> None:
    ok = summary["verification"]["ok"]
    print(
        f"recorder: {summary['recorded_broadcasts']} broadcasts recorded, "
        f"{summary['total_broadcasts']} sent by the agents: {'verified' if ok else 'MISMATCH'}"
    )
    pids = ", ".join(str(p) for p in summary["processes"].values())
    print(f"{len(summary['processes'])} agent processes (pids {pids})")
    print(f"control messages (grants, plans, start/stop/done): {summary['control_messages']}")


def print_inspect(info: JSONObject) -> None:
    """``etswarm inspect`` without ``--json``."""
    print(f"recording:  {info['recording']}")
    print(f"run:        {info['run_id']} ({info['topology']}, {info['clock']} clock, t_end {info['t_end']})")
    print(f"duration:   {info['duration_s']:.3f} s wall, {info['messages']} messages")
    print("topics:")
    for topic, n in info["topics"].items():
        print(f"  {n:7d}  {topic}")
    per_agent = ", ".join(f"{a}: {n}" for a, n in info["broadcasts"].items())
    print(f"broadcasts: {info['total_broadcasts']} ({per_agent})")
    print(f"control messages: {info['control_messages']}; rejected on the wire: {info['rejected']}; "
          f"security: {info['security']}")  # fmt: skip
    f = info["faults"]
    print(f"faults (each receiver's claim about its own inbox): {f['drop']} dropped, {f['delay']} delayed, "
          f"{f['stale']} stale, {f['crash']} crashed")  # fmt: skip
    for key, what in (("lateness_ms", "lateness (ms)"), ("delivery_delay_ms", "delivery delay (ms)")):
        if info.get(key) and info[key]["p50"] is not None:
            q = info[key]
            print(f"{what}: p50 {q['p50']:.3f}, p99 {q['p99']:.3f}, max {q['max']:.3f}")
    if info["links"] is not None:
        print("links:   from     to    sent  delivered  dropped  delayed  stale")
        for row in info["links"]:
            print(f"       {row['from']:>6} {row['to']:>6} {row['sent']:7d} {row['delivered']:10d} "
                  f"{row['dropped']:8d} {row['delayed']:8d} {row['stale']:6d}")  # fmt: skip
    if info["verification"] is None:
        cut = "the file was cut short (no footer)" if info["truncated"] else "the recorder did not finish"
        print(f"verification: none ({cut})")
    else:  # the metadata's word, and whether the recorded messages bear it out
        print(f"verification: {info['verification_line']}")


class Progress:
    """Live progress on a terminal (stderr), at most ten lines a second."""

    def __init__(self, t_end: float) -> None:
        self.t_end = t_end
        self.last = 0.0
        self.shown = False

    def __call__(self, t: float, broadcasts: int) -> None:
        now = time.monotonic()
        if now - self.last >= 0.1:
            self.last = now
            self.shown = True
            print(
                f"\r  sim t = {t:8.4f} / {self.t_end:g}   broadcasts {broadcasts:7d}", end="", file=sys.stderr
            )

    def done(self) -> None:
        if self.shown:
            print(file=sys.stderr)
