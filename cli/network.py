"""`etswarm check` and `etswarm generate`: a network as data."""

from __future__ import annotations

import argparse
import json
from pathlib import Path

from etswarm.bus.options import seed
from etswarm.cli.files import write_atomic
from etswarm.cli.options import (
    SubParsers,
    UsageError,
    add_json,
    add_topology,
    agent_count,
    degree,
    dimension,
    topology_of,
)
from etswarm.cli.printing import print_check


def add_parsers(sub: SubParsers) -> None:
    p = sub.add_parser("check", help="check a topology: edges, bipartition, assumptions, gains")
    add_topology(p)
    add_json(p, "the check")
    p.set_defaults(handler=cmd_check)

    p = sub.add_parser("generate", help="write a random structurally balanced network as YAML")
    p.add_argument("--agents", type=agent_count, required=True, metavar="N", help="number of agents")
    p.add_argument("--seed", type=seed, default=0, metavar="S", help="random seed (default 0)")
    p.add_argument("--degree", type=degree, default=4.0, metavar="K", help="mean degree (default 4)")
    p.add_argument("--dimension", type=dimension, default=3, metavar="D", help="state dimension (default 3)")
    p.add_argument("--out", type=Path, required=True, metavar="FILE", help="the YAML file to write")
    p.set_defaults(handler=cmd_generate)


def cmd_check(args: argparse.Namespace) -> int:
    from etswarm.topology.report import check_report

    rep = check_report(topology_of(args))
    if args.json:
        print(json.dumps(rep, indent=2))
    else:
        print_check(rep)
    return 0


def cmd_generate(args: argparse.Namespace) -> int:
    import yaml

    from etswarm.topology.generate import random_network_document
    from etswarm.topology.limits import VALUES

    n, d = args.agents, args.dimension
    edges = min(round(args.degree * n / 2), n * (n - 1) // 2)
    values = n + max(edges, n - 1) * (d * d + d + 7) + 20  # nodes of the YAML document
    limit = int(VALUES.value())
    if values > limit:
        raise UsageError(
            f"--agents {n} --degree {args.degree:g} --dimension {d}: about {values} values, over the "
            f"limit of {limit} for a topology ({VALUES.hint()})"
        )
    doc = random_network_document(n, seed=args.seed, dimension=d, mean_degree=args.degree)
    write_atomic(args.out, yaml.safe_dump(doc, sort_keys=False))
    edges = doc["edges"]
    print(f"wrote {args.out}: {n} agents, {len(edges) if isinstance(edges, list) else 0} edges")
    return 0
