"""`etswarm agents`: a group of agent processes on one host, started and ended together.

Rules:

1. Which agents: ``--count K`` claims K ids from the coordinator (``claim``: the ids nobody
   has, :mod:`etswarm.coordinator.claims`); else ``select_ids(spec, agents)`` with ``agents`` the
   run's ids in topology order (from the coordinator's ``run`` queryable). A spec is a
   comma-separated list of ids and ranges ``A..B`` (every agent from A to B in topology
   order, both included), or a shard ``k/m`` (the k-th of m contiguous blocks of nearly equal
   size, k from 1). Unknown ids, an empty selection, an id named twice or a bad shard are
   one-line errors.
2. One OS process per agent (``python -m etswarm.agents.process``), all in one process group of their
   own led by the first, started at most ``rate`` per second (so a thousand interpreters do
   not import at once).
3. The group is supervised until every process has exited: each exit is reported as it
   happens (an agent's status and the last line of its log, when not 0); the group's status
   is 0 if every agent exited 0, else that of the first that did not (128 + N for signal N).
4. Ctrl-C or SIGTERM ends the whole group by its id (SIGTERM, then SIGKILL after a grace), and
   nothing is left running on any exit path.
"""

from __future__ import annotations

import argparse
import signal
import subprocess
import sys
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from pathlib import Path

from etswarm.bus import shutdown
from etswarm.bus.shutdown import Terminated
from etswarm.coordinator.processes import ProcessGroup

CLAIMING = "claim-"  # a --count process's name in the group (its log: agent-claim-K.log): not an id
MAX_COUNT = 1_000_000  # the agent limit's ceiling (ETSWARM_MAX_AGENTS)
MIN_RATE, MAX_RATE = 0.01, 10_000.0  # starts a second: a start at most every 100 s, at least 0.1 ms apart


class SelectionError(ValueError):
    """A spec that does not select agents of the run; the text is one line naming the item."""


def select_ids(spec: str, agents: Sequence[str]) -> list[str]:
    """The agents a spec names, in topology order (rule 1)."""
    order = {a: k for k, a in enumerate(agents)}
    spec = spec.strip()
    if "/" in spec and ".." not in spec and "," not in spec:
        k_text, _, m_text = spec.partition("/")
        try:
            k, m = int(k_text), int(m_text)
        except ValueError:
            raise SelectionError(f"--ids {spec!r}: a shard is k/m with integers, e.g. 2/5") from None
        if not 1 <= k <= m:
            raise SelectionError(f"--ids {spec!r}: shard k/m needs 1 <= k <= m")
        if m > len(agents):
            raise SelectionError(f"--ids {spec!r}: {m} shards of {len(agents)} agents would leave some empty")
        n = len(agents)
        return list(agents[(k - 1) * n // m : k * n // m])
    chosen: list[str] = []
    seen: set[str] = set()
    for item in spec.split(","):
        item = item.strip()
        if not item:
            raise SelectionError(f"--ids {spec!r}: an empty item")
        if ".." in item:
            a, _, b = item.partition("..")
            for end in (a, b):
                if end not in order:
                    raise SelectionError(f"--ids {spec!r}: unknown agent {end!r} in range {item!r}")
            lo, hi = order[a], order[b]
            if lo > hi:
                raise SelectionError(f"--ids {spec!r}: range {item!r} runs backwards in topology order")
            names = list(agents[lo : hi + 1])
        elif item in order:
            names = [item]
        else:
            raise SelectionError(f"--ids {spec!r}: unknown agent {item!r}")
        for name in names:
            if name in seen:
                raise SelectionError(f"--ids {spec!r}: agent {name!r} is named twice")
            seen.add(name)
            chosen.append(name)
    return sorted(chosen, key=order.__getitem__)


@dataclass
class AgentGroup:
    """One process per agent in one process group (rules 2 to 4), on the launcher's
    :class:`etswarm.coordinator.processes.ProcessGroup` (logs ``agent-<id>.log``)."""

    logs: Path
    say: Callable[[str], None] = lambda line: print(line, file=sys.stderr, flush=True)
    procs: dict[str, subprocess.Popen[bytes]] = field(default_factory=dict)  # by agent id

    def __post_init__(self) -> None:
        self._group = ProcessGroup(self.logs)

    @property
    def pgid(self) -> int | None:
        return self._group.pgid

    def start(self, agent: str, argv: list[str]) -> None:
        self.procs[agent] = self._group.start(f"agent-{agent}", argv)

    def start_all(self, argvs: dict[str, list[str]], rate: float) -> None:
        """Rule 2: at most ``rate`` starts per second."""
        t0 = time.monotonic()
        for k, (agent, argv) in enumerate(argvs.items()):
            delay = t0 + k / rate - time.monotonic()
            if delay > 0:
                time.sleep(delay)
            self.start(agent, argv)
        self.say(f"started {len(argvs)} agent processes (process group {self.pgid})")

    def last_line(self, agent: str) -> str:
        return self._group.last_line(f"agent-{agent}")

    def supervise(self, poll: float = 0.2) -> int:
        """Rule 3: wait for every process, reporting each exit; the group's status."""
        running = dict(self.procs)
        status = 0
        while running:
            for agent, proc in list(running.items()):
                code = proc.poll()
                if code is None:
                    continue
                del running[agent]
                if code == 0:
                    continue
                what = f"was killed by signal {-code}" if code < 0 else f"exited with status {code}"
                self.say(f"agent {agent} (pid {proc.pid}) {what}: {self.last_line(agent)}")
                status = status or (128 - code if code < 0 else code)  # the shell's convention
            if running:
                time.sleep(poll)
        failed = sum(1 for p in self.procs.values() if p.returncode != 0)
        self.say(f"{len(self.procs) - failed} of {len(self.procs)} agents exited 0")
        return status

    def end(self) -> None:
        """Rule 4: SIGTERM the group, then SIGKILL what is left; reap everything."""
        self._group.end()


def group_main(
    run_id: str, connect: str, timeout: float, spec: str | int, logs: Path, *,
    credentials: Path | None = None, rate: float = 50.0, say: Callable[[str], None] | None = None,
) -> int:  # fmt: skip
    """Start the agents ``spec`` selects of run ``run_id`` (an int: that many ids claimed from
    the coordinator) and supervise them (rules 1 to 4). ``say`` takes the group's report lines
    (:attr:`AgentGroup.say`; None: each on stderr)."""
    from etswarm.agents.driver import AgentSetupError
    from etswarm.bus.keys import RunKeys
    from etswarm.bus.options import error_line
    from etswarm.recorder.node import RecorderSetupError, fetch_run
    from etswarm.security.member import join_as

    if credentials is not None:
        # A secure run's access control lets agent i ask only for its own row: the group cannot
        # read the agent order or claim ids, so it takes the ids as listed.
        if isinstance(spec, int) or any(".." in s or "/" in s for s in spec.split(",")):
            why = "a secure run's group takes a plain list of --ids (no ranges, shards or --count)"
            print(error_line(f"--credentials: {why}: only the coordinator may read the agent order"),
                  file=sys.stderr)  # fmt: skip
            return 2
        listed = [s.strip() for s in spec.split(",")]
        problem = _listed_problem(listed)
        if problem is not None:
            print(error_line(f"--ids {spec!r}: {problem}"), file=sys.stderr)
            return 2
        return _start_and_supervise(run_id, connect, timeout, listed, logs, credentials, rate, say)
    bus = join_as("agents", connect, timeout, {"run id": run_id}, None)
    if bus is None:
        return 2
    keys = RunKeys(run_id)
    try:
        run = fetch_run(bus, keys, timeout)
        listed_agents = run["agents"]
        agents = [str(a) for a in listed_agents] if isinstance(listed_agents, list) else []
        if isinstance(spec, int) and spec > len(agents):
            raise SelectionError(f"--count {spec}: run '{run_id}' has {len(agents)} agents")
        # --count: each process claims its own id as it starts (held while it lives, freed when it
        # exits: a group never holds claims for processes it has not started, or that failed)
        if isinstance(spec, int):
            ids = [f"{CLAIMING}{k}" for k in range(1, spec + 1)]
        else:
            ids = select_ids(spec, agents)
    except (RecorderSetupError, SelectionError, AgentSetupError) as exc:
        print(error_line(exc), file=sys.stderr)
        return 2
    finally:
        bus.close()  # the children join on their own sessions
    return _start_and_supervise(run_id, connect, timeout, ids, logs, credentials, rate, say)


def _listed_problem(listed: list[str]) -> str | None:
    """Why a secure group's plain list of ids cannot be started as listed, or None."""
    if not any(listed):
        return "empty (give the agents' ids)"
    if "" in listed:
        return f"an empty item (item {listed.index('') + 1})"
    seen: set[str] = set()
    for a in listed:
        if a in seen:
            return f"agent {a} named twice"
        seen.add(a)
    return None


def _start_and_supervise(
    run_id: str, connect: str, timeout: float, ids: list[str], logs: Path, credentials: Path | None,
    rate: float, say: Callable[[str], None] | None = None,
) -> int:  # fmt: skip
    from etswarm.bus.options import error_line

    if credentials is not None:
        missing = [a for a in ids if not (credentials / f"agent-{a}.json5").is_file()]
        if missing:
            print(error_line(f"--credentials {credentials}: no agent-{missing[0]}.json5"), file=sys.stderr)
            return 2
    from etswarm.bus.files import not_a_file

    logs_kind = not_a_file(logs)
    where = None if logs_kind in (None, "a directory") else f"--logs {logs}: is {logs_kind}, not a folder"
    bad_log = next((a for a in ids if not_a_file(logs / f"agent-{a}.log") is not None), None)
    if where is None and bad_log is not None:
        path = logs / f"agent-{bad_log}.log"
        where = f"--logs {logs}: {path.name} is {not_a_file(path)}, where a log file goes"
    if where is not None:
        print(error_line(f"{where}; no agent was started"), file=sys.stderr)
        return 2
    argvs = {}
    for a in ids:
        who = ["--claim"] if a.startswith(CLAIMING) else ["--id", a]
        argv = [sys.executable, "-m", "etswarm.agents.process", "--run-id", run_id, *who]
        argv += ["--connect", connect, "--timeout", f"{timeout:g}"]
        if credentials is not None:
            argv += ["--credentials", str(credentials / f"agent-{a}.json5")]
        argvs[a] = argv
    group = AgentGroup(logs) if say is None else AgentGroup(logs, say=say)
    shutdown.install()  # the first SIGINT/SIGTERM interrupts, later ones are only noted
    try:
        try:
            group.start_all(argvs, rate)
            return group.supervise()
        finally:
            shutdown.shielded(group.end, f"ending the agents' process group {group.pgid}")
    except Terminated:
        n = len(group.procs)
        print(f"etswarm: terminated (SIGTERM): stopped the {n} agent processes", file=sys.stderr)
        return 128 + signal.SIGTERM
    except KeyboardInterrupt:
        print(f"etswarm: interrupted: stopped the {len(group.procs)} agent processes", file=sys.stderr)
        return 130


def add_group_options(p: argparse.ArgumentParser) -> None:
    """The options of ``etswarm agents`` (and of this module's entry point)."""
    from etswarm.bus.options import endpoint_type, in_range, wait_seconds

    count = in_range(int, lambda v: 1 <= v <= MAX_COUNT, f"an integer from 1 to {MAX_COUNT:,}")
    want = f"a number of starts a second from {MIN_RATE:g} to {MAX_RATE:g}"
    rate = in_range(float, lambda v: MIN_RATE <= v <= MAX_RATE, want)

    which = p.add_mutually_exclusive_group(required=True)
    which.add_argument(
        "--ids", metavar="SPEC",
        help="which agents: ids and ranges A..B (topology order), e.g. 1,4..9, or a shard k/m, e.g. 2/5",
    )  # fmt: skip
    which.add_argument(
        "--count", type=count, metavar="K", help="K agents, their ids claimed from the coordinator (compose)"
    )
    p.add_argument("--run-id", "--run", dest="run_id", required=True, metavar="RUN", help="the run to join")
    p.add_argument(
        "--connect", required=True, type=endpoint_type("--connect"), metavar="ENDPOINT",
        help="the zenoh router",
    )  # fmt: skip
    p.add_argument(
        "--timeout", type=wait_seconds, default=30.0, metavar="S",
        help="longest wait for the router and the coordinator, for each agent (default 30 s)",
    )  # fmt: skip
    p.add_argument(
        "--credentials", type=Path, metavar="DIR",
        help="a secure run's folder holding agent-<id>.json5 for each agent started here",
    )  # fmt: skip
    p.add_argument("--logs", type=Path, default=Path("logs"), metavar="DIR", help="agent logs (./logs)")
    p.add_argument("--rate", type=rate, default=50.0, metavar="R", help="start at most R processes a second")


def main(argv: list[str] | None = None) -> int:
    """``python -m etswarm.coordinator.group --run-id R --connect E --ids SPEC``."""
    parser = argparse.ArgumentParser(prog="etswarm agents")
    add_group_options(parser)
    args = parser.parse_args(argv)
    return group_main(
        args.run_id, args.connect, args.timeout, args.ids if args.count is None else args.count, args.logs,
        credentials=args.credentials, rate=args.rate,
    )  # fmt: skip


if __name__ == "__main__":
    sys.exit(main())
