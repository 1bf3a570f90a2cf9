"""`etswarm run`: an embedded router, the recorder and one OS process per agent, on the
virtual or the real-time clock. The process shell around the run's coordinator
(:mod:`etswarm.coordinator.virtual`, :mod:`etswarm.coordinator.realtime`).

Every process it starts is in one process group of its own (the first child leads it) and is
ended by that group's id on any exit path: success, failure, Ctrl-C or SIGTERM.
"""

from __future__ import annotations

import dataclasses
import os
import sys
import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

from etswarm.bus.clock import ClockKind
from etswarm.bus.keys import RunKeys, check_chunk
from etswarm.bus.session import kind_of
from etswarm.bus.shutdown import shielded
from etswarm.bus.transport import Bus
from etswarm.coordinator.lifecycle import Phase, RunCoordinator
from etswarm.coordinator.processes import Pauses, ProcessGroup
from etswarm.coordinator.realtime import RealtimeClock, RealtimeCoordinator
from etswarm.coordinator.request import RunRequest
from etswarm.coordinator.simulate import link_rows
from etswarm.coordinator.spec import CoordinatorOutcome, RunFailed, Waits, plan_document
from etswarm.coordinator.summary import Latency, LinkRow, Summary, Timing, build_summary, percentiles
from etswarm.coordinator.virtual import VirtualCoordinator
from etswarm.faults.plan import FaultPlan
from etswarm.recorder.records import RunDocument
from etswarm.security.chain import run_router_file
from etswarm.security.credentials import read_member, read_router
from etswarm.security.ids import check_run_id
from etswarm.topology.model import Document, FloatArray, Topology


def _member(folder: Path | None, member: str) -> list[str]:
    """The credentials argument of a member's process: a file's path, never a password."""
    return [] if folder is None else ["--credentials", str(folder / f"{member}.json5")]


def neighbour_ids(topology: Topology) -> dict[str, list[str]]:
    """Each agent's neighbours, by id."""
    return {a: [topology.agents[j] for j, _ in topology.neighbours(i)] for i, a in enumerate(topology.agents)}


def check_credentials(opts: RunOptions, run_id: str, topology: Topology) -> None:
    """A given credentials folder, checked (made for this run id and topology: ValueError
    otherwise) before anything is written; a warning on stderr if others may read it."""
    from etswarm.security.credentials import check_folder, loose_files, loose_warning
    from etswarm.security.errors import CredentialsError

    if opts.credentials is None:
        return
    try:
        if opts.external and opts.connect is not None:
            coordinator = opts.credentials / "coordinator.json5"
            read_member(coordinator)  # the others bring their own files
            loose = loose_files([coordinator])
        else:
            loose = check_folder(opts.credentials, run_id, neighbour_ids(topology))
    except CredentialsError as exc:
        raise ValueError(str(exc)) from None
    line = loose_warning(f"--credentials {opts.credentials}", loose)
    if line is not None:
        print(line, file=sys.stderr)
    opts.credentials_checked = True


def secure_folder(opts: RunOptions, run_id: str, topology: Topology) -> Path:
    """The run's credentials: the given folder (:func:`check_credentials`) or a new one in
    OUT/credentials."""
    from etswarm.security.errors import CredentialsError
    from etswarm.security.write import write_credentials

    if opts.credentials is not None:
        if not opts.credentials_checked:
            check_credentials(opts, run_id, topology)
        return opts.credentials
    try:
        return write_credentials(opts.out / "credentials", run_id, neighbour_ids(topology), opts.tls)
    except CredentialsError as exc:
        raise ValueError(str(exc)) from None


@dataclass
class RunOptions:
    """How a run is launched (what the run is, is its :class:`RunRequest`)."""

    out: Path
    connect: str | None = None
    listen: str | None = None
    external: bool = False
    join_timeout: float | None = None
    step_timeout: float = 20.0
    progress: Callable[[float, int], None] | None = None
    secure: bool = False
    credentials: Path | None = None  # a folder made by `etswarm credentials` (else OUT/credentials)
    tls: bool = False
    credentials_checked: bool = False  # check_credentials already ran
    live: int | None = None  # serve the live view on this port (0: any free one)
    # phase_progress(phase, done, total) while the swarm starts: "spawning" (processes started),
    # "joining" (agents joined), from the launcher's thread and the coordinator's watchdog
    phase_progress: Callable[[str, int, int], None] | None = None


def spawn_window() -> int:
    """How many agent processes may be starting (spawned, not joined yet) at once: enough to keep
    every core busy, few enough that a thousand interpreters never start together (their imports
    would starve the router's and the early agents' zenoh threads; measured in
    docs/architecture.md)."""
    return 8 * (os.cpu_count() or 1)


CHECK_ALIVE_S = 0.25  # how often the paced spawning looks for a child that exited (as the watchdog does)


def wait_for_joins(coordinator: RunCoordinator, group: ProcessGroup, joined: int, timeout: float) -> None:
    """Pace the spawning: wait until at least ``joined`` agents have joined; RunFailed if a
    process exits with an error meanwhile, or nobody joins for ``timeout`` seconds."""
    last, since = coordinator.joined, time.monotonic()
    checked = since
    while coordinator.joined < joined:
        clock = time.monotonic()
        if clock - checked >= CHECK_ALIVE_S:  # a poll of every child: not on each 10 ms look
            group.check_alive()
            checked = clock
        now = coordinator.joined
        if now != last:
            last, since = now, clock
        elif clock - since > timeout:
            raise RunFailed(f"agents did not join within {timeout:g} s ({now} joined, {joined} needed "
                            "before more start)")  # fmt: skip
        time.sleep(0.01)


def check_run_id_free(bus: Bus, keys: RunKeys, timeout: float = 1.0) -> None:
    """ValueError if another coordinator already runs this run id on this router."""
    taken = bus.live_tokens(keys.alive("coordinator", "*"), timeout)
    if taken:
        raise ValueError(
            f"run id '{keys.run_id}' is already in use on this router "
            f"(another coordinator holds {taken[0]}); choose another --run-id"
        )


def links_of(topology: Topology, outcome: CoordinatorOutcome) -> list[LinkRow]:
    """The links table (docs/design.md) from the senders' counts and the receivers' summaries."""
    sums = outcome.summaries
    sent = {a: s.broadcasts for a, s in sums.items()}
    return link_rows(topology, sent, {a: s.links for a, s in sums.items()})


def make_run_document(
    run_id: str, document: Document, topology: Topology, x0: FloatArray, t_end: float,
    faults: FaultPlan | None = None, max_silence: float | None = None,
    clock: ClockKind = ClockKind.VIRTUAL, speed: float = 1.0,
    security: str = "off",
) -> RunDocument:  # fmt: skip
    """What the ``run`` queryable serves: enough for a recording to stand on its own."""
    return {
        "run_id": run_id,
        "clock": clock,
        "speed": speed,
        "topology": document,
        "agents": list(topology.agents),
        "x0": {a: x0[i].tolist() for i, a in enumerate(topology.agents)},
        "t_end": t_end,
        "faults": plan_document(faults),
        "security": security,
        "max_silence": max_silence,
        "law": topology.law.as_dict(),
    }


def timing_of(outcome: CoordinatorOutcome, spawn_seconds: float | None = None) -> Timing:
    """Wall-clock figures of a run: spawning (paced by the joins), the rest of the joining,
    stepping, and per broadcast event (grant)."""
    walls = sorted(outcome.step_walls)
    rounds = sorted(outcome.round_sizes)
    handled = sum(s.handled for s in outcome.summaries.values())
    cpu = sum(s.handler_cpu_s for s in outcome.summaries.values())
    swarm_cpu = outcome.steps_cpu_seconds
    return {
        "spawn_s": spawn_seconds,
        "join_s": outcome.join_seconds,
        "start_s": outcome.start_seconds,
        "start_cpu_s": outcome.start_cpu_seconds,
        "steps_s": outcome.steps_seconds,
        "events": len(walls),
        "per_event_mean_s": outcome.steps_seconds / len(walls) if walls else None,
        "per_event_median_s": walls[len(walls) // 2] if walls else None,
        "per_event_p90_s": walls[int(0.9 * len(walls))] if walls else None,
        # CPU time an agent spends on one state or clock message (decode, law, publish)
        "agent_handler_cpu_mean_s": cpu / handled if handled else None,
        # CPU time of the whole swarm per event: this process (coordinator, and the router unless
        # --connect), the recorder and the agents
        "swarm_cpu_per_event_s": swarm_cpu / len(walls) if walls and swarm_cpu is not None else None,
        # the virtual clock's rounds: how many, and the events granted in each (median, p90)
        "rounds": len(rounds),
        "batch_median": rounds[len(rounds) // 2] if rounds else None,
        "batch_p90": rounds[int(0.9 * len(rounds))] if rounds else None,
    }


def run_swarm(request: RunRequest, opts: RunOptions) -> Summary:
    """Launch and run ``request``'s swarm on its clock; the run summary (docs/design.md)."""
    from etswarm.bus.session import (
        RouterUnreachable,
        connect_bus,
        free_tcp_endpoint,
        open_session,
        zenoh_error_text,
    )
    from etswarm.bus.transport import ZenohBus

    topology, t_end, run_id = request.topology, request.t_end, check_run_id(request.run_id)
    for a in topology.agents:
        check_chunk("agent id", a)
    recording = opts.out / "recording.mcap"
    folder = secure_folder(opts, run_id, topology) if opts.secure else None
    log = opts.out / "logs" / "launcher.log"  # zenoh's own log, if RUST_LOG is set
    if opts.connect is not None:
        endpoint = opts.connect
        try:
            member = None if folder is None else read_member(folder / "coordinator.json5")
            bus = connect_bus(endpoint, 10.0, member, log)
        except RouterUnreachable as exc:
            raise ValueError(f"--connect: {exc}") from None
    else:
        endpoint = opts.listen or free_tcp_endpoint()
        router_doc = None if folder is None else read_router(run_router_file(folder))
        if router_doc is not None and kind_of(router_doc) == "tls" and endpoint.startswith("tcp/"):
            endpoint = "tls/" + endpoint[len("tcp/") :]  # every link of a TLS run is on tls/
        try:
            bus = ZenohBus(open_session("router", listen=[endpoint], credentials=router_doc, log=log))
        except Exception as exc:  # zenoh.ZError: a bad endpoint, or the port is taken
            raise ValueError(f"--listen {endpoint}: cannot listen ({zenoh_error_text(exc)})") from None
    connect_to = endpoint.replace("0.0.0.0", "127.0.0.1")
    security = "off" if folder is None else kind_of(read_member(folder / "coordinator.json5"))
    document = request.document if request.document is not None else {}
    run_document = make_run_document(
        run_id, document, topology, request.x0, t_end, request.faults, request.max_silence, request.clock,
        request.speed, security,
    )  # fmt: skip
    join_timeout = opts.join_timeout or (30.0 + 0.5 * topology.n)
    spec = dataclasses.replace(request, run_id=run_id, run_document=run_document)
    waits = Waits(join=join_timeout, step=opts.step_timeout)
    coordinator: RunCoordinator
    if request.clock == ClockKind.REALTIME:
        coordinator = RealtimeCoordinator(
            bus, spec, speed=request.speed, waits=waits, expect_recorder=True, progress=opts.progress
        )
    else:
        coordinator = VirtualCoordinator(
            bus, spec, max_events=request.max_events, waits=waits, expect_recorder=True,
            progress=opts.progress,
        )  # fmt: skip
    if opts.connect is not None:  # an embedded router is new: no other run can be on it
        try:
            check_run_id_free(bus, coordinator.keys)
        except ValueError:
            bus.close()
            raise
    try:
        opts.out.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        bus.close()
        raise ValueError(f"--out {opts.out}: cannot write ({exc.strerror or exc})") from None
    group = ProcessGroup(opts.out / "logs")
    spawn_seconds: float | None = None
    coordinator.describe_absence = lambda agent: group.stopped(f"agent-{agent}")
    pauses = Pauses(group, request.faults.pauses if request.faults is not None else ())
    try:
        coordinator.serve()
        if opts.live is not None:
            start_live(group, bus, coordinator.keys, connect_to, opts.live, join_timeout)
        if not opts.external:
            record = [sys.executable, "-m", "etswarm.recorder.process", "--run-id", run_id]
            record += ["--connect", connect_to, "--out", str(recording), "--timeout", f"{join_timeout:g}"]
            record += _member(folder, "recorder")
            group.start("recorder", record)
            shown = opts.phase_progress or (lambda _phase, _done, _total: None)
            spawn_started = time.monotonic()
            window = spawn_window()
            for k, a in enumerate(topology.agents, 1):
                wait_for_joins(coordinator, group, k - 1 - window, join_timeout)
                # etswarm.agents.process is the lean entry point: no YAML, schema or plotting imported.
                argv = [sys.executable, "-m", "etswarm.agents.process", "--run-id", run_id, "--id", a]
                argv += ["--connect", connect_to, "--timeout", f"{join_timeout:g}"]
                argv += _member(folder, f"agent-{a}")
                proc = group.start(f"agent-{a}", argv)
                coordinator.pids[a] = proc.pid
                shown("spawning", k, topology.n)
            spawn_seconds = time.monotonic() - spawn_started
            driver = coordinator.driver

            def watch() -> None:
                if coordinator.phase == Phase.JOIN:
                    shown("joining", coordinator.joined, topology.n)
                if isinstance(driver, RealtimeClock) and driver.t0 is not None and not pauses.started:
                    pauses.start(driver.t0, driver.speed)
                group.check_alive([f"agent-{a}" for a in coordinator.crashed])

            coordinator.watch = watch
            coordinator.cpu_probe = group.cpu_seconds
        outcome = coordinator.run()
        if not opts.external and not group.wait(15.0):
            raise RunFailed("processes did not exit after the stop: " + ", ".join(
                n for n, p in group.procs.items() if p.poll() is None))  # fmt: skip
    finally:

        def stop() -> None:  # idempotent: shielded may run it twice
            pauses.cancel()
            group.end()
            bus.close()

        shielded(stop, f"ending run {run_id}'s processes (process group {group.pgid})")
    links = links_of(topology, outcome)
    summary = build_summary(topology, request.clock, t_end, outcome.reports, links=links)
    report = outcome.recorder_report
    sums = outcome.summaries
    # the networked keys, after those of every clock, in the contract's order (docs/design.md)
    summary["recorded_broadcasts"] = None if report is None else report["recorded_broadcasts"]
    summary["processes"] = {a: sums[a].pid for a in topology.agents}
    summary["control_messages"] = outcome.grants + outcome.plans + outcome.control
    summary["recording"] = None if opts.external else str(recording)  # ours, never off the wire
    summary["security"] = security
    summary["run_id"] = run_id
    summary["verification"] = {
        "ok": None if report is None else report["ok"],
        "rejected": None if report is None else report.get("rejected"),
        "disagreement": None if report is None else report.get("disagreement"),
    }
    summary["rejected"] = {a: sums[a].rejected for a in topology.agents}
    summary["wall_seconds"] = outcome.wall_seconds
    summary["timing"] = timing_of(outcome, spawn_seconds)
    summary["max_rss_kb"] = {a: sums[a].max_rss_kb for a in topology.agents}
    summary["rss_anon_kb"] = {a: sums[a].rss_anon_kb for a in topology.agents}
    if request.clock == ClockKind.REALTIME:
        summary["speed"] = request.speed
        summary["psi_restarts"] = {a: s.psi_restarts for a, s in sums.items()}
        summary["lateness_ms"] = latency(outcome, "lateness")
        summary["delivery_delay_ms"] = latency(outcome, "delivery_delay")
    return summary


def latency(outcome: CoordinatorOutcome, field_name: str) -> Latency:
    """A real-time figure in ms over the run and per agent: ``lateness`` (wall fired - wall
    planned, per broadcast after t = 0) or ``delivery_delay`` (sim time applied - stamp, per
    applied copy)."""
    per = {a: [1e3 * v for v in getattr(s, field_name)] for a, s in outcome.summaries.items()}
    every = percentiles([v for vs in per.values() for v in vs])
    return {**every, "per_agent": {a: percentiles(vs) for a, vs in per.items()}}


LIVE_START_S = 30.0  # how long the live view may take to join before the run gives up on it


def start_live(group: ProcessGroup, bus: Bus, keys: RunKeys, connect: str, port: int, timeout: float) -> None:
    """Start the live view (:mod:`etswarm.recorder.live_server`) in the run's group and wait until it
    listens to the run (its token), so that it sees the run from its first broadcast."""
    argv = [sys.executable, "-m", "etswarm.recorder.live_server", "--run-id", keys.run_id]
    argv += ["--connect", connect, "--port", str(port), "--timeout", f"{timeout:g}"]
    proc = group.start("live", argv)
    deadline = time.monotonic() + LIVE_START_S
    while not bus.live_tokens(keys.alive("live", keys.run_id), 0.2):  # it listens once its token is up
        if proc.poll() is not None:
            raise RunFailed(f"the live view (pid {proc.pid}) exited with status {proc.returncode}: "
                            f"{group.last_line('live')}")  # fmt: skip
        if time.monotonic() > deadline:
            last = group.last_line("live")
            raise RunFailed(f"the live view did not join within {LIVE_START_S:g} s: {last}")
        time.sleep(0.05)
    where = group.last_line("live").rsplit(" on ", 1)[-1]  # "live view of run R on ws://HOST:PORT"
    print(f"live view on {where} (in Foxglove: Open connection, Foxglove WebSocket)", file=sys.stderr)
