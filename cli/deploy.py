"""`etswarm deploy k8s`: a swarm's Kubernetes manifests (:mod:`etswarm.coordinator.k8s`)."""

from __future__ import annotations

import argparse
import re
from pathlib import Path

from etswarm.cli.options import SubParsers, UsageError

_LABEL = re.compile(r"[a-z0-9]([-a-z0-9]*[a-z0-9])?")  # fullmatch: a DNS label, as Kubernetes names are
MAX_RUN_ID = 40  # the longest object name is the run id and "-topology"; a label holds 63


def add_parsers(sub: SubParsers) -> None:
    p = sub.add_parser("deploy", help="manifests to run a swarm on a cluster (Kubernetes)")
    targets = p.add_subparsers(dest="target", metavar="TARGET", required=True)
    k8s = targets.add_parser("k8s", help="Kubernetes: the router, the coordinator and recorder, the agents")
    k8s.add_argument("topology", metavar="TOPOLOGY", help="a topology file or a built-in name")
    k8s.add_argument("--agents-per-pod", type=int, default=25, metavar="M",
                     help="agents per pod of the agents' Indexed Job (default 25)")  # fmt: skip
    k8s.add_argument("--run-id", default="etswarm", help="the run id, also the objects' name prefix")
    k8s.add_argument("--image", default="etswarm:latest", help="the etswarm image (the Dockerfile's)")
    k8s.add_argument("--out", type=Path, required=True, help="the manifest file to write")
    k8s.set_defaults(handler=cmd_k8s)


def cmd_k8s(args: argparse.Namespace) -> int:
    from etswarm.cli.compose import write_file
    from etswarm.coordinator.k8s import manifest_text, manifests, shards
    from etswarm.topology.load import load_topology

    if not _LABEL.fullmatch(args.run_id) or len(args.run_id) > MAX_RUN_ID:
        raise UsageError(f"--run-id {args.run_id!r}: Kubernetes names need lower-case letters, digits and "
                         f"'-' (not at either end), at most {MAX_RUN_ID} characters")  # fmt: skip
    if not 1 <= args.agents_per_pod <= 10_000:
        raise UsageError(f"--agents-per-pod {args.agents_per_pod}: must be from 1 to 10000")
    topology = load_topology(args.topology)
    path = Path(args.topology)
    text = None
    if path.is_file():  # a file goes in a ConfigMap; a built-in name needs none
        text = path.read_text()
    objects = manifests(
        args.topology, topology.n, args.run_id, args.agents_per_pod, args.image,
        path.name if text is not None else None, text,
    )  # fmt: skip
    write_file(args.out, manifest_text(objects), "--out")
    pods = shards(topology.n, args.agents_per_pod)
    print(f"wrote {args.out}: {topology.n} agents in {pods} pods of at most {args.agents_per_pod} "
          f"(kubectl apply -f {args.out})")  # fmt: skip
    return 0
