"""The `etswarm` command line: a thin shell over the pure cores.

Every bad input ends with one line on stderr (``etswarm: error: ...``) and exit status 2;
``--json`` output goes alone on stdout.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import math
import sys
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any, NoReturn

import numpy as np

from topology.errors import TopologyError
from topology.limits import MAX_DIMENSION
from topology.model import FloatArray, Topology

EXIT_USAGE = 2


class UsageError(Exception):
    """Bad input from the user: printed as one line, exit status 2."""


class _Parser(argparse.ArgumentParser):
    def error(self, message: str) -> NoReturn:
        # argparse prints the usage block; keep the one-line contract instead.
        raise UsageError(message)


# Argument types: a bad value ends in one line through _Parser.error ("argument --x: ...").
MAX_SEED = 2**64 - 1
MAX_WAIT_S = 1e6  # threading waits refuse timeouts past about 9e9 s; no wait needs days


def _in_range(parse: Callable[[str], Any], ok: Callable[[Any], bool], want: str) -> Callable[[str], Any]:
    """An argparse type: ``parse`` the text and refuse it unless ``ok``, saying what is wanted."""

    def convert(text: str) -> Any:
        try:
            value = parse(text)
        except ValueError:
            value = None
        if value is None or not ok(value):
            raise argparse.ArgumentTypeError(f"must be {want}, got {text!r}")
        return value

    return convert


_seed = _in_range(int, lambda v: 0 <= v <= MAX_SEED, "an integer from 0 to 2^64 - 1")
_wait_seconds = _in_range(float, lambda v: 0 < v <= MAX_WAIT_S, f"a number of seconds in (0, {MAX_WAIT_S:g}]")
_degree = _in_range(float, lambda v: 0 <= v < math.inf, "a finite number >= 0")
_dimension = _in_range(int, lambda v: 1 <= v <= MAX_DIMENSION, f"an integer from 1 to {MAX_DIMENSION}")
_event_budget = _in_range(int, lambda v: 1 <= v <= 10**12, "an integer from 1 to 10^12")


def _agent_count(text: str) -> int:
    from topology.limits import AGENTS, max_agents

    try:
        limit = max_agents()
    except TopologyError as exc:
        raise argparse.ArgumentTypeError(str(exc)) from None
    try:
        value = int(text)
    except ValueError:
        value = 0
    if not 2 <= value <= limit:
        raise argparse.ArgumentTypeError(
            f"must be an integer from 2 to {limit}, got {text!r} ({AGENTS.hint()})"
        )
    return value


def _protocol_overrides(p: argparse.ArgumentParser) -> None:
    g = p.add_argument_group("protocol overrides (default: the topology file's values)")
    for name in ("saturation", "rho", "delta", "beta", "theta", "psi0"):
        g.add_argument(f"--{name.replace('_', '-')}", type=float, metavar="X")
    g.add_argument("--gain", choices=("paper", "local"), help="gain rule: paper (default) or local")


def _initial_state_options(p: argparse.ArgumentParser) -> None:
    g = p.add_mutually_exclusive_group()
    g.add_argument(
        "--x0-seed", type=_seed, metavar="S", help="x0 = default_rng(S).uniform(-1, 1, (n, d)); default 0"
    )
    g.add_argument("--x0", type=Path, metavar="FILE", help="JSON object {agent: [d floats]}")
    p.add_argument("--t-end", type=float, metavar="T", help="horizon (default: the topology's)")


def _fault_options(p: argparse.ArgumentParser) -> None:
    g = p.add_argument_group("faults (DESIGN section 7; default: none)")
    g.add_argument("--faults", type=Path, metavar="FILE", help="a fault plan (YAML): links, crashes")
    g.add_argument("--drop", type=float, metavar="P", help="drop every copy with probability P")
    g.add_argument("--delay", type=float, metavar="S", help="delay every copy by S sim seconds")
    g.add_argument("--fault-seed", type=int, metavar="N", help="seed of the fates (default: the plan's, 0)")
    g.add_argument(
        "--max-silence", type=float, metavar="T", help="keepalive: broadcast at least every T sim seconds"
    )
    p.add_argument(
        "--max-events", type=_event_budget, default=None, metavar="N",
        help="stop with an error past N events (default 1,000,000)",
    )  # fmt: skip


def build_parser() -> argparse.ArgumentParser:
    parser = _Parser(prog="etswarm", description="Event-triggered bipartite consensus swarms.")
    sub = parser.add_subparsers(dest="command", required=True, parser_class=_Parser)

    p = sub.add_parser("check", help="check a topology: edges, bipartition, assumptions, gains")
    p.add_argument("topology", help="YAML file or built-in name (paper-g1, paper-g1-leader, random-N)")
    p.add_argument("--json", action="store_true", help="print the check as JSON")
    _protocol_overrides(p)

    p = sub.add_parser("simulate", help="run the whole swarm in one process on the exact clock")
    p.add_argument("topology")
    _initial_state_options(p)
    p.add_argument("--out", type=Path, metavar="DIR", help="write summary.json, events.jsonl and figures")
    p.add_argument("--json", action="store_true", help="print the run summary as JSON")
    _protocol_overrides(p)
    _fault_options(p)

    p = sub.add_parser("run", help="run the swarm as OS processes over zenoh (virtual or real-time clock)")
    p.add_argument("topology")
    p.add_argument(
        "--clock", choices=("virtual", "realtime"), default="virtual",
        help="virtual (the coordinator grants each event) or realtime (every agent on wall time)",
    )  # fmt: skip
    p.add_argument(
        "--speed", type=float, default=1.0, metavar="K", help="realtime: sim time = K x wall time (default 1)"
    )
    _initial_state_options(p)
    p.add_argument("--out", type=Path, metavar="DIR", help="summary, recording and figures (default out/RUN)")
    p.add_argument("--json", action="store_true", help="print the run summary as JSON")
    p.add_argument("--run-id", metavar="RUN", help="run id (default: random)")
    p.add_argument(
        "--connect", metavar="ENDPOINT", help="use an existing zenoh router instead of embedding one"
    )
    p.add_argument(
        "--listen", metavar="ENDPOINT", help="embedded router endpoint (default tcp/127.0.0.1:free)"
    )
    p.add_argument("--external", action="store_true", help="start no processes: agents and recorder join")
    p.add_argument(
        "--secure", action="store_true",
        help="authenticated members, per-key access control on the router (credentials: OUT/credentials)",
    )  # fmt: skip
    p.add_argument(
        "--credentials", type=Path, metavar="DIR", help="with --secure: a folder from `etswarm credentials`"
    )
    p.add_argument("--tls", action="store_true", help="--secure over mutual TLS: a run CA, certificates")
    p.add_argument(
        "--step-timeout", type=_wait_seconds, default=20.0, metavar="S", help="longest wait for a step"
    )
    _protocol_overrides(p)
    _fault_options(p)

    p = sub.add_parser("agent", help="one agent process (started by `run`, or by hand to join a run)")
    p.add_argument("--run", required=True, metavar="RUN")
    p.add_argument("--id", required=True, metavar="ID")
    p.add_argument("--connect", required=True, metavar="ENDPOINT")
    p.add_argument(
        "--timeout", type=_wait_seconds, default=10.0, metavar="S", help="wait for the coordinator"
    )
    p.add_argument("--credentials", type=Path, metavar="FILE", help="this member's file of a secure run")

    p = sub.add_parser("record", help="record a run to MCAP (started by `run`)")
    p.add_argument("--run", required=True, metavar="RUN")
    p.add_argument("--connect", required=True, metavar="ENDPOINT")
    p.add_argument("--out", required=True, type=Path, metavar="FILE.mcap")
    p.add_argument(
        "--timeout", type=_wait_seconds, default=10.0, metavar="S", help="wait for the coordinator"
    )
    p.add_argument("--credentials", type=Path, metavar="FILE", help="this member's file of a secure run")

    p = sub.add_parser("credentials", help="make a secure run's credentials: the router's and each member's")
    p.add_argument("topology")
    p.add_argument("--run-id", required=True, metavar="RUN")
    p.add_argument("--out", required=True, type=Path, metavar="DIR")
    p.add_argument("--tls", action="store_true", help="certificates of a run CA instead of passwords")
    p.add_argument(
        "--router-host", action="append", metavar="HOST",
        help="with --tls: a name or address of the router, for its certificate (repeatable)",
    )  # fmt: skip
    p.add_argument(
        "--mount", type=Path, metavar="DIR", help="where the members find these files (e.g. /run/secrets)"
    )

    p = sub.add_parser("inspect", help="what a recording holds: topics, counts, verification")
    p.add_argument("recording", type=Path, metavar="FILE.mcap")
    p.add_argument("--json", action="store_true")

    p = sub.add_parser("report", help="draw the figures of a run from its recording alone")
    p.add_argument("recording", type=Path, metavar="FILE.mcap")
    p.add_argument("--out", required=True, type=Path, metavar="DIR")

    p = sub.add_parser("router", help="a zenoh router for agents on other machines")
    p.add_argument("--listen", default="tcp/0.0.0.0:7447", metavar="ENDPOINT")
    p.add_argument(
        "--credentials", type=Path, metavar="FILE", help="a secure run's router.json5 (auth, access control)"
    )

    p = sub.add_parser("generate", help="write a random structurally balanced network as YAML")
    p.add_argument("--agents", type=_agent_count, required=True, metavar="N")
    p.add_argument("--seed", type=_seed, default=0)
    p.add_argument("--degree", type=_degree, default=4.0, help="mean degree (default 4)")
    p.add_argument("--dimension", type=_dimension, default=3)
    p.add_argument("--out", type=Path, required=True, metavar="FILE")
    return parser


def _overrides(args: argparse.Namespace) -> dict[str, Any]:
    keys = ("saturation", "rho", "delta", "beta", "theta", "psi0", "gain")
    out = {k: getattr(args, k) for k in keys}
    if getattr(args, "t_end", None) is not None:
        out["horizon"] = args.t_end
    return out


def _load(args: argparse.Namespace) -> Topology:
    from topology.load import load_topology

    return load_topology(args.topology, _overrides(args))


def _load_with_document(args: argparse.Namespace) -> tuple[Topology, dict[str, Any]]:
    from topology.load import effective_document, load_document, topology_from_document

    doc, label = load_document(args.topology)
    doc = effective_document(doc, _overrides(args))
    return topology_from_document(doc, label), doc


def load_x0(args: argparse.Namespace, topology: Topology) -> FloatArray:
    """Initial states from --x0 FILE or --x0-seed S (default seed 0), shape (n, d)."""
    from coordinator.simulate import initial_states
    from topology.limits import MAX_MAGNITUDE, magnitude_ok
    from topology.load import read_text_bounded

    if args.x0 is None:
        return initial_states(topology, 0 if args.x0_seed is None else args.x0_seed)
    if not args.x0.is_file():
        why = "not a file" if args.x0.exists() else "no such file"
        raise UsageError(f"--x0 {args.x0}: cannot read ({why})")
    text = read_text_bounded(args.x0, f"--x0 {args.x0}")  # the file size limit, before reading
    try:
        data = json.loads(text)
    except json.JSONDecodeError as exc:
        raise UsageError(f"--x0 {args.x0}: not valid JSON (line {exc.lineno})") from None
    except ValueError as exc:  # an integer of more than 4300 digits
        raise UsageError(f"--x0 {args.x0}: a number cannot be read ({str(exc).split(';')[0]})") from None
    except RecursionError:
        raise UsageError(f"--x0 {args.x0}: nested too deeply to be an initial state") from None
    if not isinstance(data, dict):
        raise UsageError(f"--x0 {args.x0}: expected a JSON object {{agent: [floats]}}")
    x0 = np.zeros((topology.n, topology.dimension))
    for extra in data:
        if extra not in topology.agents:
            raise UsageError(f"--x0 {args.x0}: unknown agent '{extra}'")
    for i, agent in enumerate(topology.agents):
        if agent not in data:
            raise UsageError(f"--x0 {args.x0}: no initial state for agent '{agent}'")
        row = data[agent]
        if (
            not isinstance(row, list)
            or len(row) != topology.dimension
            # abs() of an int of any size compares exactly; NaN compares false: no overflow here
            or not all(isinstance(v, int | float) and not isinstance(v, bool) for v in row)
            or not all(magnitude_ok(v) for v in row)
        ):
            raise UsageError(
                f"--x0 {args.x0}: agent '{agent}' needs {topology.dimension} finite numbers "
                f"of magnitude at most {MAX_MAGNITUDE:g}"
            )
        x0[i] = row
    return x0


def load_faults(args: argparse.Namespace, topology: Topology, clock: str) -> tuple[Any, float | None]:
    """The fault plan (:class:`faults.plan.FaultPlan`) and the keepalive of ``args``."""
    from faults.parse import build_plan, load_fault_document
    from faults.plan import FaultPlanError

    silence = args.max_silence
    if silence is not None and not (math.isfinite(silence) and silence > 0):
        raise UsageError(f"--max-silence {silence!r}: must be a positive number of sim seconds")
    try:
        doc = None if args.faults is None else load_fault_document(args.faults)
        plan = build_plan(
            doc, drop=args.drop, delay=args.delay, seed=args.fault_seed, agents=topology.agents,
            horizon=topology.horizon, clock=clock, label=str(args.faults or "faults"),
        )  # fmt: skip
    except FaultPlanError as exc:
        raise UsageError(str(exc)) from None
    return plan, silence


def _print_faults(summary: dict[str, Any]) -> None:
    """One line of what the fault layer did (when a plan or a keepalive was active)."""
    links = summary["links"]
    total = {k: sum(row[k] for row in links) for k in ("dropped", "delayed", "stale")}
    crashed = ", ".join(f"{a} at t = {t:g}" for a, t in summary["crashed"].items()) or "none"
    keepalives = sum(summary["keepalives"].values())
    print(
        f"faults: {total['dropped']} copies dropped, {total['delayed']} delayed, {total['stale']} stale; "
        f"crashed: {crashed}; keepalives: {keepalives}; gauge drift {summary['gauge_drift']:.3g}"
    )


def check_report(topology: Topology) -> dict[str, Any]:
    """The `check` result: shares `agents`, `gains`, `bipartition` with the run summary."""
    agents = list(topology.agents)
    n, d = topology.n, topology.dimension
    assumption2: dict[str, Any] | None = None
    if topology.leader_follower:
        total = sum(e.abs_weight for e in topology.input_edges)
        assumption2 = {"holds": True, "sum_abs_B_eigenvalues": np.linalg.eigvalsh(total).tolist()}
    return {
        "topology": topology.name,
        "dimension": d,
        "agents": agents,
        "kind": "leader-follower" if topology.leader_follower else "leaderless",
        "edges": [
            {
                "between": [agents[e.i], agents[e.j]],
                "sign": e.sign,
                "definite": e.definite,
                "eigenvalues": e.eigenvalues.tolist(),
                "lambda_max_abs": e.lam,
            }
            for e in topology.edges
        ],
        "input_edges": [
            {
                "agent": agents[e.agent],
                "input": topology.inputs[e.input],
                "sign": e.sign,
                "definite": e.definite,
                "eigenvalues": e.eigenvalues.tolist(),
                "lambda_max_abs": e.lam,
            }
            for e in topology.input_edges
        ],
        "bipartition": {a: int(s) for a, s in zip(agents, topology.sigma, strict=True)},
        "structurally_balanced": True,
        "assumption1": {"holds": True, "null_space_dimension": d},
        "assumption2": assumption2,
        "gain_rule": topology.protocol.gain,
        "gains": {a: float(g) for a, g in zip(agents, topology.gains, strict=True)},
        "protocol": dataclasses.asdict(topology.protocol),
        "horizon": topology.horizon,
        "n": n,
    }


def _print_check(rep: dict[str, Any]) -> None:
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


def cmd_check(args: argparse.Namespace) -> int:
    rep = check_report(_load(args))
    if args.json:
        print(json.dumps(rep, indent=2))
    else:
        _print_check(rep)
    return 0


def write_run_outputs(out: Path, summary: dict[str, Any], events: list[dict[str, Any]]) -> None:
    """summary.json and events.jsonl, each written whole (temp file, then rename)."""
    out.mkdir(parents=True, exist_ok=True)
    _write_atomic(out / "summary.json", json.dumps(summary, indent=2) + "\n")
    _write_atomic(out / "events.jsonl", "".join(json.dumps(e) + "\n" for e in events))


def _write_atomic(path: Path, text: str) -> None:
    """Write ``path`` whole (temp file, then rename), or leave nothing and raise a UsageError."""
    if path.is_dir():
        raise UsageError(f"{path}: cannot write (is a directory)")
    tmp = path.with_name(path.name + ".tmp")
    try:
        tmp.write_text(text)
        tmp.replace(path)
    except OSError as exc:
        tmp.unlink(missing_ok=True)
        raise UsageError(f"{path}: cannot write ({exc.strerror or exc.__class__.__name__})") from None


def _check_out_dir(out: Path | None) -> None:
    if out is not None and out.exists() and not out.is_dir():
        raise UsageError(f"--out {out}: exists and is not a directory")


def cmd_simulate(args: argparse.Namespace) -> int:
    from coordinator.simulate import simulate
    from coordinator.summary import build_summary

    topology = _load(args)
    x0 = load_x0(args, topology)
    plan, max_silence = load_faults(args, topology, "exact")
    _check_out_dir(args.out)
    from coordinator.sequencer import MAX_EVENTS, EventBudgetExceeded

    try:
        result = simulate(
            topology, x0, trace=args.out is not None, faults=plan if plan.active else None,
            crashes=plan.crashes, max_silence=max_silence, max_events=args.max_events or MAX_EVENTS,
        )  # fmt: skip
    except EventBudgetExceeded as exc:
        raise UsageError(f"{topology.name}: {exc}") from None
    summary = build_summary(topology, "exact", result.t_end, result.reports, links=result.links)
    if args.out is not None:
        from recorder.plots import draw_figures

        events = [
            {"t": b.t, "agent": b.agent, "seq": b.seq, "x_hat": list(b.x_hat)} for b in result.broadcasts
        ]
        write_run_outputs(args.out, summary, events)
        draw_figures(
            topology, result.traces, summary["trigger_times"], result.t_end, summary["t_sf"], args.out
        )
    if args.json:
        print(json.dumps(summary))
    else:
        _print_run(summary, args.out)
        if plan.active or max_silence is not None:
            _print_faults(summary)
    return 0


def _print_run(summary: dict[str, Any], out: Path | None) -> None:
    counts = ", ".join(f"{a}: {c}" for a, c in summary["broadcasts"].items())
    print(f"{summary['topology']} on the {summary['clock']} clock to t = {summary['t_end']:g}")
    print(f"broadcasts per agent: {counts} (total {summary['total_broadcasts']})")
    mins = [v for v in summary["min_inter_event"].values() if v is not None]
    if mins:
        print(f"shortest inter-event time: {min(mins):.6g} s (Zeno-free)")
    print(f"T_sf = {summary['t_sf']:.6g}; consensus error at t_end = {summary['consensus_error']:.3g}")
    if out is not None:
        print(f"wrote {out}/summary.json, {out}/events.jsonl and figures in {out}/")


def cmd_generate(args: argparse.Namespace) -> int:
    import yaml

    from topology.generate import random_network_document
    from topology.limits import VALUES

    if args.agents < 2:
        raise UsageError(f"--agents {args.agents}: a network needs at least 2 agents")
    if args.dimension < 1:
        raise UsageError(f"--dimension {args.dimension}: must be at least 1")
    n, d = args.agents, args.dimension
    edges = min(round(args.degree * n / 2), n * (n - 1) // 2)
    values = n + max(edges, n - 1) * (d * d + d + 7) + 20  # nodes of the YAML document
    limit = int(VALUES.value())
    if values > limit:
        raise UsageError(
            f"--agents {n} --degree {args.degree:g} --dimension {d}: about {values} values, over the "
            f"limit of {limit} for a topology ({VALUES.hint()})"
        )
    doc = random_network_document(
        args.agents, seed=args.seed, dimension=args.dimension, mean_degree=args.degree
    )
    _write_atomic(args.out, yaml.safe_dump(doc, sort_keys=False))
    print(f"wrote {args.out}: {args.agents} agents, {len(doc['edges'])} edges")
    return 0


class _Progress:
    """Live progress on a terminal (stderr), at most ten lines a second."""

    def __init__(self, t_end: float) -> None:
        self.t_end = t_end
        self.last = 0.0
        self.shown = False

    def __call__(self, t: float, broadcasts: int) -> None:
        import time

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


def _draw_from_recording(recording: Path, out: Path) -> int:
    """Figures from the recording alone; the number of broadcasts the replay disagreed with."""
    from recorder.mcap_io import read_recording
    from recorder.plots import draw_figures, draw_timing
    from recorder.replay import replay, replay_applied
    from topology.load import topology_from_document

    rec = read_recording(recording)
    if "topology" not in rec.run or "t_end" not in rec.run:
        raise UsageError(f"{recording}: the recording holds no run description (topology, t_end)")
    topology = topology_from_document(rec.run["topology"], str(recording))
    t_end = float(rec.run["t_end"])
    realtime = rec.run.get("clock") == "realtime"
    silence = rec.run.get("max_silence")
    max_silence = None if silence is None else float(silence)
    try:
        if realtime:
            sums = rec.summaries
            applied = {a: [(str(r[0]), int(r[1]), float(r[2])) for r in s.get("applied") or []]
                       for a, s in sums.items()}  # fmt: skip
            crashed = {a: float(s["crashed"]) for a, s in sums.items() if s.get("crashed") is not None}
            rep = replay_applied(topology, rec.states, applied, t_end, crashed, max_silence)
        else:
            rep = replay(topology, rec.states, t_end, rec.faults, max_silence)
    except ValueError as exc:  # e.g. a file cut short before every initial broadcast
        raise UsageError(f"{recording}: cannot replay the broadcasts: {exc}") from None
    times = {r.agent: r.trigger_times for r in rep.reports}
    t_sf = max((r.saturated_until for r in rep.reports), default=0.0)
    draw_figures(topology, rep.traces, times, t_end, t_sf, out)
    if realtime:
        got = list(rec.summaries.values())
        draw_timing([1e3 * v for s in got for v in s.get("lateness") or []],
                    [1e3 * v for s in got for v in s.get("delivery_delay") or []], out)  # fmt: skip
    return rep.mismatches


def cmd_run(args: argparse.Namespace) -> int:
    import signal
    import uuid

    from coordinator.launch import RunOptions, run_swarm
    from coordinator.lifecycle import RunFailed

    topology, document = _load_with_document(args)
    x0 = load_x0(args, topology)
    plan, max_silence = load_faults(args, topology, args.clock)
    if not (math.isfinite(args.speed) and 0 < args.speed <= 1000):
        raise UsageError(f"--speed {args.speed!r}: must be a number in (0, 1000]")
    if args.speed != 1.0 and args.clock != "realtime":
        raise UsageError("--speed: only the realtime clock has a speed")
    if plan.pauses and args.external:
        raise UsageError("--external: a pause needs the launcher to own the agent's process (SIGSTOP)")
    if args.credentials is not None and not (args.secure or args.tls):
        raise UsageError("--credentials: only a --secure run uses credentials")
    run_id = args.run_id or uuid.uuid4().hex[:8]
    out = args.out if args.out is not None else Path("out") / run_id
    _check_out_dir(out)
    t_end = topology.horizon
    progress = _Progress(t_end) if sys.stderr.isatty() and not args.json else None

    class Terminated(KeyboardInterrupt):
        """SIGTERM, ended like Ctrl-C but with its own status (128 + 15)."""

    def on_term(signum: int, frame: object) -> None:
        raise Terminated

    signal.signal(signal.SIGTERM, on_term)
    opts = RunOptions(
        out=out, run_id=run_id, connect=args.connect, listen=args.listen, external=args.external,
        step_timeout=args.step_timeout, progress=progress, faults=plan if plan.active else None,
        max_silence=max_silence, clock=args.clock, speed=args.speed, max_events=args.max_events,
        secure=args.secure or args.tls, credentials=args.credentials, tls=args.tls,
    )  # fmt: skip
    try:
        summary = run_swarm(topology, x0, t_end, document, opts)
    except RunFailed as exc:
        if progress:
            progress.done()
        print(f"etswarm: error: run {run_id}: {exc}; stopped every process of the run", file=sys.stderr)
        return 1
    except KeyboardInterrupt as exc:
        if progress:
            progress.done()
        if isinstance(exc, Terminated):
            print(f"etswarm: terminated (SIGTERM): stopped every process of run {run_id}", file=sys.stderr)
            return 128 + signal.SIGTERM
        print(f"etswarm: interrupted: stopped every process of run {run_id}", file=sys.stderr)
        return 130
    except ValueError as exc:
        raise UsageError(str(exc)) from None
    if progress:
        progress.done()
    _write_atomic(out / "summary.json", json.dumps(summary, indent=2) + "\n")
    recording = Path(summary["recording"])
    try:
        mismatches = _draw_from_recording(recording, out) if recording.is_file() else None
    except UsageError as exc:  # the run itself is over and summarised: say so, and go on
        print(f"etswarm: warning: no figures: {exc}", file=sys.stderr)
        mismatches = None
    if args.json:
        print(json.dumps(summary))
    else:
        _print_run(summary, None)
        if plan.active or max_silence is not None:
            _print_faults(summary)
        if args.clock == "realtime":
            late, delay = summary["lateness_ms"], summary["delivery_delay_ms"]
            if late["p50"] is not None and delay["p50"] is not None:
                print(
                    f"real time at speed {args.speed:g}: lateness p50 {late['p50']:.2f} ms, p99 "
                    f"{late['p99']:.2f} ms, max {late['max']:.2f} ms; delivery delay p50 "
                    f"{delay['p50']:.2f} ms, p99 {delay['p99']:.2f} ms, max {delay['max']:.2f} ms (sim time)"
                )
        ok = summary["verification"]["ok"]
        print(
            f"recorder: {summary['recorded_broadcasts']} broadcasts recorded, "
            f"{summary['total_broadcasts']} sent by the agents: {'verified' if ok else 'MISMATCH'}"
        )
        print(
            f"{topology.n} agent processes (pids {', '.join(str(p) for p in summary['processes'].values())})"
        )
        print(f"control messages (grants, plans, start/stop/done): {summary['control_messages']}")
        print(f"wrote {out}/summary.json, recording {recording} and figures in {out}/")
        if mismatches:
            print(f"warning: replaying the recording disagreed with {mismatches} broadcast(s)")
    if not summary["verification"]["ok"]:
        print("etswarm: error: the recording does not match the agents' counts", file=sys.stderr)
        return 1
    return 0


def cmd_agent(args: argparse.Namespace) -> int:
    from agents.process import agent_main

    return agent_main(args.run, args.id, args.connect, args.timeout, args.credentials)


def cmd_record(args: argparse.Namespace) -> int:
    from recorder.process import record_main

    return record_main(args.run, args.connect, args.out, args.timeout, args.credentials)


def cmd_credentials(args: argparse.Namespace) -> int:
    from bus.keys import check_chunk
    from coordinator.launch import neighbour_ids
    from security.credentials import CredentialsError, members, write_credentials
    from topology.load import load_topology

    topology = load_topology(args.topology)
    try:
        check_chunk("run id", args.run_id)
        hosts = args.router_host or ["127.0.0.1", "localhost"]
        write_credentials(args.out, args.run_id, neighbour_ids(topology), args.tls, hosts, args.mount)
    except (ValueError, CredentialsError) as exc:
        raise UsageError(str(exc)) from None
    count = len(members(topology.agents))
    print(f"wrote {args.out}/router.json5 and the files of {count} members (mode 0600)")
    return 0


def _read_recording(path: Path) -> Any:
    from recorder.mcap_io import RecordingError, read_recording

    if not path.is_file():
        raise UsageError(f"{path}: {'not a file' if path.exists() else 'no such file'}")
    try:
        rec = read_recording(path)
    except RecordingError as exc:  # not MCAP, or not what the recorder writes
        raise UsageError(f"{path}: {exc}") from None
    except OSError as exc:
        raise UsageError(f"{path}: cannot read ({exc.strerror or exc.__class__.__name__})") from None
    if not rec.run:  # empty, foreign, or cut before the recorder wrote the run description
        raise UsageError(f"{path}: not an etswarm recording (no etswarm.run metadata)")
    return rec


def _recorded_links(rec: Any) -> list[dict[str, Any]] | None:
    """The links table as the agents' recorded summaries give it (None: not every summary)."""
    from coordinator.simulate import link_rows
    from topology.load import topology_from_document

    agents = rec.run.get("agents") or []
    if not agents or any(a not in rec.summaries for a in agents) or "topology" not in rec.run:
        return None
    topology = topology_from_document(rec.run["topology"], "the recording's topology")
    sums = rec.summaries
    sent = {a: int(s.get("broadcasts", 0)) for a, s in sums.items()}
    return link_rows(topology, sent, {a: s.get("links") or {} for a, s in sums.items()})


def _recorded_timing(rec: Any) -> dict[str, Any]:
    """lateness_ms and delivery_delay_ms {p50, p99, max} from a real-time run's recorded summaries."""
    from coordinator.summary import percentiles

    if rec.run.get("clock") != "realtime":
        return {}
    sums = list(rec.summaries.values())
    return {
        key: percentiles([1e3 * float(v) for s in sums for v in s.get(name) or []])
        for key, name in (("lateness_ms", "lateness"), ("delivery_delay_ms", "delivery_delay"))
    }


def cmd_inspect(args: argparse.Namespace) -> int:
    rec = _read_recording(args.recording)
    from collections import Counter

    fault_counts = Counter(str(m.get("kind")) for m in rec.faults)
    duration = (rec.last_ns - rec.first_ns) / 1e9 if rec.first_ns is not None else 0.0
    counts = dict(rec.broadcasts)
    info = {
        "recording": str(args.recording),
        "run_id": rec.run.get("run_id"),
        "topology": (rec.run.get("topology") or {}).get("name"),
        "clock": rec.run.get("clock"),
        "t_end": rec.run.get("t_end"),
        "duration_s": duration,
        "messages": sum(rec.topic_counts.values()),
        "topics": dict(sorted(rec.topic_counts.items())),
        "broadcasts": {a: counts.get(a, 0) for a in rec.run.get("agents", sorted(counts))},
        "total_broadcasts": sum(counts.values()),
        "control_messages": rec.control_messages,
        "rejected": rec.rejected,
        "truncated": rec.truncated,
        "verification": rec.verification,
        "security": rec.run.get("security", "off"),
        "faults": {k: fault_counts.get(k, 0) for k in ("drop", "delay", "stale", "crash")},
        "links": _recorded_links(rec),
        **_recorded_timing(rec),
    }
    if args.json:
        print(json.dumps(info, indent=2))
        return 0
    print(f"recording:  {info['recording']}")
    print(f"run:        {info['run_id']} ({info['topology']}, {info['clock']} clock, t_end {info['t_end']})")
    print(f"duration:   {duration:.3f} s wall, {info['messages']} messages")
    print("topics:")
    for topic, n in info["topics"].items():
        print(f"  {n:7d}  {topic}")
    per_agent = ", ".join(f"{a}: {n}" for a, n in info["broadcasts"].items())
    print(f"broadcasts: {info['total_broadcasts']} ({per_agent})")
    print(f"control messages: {info['control_messages']}; rejected on the wire: {info['rejected']}; "
          f"security: {info['security']}")  # fmt: skip
    f = info["faults"]
    print(f"faults: {f['drop']} dropped, {f['delay']} delayed, {f['stale']} stale, {f['crash']} crashed")
    for key, what in (("lateness_ms", "lateness (ms)"), ("delivery_delay_ms", "delivery delay (ms)")):
        if info.get(key) and info[key]["p50"] is not None:
            q = info[key]
            print(f"{what}: p50 {q['p50']:.3f}, p99 {q['p99']:.3f}, max {q['max']:.3f}")
    if info["links"] is not None:
        print("links:   from     to    sent  delivered  dropped  delayed  stale")
        for row in info["links"]:
            print(f"       {row['from']:>6} {row['to']:>6} {row['sent']:7d} {row['delivered']:10d} "
                  f"{row['dropped']:8d} {row['delayed']:8d} {row['stale']:6d}")  # fmt: skip
    v = rec.verification
    if v is None:
        cut = "the file was cut short (no footer)" if rec.truncated else "the recorder did not finish"
        print(f"verification: none ({cut})")
    else:
        state = "ok" if v["ok"] else "FAILED"
        print(f"verification: {state} ({v['recorded_broadcasts']} recorded, {v['sent_broadcasts']} sent)")
    return 0


def cmd_report(args: argparse.Namespace) -> int:
    from topology.limits import HORIZON

    rec = _read_recording(args.recording)
    if rec.run["t_end"] > HORIZON.value():
        raise UsageError(
            f"{args.recording}: t_end {rec.run['t_end']:g} s is over the limit of {HORIZON.value():g} s "
            f"({HORIZON.hint()})"
        )
    _check_out_dir(args.out)
    mismatches = _draw_from_recording(args.recording, args.out)
    print(f"wrote trajectories.png, inputs.png and triggers.png to {args.out}/")
    if mismatches:
        print(f"warning: replaying the recording disagreed with {mismatches} broadcast(s)")
    return 0


def cmd_router(args: argparse.Namespace) -> int:
    import signal
    import threading

    from bus.session import open_session, zenoh_error_text
    from security.credentials import CredentialsError, read_router

    try:
        doc = None if args.credentials is None else read_router(args.credentials)
    except CredentialsError as exc:
        raise UsageError(str(exc)) from None
    try:
        session = open_session("router", listen=[args.listen], credentials=doc)
    except Exception as exc:
        raise UsageError(f"--listen {args.listen}: cannot listen ({zenoh_error_text(exc)})") from None
    stop = threading.Event()
    signal.signal(signal.SIGTERM, lambda *_: stop.set())
    print(f"zenoh router listening on {args.listen} (Ctrl-C to stop)", file=sys.stderr)
    try:
        while not stop.wait(0.5):
            pass
    except KeyboardInterrupt:
        pass
    finally:
        session.close()
    return 0


COMMANDS = {
    "check": cmd_check,
    "simulate": cmd_simulate,
    "generate": cmd_generate,
    "run": cmd_run,
    "agent": cmd_agent,
    "record": cmd_record,
    "credentials": cmd_credentials,
    "inspect": cmd_inspect,
    "report": cmd_report,
    "router": cmd_router,
}


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of the `etswarm` console script."""
    try:
        args = build_parser().parse_args(argv)
        return COMMANDS[args.command](args)
    except (UsageError, TopologyError) as exc:
        # One line whatever a file name or value held (a newline in a path, say).
        print(f"etswarm: error: {' '.join(str(exc).split())}", file=sys.stderr)
        return EXIT_USAGE
    except KeyboardInterrupt:
        print("etswarm: interrupted", file=sys.stderr)
        return 130


if __name__ == "__main__":
    sys.exit(main())
