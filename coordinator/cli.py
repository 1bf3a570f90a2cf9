"""The `etswarm` command line: a thin shell over the pure cores.

Every bad input ends with one line on stderr (``etswarm: error: ...``) and exit status 2;
``--json`` output goes alone on stdout.
"""

from __future__ import annotations

import argparse
import json
import sys
from collections.abc import Sequence
from pathlib import Path
from typing import Any, NoReturn

import numpy as np

from topology.errors import TopologyError
from topology.model import FloatArray, Topology

EXIT_USAGE = 2


class UsageError(Exception):
    """Bad input from the user: printed as one line, exit status 2."""


class _Parser(argparse.ArgumentParser):
    def error(self, message: str) -> NoReturn:
        # argparse prints the usage block; keep the one-line contract instead.
        raise UsageError(message)


def _protocol_overrides(p: argparse.ArgumentParser) -> None:
    g = p.add_argument_group("protocol overrides (default: the topology file's values)")
    for name in ("saturation", "rho", "delta", "beta", "theta", "psi0"):
        g.add_argument(f"--{name.replace('_', '-')}", type=float, metavar="X")
    g.add_argument("--gain", choices=("paper", "local"), help="gain rule: paper (default) or local")


def _initial_state_options(p: argparse.ArgumentParser) -> None:
    g = p.add_mutually_exclusive_group()
    g.add_argument(
        "--x0-seed", type=int, metavar="S", help="x0 = default_rng(S).uniform(-1, 1, (n, d)); default 0"
    )
    g.add_argument("--x0", type=Path, metavar="FILE", help="JSON object {agent: [d floats]}")
    p.add_argument("--t-end", type=float, metavar="T", help="horizon (default: the topology's)")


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

    p = sub.add_parser("generate", help="write a random structurally balanced network as YAML")
    p.add_argument("--agents", type=int, required=True, metavar="N")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--degree", type=float, default=4.0, help="mean degree (default 4)")
    p.add_argument("--dimension", type=int, default=3)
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


def load_x0(args: argparse.Namespace, topology: Topology) -> FloatArray:
    """Initial states from --x0 FILE or --x0-seed S (default seed 0), shape (n, d)."""
    from coordinator.simulate import initial_states

    if args.x0 is None:
        return initial_states(topology, 0 if args.x0_seed is None else args.x0_seed)
    try:
        data = json.loads(args.x0.read_text())
    except (OSError, UnicodeDecodeError) as exc:
        raise UsageError(f"--x0 {args.x0}: cannot read ({exc.__class__.__name__})") from None
    except json.JSONDecodeError as exc:
        raise UsageError(f"--x0 {args.x0}: not valid JSON (line {exc.lineno})") from None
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
            or not all(isinstance(v, int | float) and not isinstance(v, bool) for v in row)
            or not np.all(np.isfinite(row))
        ):
            raise UsageError(f"--x0 {args.x0}: agent '{agent}' needs {topology.dimension} finite numbers")
        x0[i] = row
    return x0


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
        "protocol": vars(topology.protocol) | {},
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
    tmp = path.with_name(path.name + ".tmp")
    tmp.write_text(text)
    tmp.replace(path)


def _check_out_dir(out: Path | None) -> None:
    if out is not None and out.exists() and not out.is_dir():
        raise UsageError(f"--out {out}: exists and is not a directory")


def cmd_simulate(args: argparse.Namespace) -> int:
    from coordinator.simulate import simulate
    from coordinator.summary import build_summary

    topology = _load(args)
    x0 = load_x0(args, topology)
    _check_out_dir(args.out)
    result = simulate(topology, x0, trace=args.out is not None)
    summary = build_summary(topology, "exact", result.t_end, result.reports)
    if args.out is not None:
        from recorder.plots import draw_figures

        events = [
            {"t": b.t, "agent": b.agent, "seq": b.seq, "x_hat": b.x_hat.tolist()} for b in result.broadcasts
        ]
        write_run_outputs(args.out, summary, events)
        draw_figures(
            topology, result.traces, summary["trigger_times"], result.t_end, summary["t_sf"], args.out
        )
    if args.json:
        print(json.dumps(summary))
    else:
        _print_run(summary, args.out)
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

    if args.agents < 2:
        raise UsageError(f"--agents {args.agents}: a network needs at least 2 agents")
    if args.dimension < 1:
        raise UsageError(f"--dimension {args.dimension}: must be at least 1")
    doc = random_network_document(
        args.agents, seed=args.seed, dimension=args.dimension, mean_degree=args.degree
    )
    _write_atomic(args.out, yaml.safe_dump(doc, sort_keys=False))
    print(f"wrote {args.out}: {args.agents} agents, {len(doc['edges'])} edges")
    return 0


COMMANDS = {"check": cmd_check, "simulate": cmd_simulate, "generate": cmd_generate}


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of the `etswarm` console script."""
    try:
        args = build_parser().parse_args(argv)
        return COMMANDS[args.command](args)
    except (UsageError, TopologyError) as exc:
        print(f"etswarm: error: {exc}", file=sys.stderr)
        return EXIT_USAGE
    except KeyboardInterrupt:
        print("etswarm: interrupted", file=sys.stderr)
        return 130


if __name__ == "__main__":
    sys.exit(main())
