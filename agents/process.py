"""`etswarm agent`: one agent as its own OS process, talking over zenoh (a thin shell).

Exit status: 0 after a completed run, 2 when it cannot join (unknown id, no router, no
coordinator within the timeout, no id left to claim), 1 when the run broke off (coordinator lost).
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from etswarm.agents.driver import AgentSetupError
from etswarm.agents.node import AgentNode, CoordinatorLost, claim_id
from etswarm.bus.keys import RunKeys
from etswarm.bus.options import add_member_options, error_line, member_of
from etswarm.bus.shutdown import shielded


def agent_main(
    run_id: str, agent: str | None, connect: str, config_timeout: float, credentials: Path | None = None
) -> int:
    """Run one agent until the coordinator stops it; the exit status is returned. ``agent``
    None: claim an id from the coordinator first (``--claim``)."""
    from etswarm.security.member import join_as

    ids = {"run id": run_id} if agent is None else {"run id": run_id, "agent id": agent}
    bus = join_as(f"agent {agent or '(claiming)'}", connect, config_timeout, ids, credentials)
    if bus is None:
        return 2
    try:
        claimed = agent is None
        if agent is None:
            agent = claim_id(bus, RunKeys(run_id), config_timeout)
            print(f"agent {agent}: claimed from the coordinator", file=sys.stderr, flush=True)
        node = AgentNode(bus, run_id, agent, config_timeout=config_timeout)
        if claimed:  # its log lines also go to the recording (etswarm.agents.log)
            node.log.line("info", "claimed from the coordinator")
        outcome = node.run()
    except AgentSetupError as exc:
        print(error_line(f"agent {agent or '(claiming)'}:", exc), file=sys.stderr)
        return 2
    except CoordinatorLost as exc:
        print(error_line(f"agent {agent or '(claiming)'}:", exc), file=sys.stderr)
        return 1
    finally:
        shielded(bus.close, f"agent {agent or '(claiming)'}'s zenoh session")
    rep = outcome.report
    print(
        f"agent {agent}: {rep.broadcasts} broadcasts, {rep.received} received, {outcome.rejected} rejected",
        file=sys.stderr,
    )
    for why in outcome.reasons:
        print(f"agent {agent}: rejected: {why}", file=sys.stderr)
    return 0


def add_agent_options(p: argparse.ArgumentParser) -> None:
    """The options of ``etswarm agent`` (and of this module's lean entry point)."""
    who = p.add_mutually_exclusive_group(required=True)
    who.add_argument("--id", metavar="ID", help="this agent's id in the topology")
    who.add_argument(
        "--claim", action="store_true", help="take the next agent id nobody has claimed from the coordinator"
    )
    add_member_options(p)


def main(argv: list[str] | None = None) -> int:
    """``python -m etswarm.agents.process --run-id R --id I --connect E``: the lean entry `run` uses."""
    parser = argparse.ArgumentParser(prog="etswarm agent")
    add_agent_options(parser)
    args = parser.parse_args(argv)
    m = member_of(args)
    return agent_main(m.run_id, args.id, m.connect, m.timeout, m.credentials)


if __name__ == "__main__":
    sys.exit(main())
