"""`etswarm simulate`: the whole swarm in one process on the exact clock."""

from __future__ import annotations

import argparse

from etswarm.bus.clock import ClockKind
from etswarm.cli.files import EventLine, Staging, check_out_dir, clear_run, stage_run_outputs
from etswarm.cli.options import (
    Failed,
    SubParsers,
    add_faults,
    add_force,
    add_initial_state,
    add_json,
    add_out,
    add_topology,
    add_verbose,
    faults_shown,
    request_of,
)
from etswarm.cli.printing import print_summary


def add_parsers(sub: SubParsers) -> None:
    p = sub.add_parser("simulate", help="run the whole swarm in one process on the exact clock")
    add_topology(p)
    add_initial_state(p)
    add_out(p, "write summary.json, events.jsonl and the figures here")
    add_force(p)
    add_json(p, "the run summary")
    add_verbose(p, "a table of every agent")
    add_faults(p)
    p.set_defaults(handler=cmd_simulate)


def cmd_simulate(args: argparse.Namespace) -> int:
    from etswarm.coordinator.request import simulate_request
    from etswarm.coordinator.sequencer import EventBudgetExceeded
    from etswarm.coordinator.summary import build_summary

    request = request_of(args, ClockKind.EXACT)
    topology, plan = request.topology, request.faults
    check_out_dir(args.out, runs=True, force=args.force)
    try:
        result = simulate_request(request, trace=args.out is not None)
    except EventBudgetExceeded as exc:  # a ZenoBudget: the law, the agent, the time (exit 1)
        raise Failed(f"{topology.name}: {exc}") from None
    summary = build_summary(topology, ClockKind.EXACT, result.t_end, result.reports, links=result.links)
    print_summary(summary, as_json=args.json, verbose=args.verbose, faults=faults_shown(request))
    if args.out is not None:
        from etswarm.cli.recordings import wrote_line
        from etswarm.figures.data import figure_data
        from etswarm.figures.plots import draw_figures

        events: list[EventLine] = [
            {"t": b.t, "agent": b.agent, "seq": b.seq, "x_hat": list(b.x_hat)} for b in result.broadcasts
        ]
        crashed = {r.agent: r.crashed for r in result.reports if r.crashed is not None}
        data = figure_data(
            topology, result.traces, summary["trigger_times"], result.t_end, summary["t_sf"],
            crashes=crashed, faults=plan,
        )  # fmt: skip
        with Staging(args.out) as stage:  # all of them, or none
            stage_run_outputs(stage, summary, events)
            draw_figures(data, stage.folder)
            line = wrote_line(stage, args.out)
            if args.force:
                clear_run(args.out)
            stage.commit()
        if not args.json:
            print(line)
    return 0
