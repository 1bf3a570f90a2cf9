"""Option adders paired with translators that return typed objects (zenoh-python's habit).

Each ``add_*`` puts a group of options on a parser; its translator turns the parsed arguments
into what the library takes: a :class:`etswarm.topology.model.Topology`, an (n, d) array of initial
states, a :class:`FaultOptions`. A bad value ends in one line through :class:`Parser`.
"""

from __future__ import annotations

import argparse
import math
import sys
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any, NoReturn, TypeAlias

from etswarm.bus.clock import ClockKind
from etswarm.bus.data import JSONValue
from etswarm.bus.options import in_range, seed
from etswarm.topology.errors import TopologyError
from etswarm.topology.laws import LawError, LawSpec, parse_law
from etswarm.topology.limits import MAX_DIMENSION

if TYPE_CHECKING:
    from etswarm.coordinator.request import RunRequest
    from etswarm.faults.plan import FaultPlan
    from etswarm.topology.model import Document, FloatArray, Topology


class UsageError(Exception):
    """Bad input from the user: printed as one line, exit status 2."""


class Failed(Exception):
    """A run that broke off or did not verify (or a recording that does not): one line naming
    the cause, exit status 1."""


class Parser(argparse.ArgumentParser):
    """argparse with the one-line error contract, and no abbreviated options (``--run`` is the
    alias of ``--run-id`` only where a member joins a run, never a prefix of another option)."""

    def __init__(self, *args: Any, **kwargs: Any) -> None:
        kwargs.setdefault("allow_abbrev", False)
        super().__init__(*args, **kwargs)

    def error(self, message: str) -> NoReturn:
        # argparse prints the usage block; keep the one-line contract instead.
        raise UsageError(message)


# What a command group adds its parsers to (etswarm.cli.main: one per group module)
SubParsers: TypeAlias = "argparse._SubParsersAction[Parser]"  # a string: not subscriptable at run time

# a mean degree above the agent limit's ceiling (10^6) is the complete graph anyway; 1e308 made round(inf)
degree = in_range(float, lambda v: 0 <= v <= 1e6, "a finite number >= 0, at most 10^6")
dimension = in_range(int, lambda v: 1 <= v <= MAX_DIMENSION, f"an integer from 1 to {MAX_DIMENSION}")
event_budget = in_range(int, lambda v: 1 <= v <= 10**12, "an integer from 1 to 10^12")
silence = in_range(float, lambda v: 0 < v < math.inf, "a positive number of sim seconds")


def agent_count(text: str) -> int:
    """An argparse type: a number of agents from 2 to the agent limit."""
    from etswarm.topology.limits import AGENTS, max_agents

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


# -- the topology and its protocol overrides -------------------------------------------------
_PROTOCOL = ("saturation", "rho", "delta", "beta", "theta", "psi0")


def add_topology(p: argparse.ArgumentParser) -> None:
    """The TOPOLOGY argument and the protocol overrides; :func:`topology_of` reads them."""
    p.add_argument(
        "topology", metavar="TOPOLOGY",
        help="a YAML file or a built-in name: paper-g1, paper-g1-leader, random-N, random-N-SEED",
    )  # fmt: skip
    g = p.add_argument_group("protocol overrides (default: the topology file's values)")
    for name in _PROTOCOL:
        g.add_argument(f"--{name}", type=float, metavar="X", help=f"{name} of every agent")
    g.add_argument("--gain", choices=("paper", "local"), help="gain rule: paper (default) or local")
    p.add_argument(
        "--law", type=law_option, metavar="SPEC",
        help="the triggering law: dynamic (the paper's, default), static, threshold:c0=C0,c1=C1,alpha=A, "
        "periodic:h=H or petc:h=H (default: the topology's law: section)",
    )  # fmt: skip


def law_option(text: str) -> LawSpec:
    """An argparse type: ``--law SPEC`` checked (:func:`etswarm.topology.laws.parse_law`)."""
    try:
        return parse_law(text)
    except LawError as exc:
        raise argparse.ArgumentTypeError(str(exc).removeprefix("--law ")) from None


def overrides(args: argparse.Namespace) -> dict[str, JSONValue]:
    """The protocol overrides, ``--law`` (the ``law:`` section it replaces) and ``--t-end`` (the
    run's horizon, checked as the topology's)."""
    out: dict[str, JSONValue] = {k: getattr(args, k) for k in (*_PROTOCOL, "gain")}
    law = getattr(args, "law", None)
    if law is not None:
        out["law"] = law.as_dict()
    if getattr(args, "t_end", None) is not None:
        out["horizon"] = args.t_end
    return out


def topology_of(args: argparse.Namespace) -> Topology:
    from etswarm.topology.load import load_topology

    return load_topology(args.topology, overrides(args))


def topology_and_document(args: argparse.Namespace) -> tuple[Topology, Document]:
    """The topology and its effective document (what the recorder is given)."""
    from etswarm.topology.load import effective_document, load_document, topology_from_document

    doc, label = load_document(args.topology)
    doc = effective_document(doc, overrides(args))
    return topology_from_document(doc, label), doc


# -- initial states --------------------------------------------------------------------------
def add_initial_state(p: argparse.ArgumentParser) -> None:
    """``--x0-seed S | --x0 FILE`` and ``--t-end``; :func:`initial_state_of` reads them."""
    g = p.add_mutually_exclusive_group()
    g.add_argument(
        "--x0-seed", type=seed, metavar="S", help="x0 = default_rng(S).uniform(-1, 1, (n, d)); default 0"
    )
    g.add_argument("--x0", type=Path, metavar="FILE", help="JSON object {agent: [d floats]}")
    p.add_argument("--t-end", type=float, metavar="T", help="horizon, sim seconds (default: the topology's)")


def initial_state_of(args: argparse.Namespace, topology: Topology) -> FloatArray:
    """Initial states of shape (n, d) from ``--x0 FILE`` or ``--x0-seed S`` (default seed 0)."""
    from etswarm.topology.initial import initial_states, load_initial_states

    if args.x0 is None:
        return initial_states(topology, 0 if args.x0_seed is None else args.x0_seed)
    return load_initial_states(args.x0, topology)


# -- faults ----------------------------------------------------------------------------------
@dataclass(frozen=True)
class FaultOptions:
    """The faults of a run: the plan (None when it does nothing), the keepalive and the budget."""

    plan: FaultPlan | None
    max_silence: float | None
    max_events: int | None


def add_faults(p: argparse.ArgumentParser) -> None:
    """The fault plan, its shorthands, the keepalive and the event budget; :func:`faults_of`."""
    g = p.add_argument_group("faults (docs/design.md, Faults; default: none)")
    g.add_argument("--faults", type=Path, metavar="FILE", help="a fault plan (YAML): links, crashes")
    g.add_argument("--drop", type=float, metavar="P", help="drop every copy with probability P")
    g.add_argument("--delay", type=float, metavar="S", help="delay every copy by S sim seconds")
    g.add_argument("--fault-seed", type=int, metavar="N", help="seed of the fates (default: the plan's, 0)")
    g.add_argument(
        "--max-silence", type=silence, metavar="T", help="keepalive: broadcast at least every T sim seconds"
    )
    p.add_argument(
        "--max-events", type=event_budget, default=None, metavar="N",
        help="stop with an error past N events (default 1,000,000)",
    )  # fmt: skip


def faults_of(args: argparse.Namespace, topology: Topology, clock: ClockKind, t_end: float) -> FaultOptions:
    from etswarm.faults.parse import build_plan, load_fault_document, shadowed_shorthand
    from etswarm.faults.plan import FaultPlanError

    try:
        doc = None if args.faults is None else load_fault_document(args.faults)
        plan = build_plan(
            doc, drop=args.drop, delay=args.delay, seed=args.fault_seed, agents=topology.agents,
            horizon=t_end, clock=clock, label=str(args.faults or "faults"),
        )  # fmt: skip
    except FaultPlanError as exc:
        raise UsageError(str(exc)) from None
    why = None if doc is None else shadowed_shorthand(plan, args.drop, args.delay, str(args.faults))
    if why is not None:
        print(f"etswarm: warning: {why}", file=sys.stderr)
    return FaultOptions(plan if plan.active else None, args.max_silence, args.max_events)


def add_out(p: argparse.ArgumentParser, what: str, required: bool = False) -> None:
    p.add_argument("--out", type=Path, required=required, metavar="DIR", help=what)


def add_force(p: argparse.ArgumentParser) -> None:
    p.add_argument(
        "--force", action="store_true",
        help="replace the run an existing --out folder holds (else such a folder is refused)",
    )  # fmt: skip


def add_json(p: argparse.ArgumentParser, what: str) -> None:
    p.add_argument("--json", action="store_true", help=f"print {what} as JSON, alone on stdout")


def add_verbose(p: argparse.ArgumentParser, what: str) -> None:
    p.add_argument("--verbose", action="store_true", help=f"also print {what}")


def request_of(
    args: argparse.Namespace, clock: ClockKind, run_id: str = "", speed: float = 1.0
) -> RunRequest:
    """The one request of a run (``simulate`` or ``run``) from its options: the topology with its
    overrides, x0, the horizon (``--t-end``, else the topology's: named here once), the faults."""
    from etswarm.coordinator.request import RunRequest
    from etswarm.coordinator.sequencer import MAX_EVENTS

    topology, document = topology_and_document(args)
    x0 = initial_state_of(args, topology)
    t_end = topology.horizon  # --t-end is the topology's horizon override, checked with it
    faults = faults_of(args, topology, clock, t_end)
    return RunRequest(
        run_id, topology, x0, t_end, faults.plan, faults.max_silence, clock=clock, speed=speed,
        max_events=faults.max_events or MAX_EVENTS, document=document,
    )  # fmt: skip


def faults_shown(request: RunRequest) -> bool:
    """Whether a run's output has a faults line: a fault plan or a keepalive."""
    return request.faults is not None or request.max_silence is not None
