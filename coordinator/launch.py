"""`etswarm run`: an embedded router, the recorder and one OS process per agent, on the
virtual or the real-time clock. The process shell around the run's coordinator
(:mod:`coordinator.virtual`, :mod:`coordinator.realtime`).

Every process it starts is in one process group of its own (the first child leads it) and is
ended by that group's id on any exit path: success, failure, Ctrl-C or SIGTERM.
"""

from __future__ import annotations

import contextlib
import os
import signal
import subprocess
import sys
import threading
import time
import uuid
from collections.abc import Callable, Collection
from dataclasses import dataclass, field
from pathlib import Path
from typing import IO

from bus.clock import ClockKind
from bus.data import JSONObject
from bus.keys import check_chunk
from bus.session import kind_of
from coordinator.lifecycle import LEASE_S, RunCoordinator
from coordinator.realtime import RealtimeClock, RealtimeCoordinator
from coordinator.sequencer import MAX_EVENTS
from coordinator.simulate import link_rows
from coordinator.spec import CoordinatorOutcome, RunFailed, RunSpec, Waits, plan_document
from coordinator.summary import LinkRow, Summary, build_summary, percentiles
from coordinator.virtual import VirtualCoordinator
from faults.plan import FaultPlan
from security.credentials import ROUTER_FILE, read_member, read_router
from topology.model import Document, FloatArray, Topology


@dataclass
class ProcessGroup:
    """Child processes sharing one process group, ended together by its id."""

    logs: Path
    procs: dict[str, subprocess.Popen[bytes]] = field(default_factory=dict)
    pgid: int | None = None
    _files: list[IO[bytes]] = field(default_factory=list)

    def start(self, name: str, argv: list[str]) -> subprocess.Popen[bytes]:
        self.logs.mkdir(parents=True, exist_ok=True)
        log = (self.logs / f"{name}.log").open("wb")
        self._files.append(log)
        # The first child leads a new group in our session (a child in another session could
        # not join it); a terminal's Ctrl-C reaches only the foreground group, we end this one.
        group = 0 if self.pgid is None else self.pgid
        proc = subprocess.Popen(argv, stdin=subprocess.DEVNULL, stdout=log, stderr=log, process_group=group)
        if self.pgid is None:
            self.pgid = proc.pid
        self.procs[name] = proc
        return proc

    def cpu_seconds(self) -> float:
        """CPU time (user + system) used so far by this process and every child still running."""
        ticks = os.sysconf("SC_CLK_TCK")
        total = sum(os.times()[:2])
        for proc in self.procs.values():
            try:
                with open(f"/proc/{proc.pid}/stat") as f:
                    fields = f.read().rsplit(")", 1)[1].split()
            except OSError:
                continue  # already gone: not part of the swarm's steps any more
            total += (int(fields[11]) + int(fields[12])) / ticks  # utime, stime
        return total

    def check_alive(self, expected_gone: Collection[str] = ()) -> None:
        """RunFailed if a child exited early with an error (with the last line of its log);
        the children named in ``expected_gone`` (crashed by the fault plan) may be gone."""
        for name, proc in self.procs.items():
            code = proc.poll()
            if code not in (None, 0) and name not in expected_gone:
                raise RunFailed(f"{name} (pid {proc.pid}) exited with status {code}: {self.last_line(name)}")

    def stopped(self, name: str) -> str | None:
        """Why a live child is silent, if /proc says: stopped by a signal, or a zombie."""
        proc = self.procs.get(name)
        if proc is None or proc.poll() is not None:
            return None
        try:
            with open(f"/proc/{proc.pid}/stat") as f:
                state = f.read().rsplit(")", 1)[1].split()[0]
        except OSError:
            return None
        if state in ("T", "t"):
            return (
                f"its process is stopped (state {state}, e.g. SIGSTOP) and was silent for the zenoh "
                f"lease of {LEASE_S:g} s"
            )
        return None

    def last_line(self, name: str) -> str:
        try:
            lines = (self.logs / f"{name}.log").read_text(errors="replace").strip().splitlines()
        except OSError:
            return "(no log)"
        return lines[-1] if lines else "(empty log)"

    def wait(self, timeout: float) -> bool:
        deadline = time.monotonic() + timeout
        for proc in self.procs.values():
            try:
                proc.wait(timeout=max(deadline - time.monotonic(), 0.01))
            except subprocess.TimeoutExpired:
                return False
        return True

    def end(self) -> int:
        """SIGTERM the group, then SIGKILL what is left; the number of processes that needed it."""
        running = [p for p in self.procs.values() if p.poll() is None]
        if self.pgid is not None:
            for sig, grace in ((signal.SIGTERM, 3.0), (signal.SIGKILL, 3.0)):
                try:
                    os.killpg(self.pgid, sig)
                except ProcessLookupError:
                    break
                if self.wait(grace):
                    break
        for proc in self.procs.values():
            if proc.poll() is None:
                proc.kill()
                proc.wait()
        for f in self._files:
            f.close()
        return len(running)


def _member(folder: Path | None, member: str) -> list[str]:
    """The credentials argument of a member's process: a file's path, never a password."""
    return [] if folder is None else ["--credentials", str(folder / f"{member}.json5")]


def neighbour_ids(topology: Topology) -> dict[str, list[str]]:
    """Each agent's neighbours, by id."""
    return {a: [topology.agents[j] for j, _ in topology.neighbours(i)] for i, a in enumerate(topology.agents)}


def secure_folder(opts: RunOptions, run_id: str, topology: Topology) -> Path:
    """The run's credentials: the given folder (checked) or a new one in OUT/credentials."""
    from security.credentials import CredentialsError, check_folder, write_credentials

    try:
        if opts.credentials is not None and opts.external and opts.connect is not None:
            read_member(opts.credentials / "coordinator.json5")  # the others bring their own files
            return opts.credentials
        if opts.credentials is not None:
            check_folder(opts.credentials, run_id, topology.agents)
            return opts.credentials
        return write_credentials(opts.out / "credentials", run_id, neighbour_ids(topology), opts.tls)
    except CredentialsError as exc:
        raise ValueError(str(exc)) from None


@dataclass
class RunOptions:
    out: Path
    run_id: str | None = None
    connect: str | None = None
    listen: str | None = None
    external: bool = False
    join_timeout: float | None = None
    step_timeout: float = 20.0
    progress: Callable[[float, int], None] | None = None
    faults: FaultPlan | None = None
    max_silence: float | None = None
    clock: ClockKind = ClockKind.VIRTUAL
    speed: float = 1.0
    max_events: int | None = None
    secure: bool = False
    credentials: Path | None = None  # a folder made by `etswarm credentials` (else OUT/credentials)
    tls: bool = False


class Pauses:
    """The plan's pauses on the real-time clock: SIGSTOP at ``at``, SIGCONT ``duration`` later
    (sim seconds), sent by the launcher, which owns the processes, on its own thread."""

    def __init__(self, group: ProcessGroup, pauses: tuple[tuple[str, float, float], ...]) -> None:
        self.group = group
        self.pauses = pauses
        self.started = False
        self._cancel = threading.Event()

    def start(self, t0: float, speed: float) -> None:
        self.started = True
        for agent, at, duration in self.pauses:
            proc = self.group.procs[f"agent-{agent}"]
            threading.Thread(
                target=self._pause, args=(proc, t0 + at / speed, duration / speed), daemon=True
            ).start()

    def _pause(self, proc: subprocess.Popen[bytes], at_wall: float, for_s: float) -> None:
        if self._cancel.wait(max(0.0, at_wall - time.time())):
            return
        with contextlib.suppress(ProcessLookupError):
            proc.send_signal(signal.SIGSTOP)
            self._cancel.wait(for_s)
            proc.send_signal(signal.SIGCONT)  # also when the run ends early: never leave it stopped

    def cancel(self) -> None:
        self._cancel.set()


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
) -> JSONObject:  # fmt: skip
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
    }


def timing_of(outcome: CoordinatorOutcome) -> dict[str, float | None]:
    """Wall-clock figures of a run: joining, stepping, and per broadcast event (grant)."""
    walls = sorted(outcome.step_walls)
    handled = sum(s.handled for s in outcome.summaries.values())
    cpu = sum(s.handler_cpu_s for s in outcome.summaries.values())
    swarm_cpu = outcome.steps_cpu_seconds
    return {
        "join_s": outcome.join_seconds,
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
    }


def run_swarm(
    topology: Topology, x0: FloatArray, t_end: float, document: Document, opts: RunOptions
) -> Summary:
    """Launch and run one swarm on its clock; the run summary (docs/design.md)."""
    from bus.session import RouterUnreachable, connect_bus, free_tcp_endpoint, open_session, zenoh_error_text
    from bus.transport import ZenohBus

    run_id = opts.run_id or uuid.uuid4().hex[:8]
    check_chunk("run id", run_id)
    for a in topology.agents:
        check_chunk("agent id", a)
    recording = opts.out / "recording.mcap"
    folder = secure_folder(opts, run_id, topology) if opts.secure else None
    if opts.connect is not None:
        endpoint = opts.connect
        try:
            member = None if folder is None else read_member(folder / "coordinator.json5")
            bus = connect_bus(endpoint, 10.0, member)
        except RouterUnreachable as exc:
            raise ValueError(f"--connect: {exc}") from None
    else:
        endpoint = opts.listen or free_tcp_endpoint()
        router_doc = None if folder is None else read_router(folder / ROUTER_FILE)
        if router_doc is not None and kind_of(router_doc) == "tls" and endpoint.startswith("tcp/"):
            endpoint = "tls/" + endpoint[len("tcp/") :]  # every link of a TLS run is on tls/
        try:
            bus = ZenohBus(open_session("router", listen=[endpoint], credentials=router_doc))
        except Exception as exc:  # zenoh.ZError: a bad endpoint, or the port is taken
            raise ValueError(f"--listen {endpoint}: cannot listen ({zenoh_error_text(exc)})") from None
    connect_to = endpoint.replace("0.0.0.0", "127.0.0.1")
    security = "off" if folder is None else kind_of(read_member(folder / "coordinator.json5"))
    run_document = make_run_document(
        run_id, document, topology, x0, t_end, opts.faults, opts.max_silence, opts.clock, opts.speed, security
    )
    join_timeout = opts.join_timeout or (30.0 + 0.5 * topology.n)
    spec = RunSpec(run_id, topology, x0, t_end, opts.faults, opts.max_silence, run_document)
    waits = Waits(join=join_timeout, step=opts.step_timeout)
    coordinator: RunCoordinator
    if opts.clock == ClockKind.REALTIME:
        coordinator = RealtimeCoordinator(
            bus, spec, speed=opts.speed, waits=waits, expect_recorder=True, progress=opts.progress
        )
    else:
        coordinator = VirtualCoordinator(
            bus, spec, max_events=opts.max_events or MAX_EVENTS, waits=waits, expect_recorder=True,
            progress=opts.progress,
        )  # fmt: skip
    if opts.connect is not None:  # an embedded router is new: no other run can be on it
        try:
            coordinator.check_run_id_free()
        except ValueError:
            bus.close()
            raise
    opts.out.mkdir(parents=True, exist_ok=True)
    group = ProcessGroup(opts.out / "logs")
    coordinator.describe_absence = lambda agent: group.stopped(f"agent-{agent}")
    pauses = Pauses(group, opts.faults.pauses if opts.faults is not None else ())
    try:
        coordinator.serve()
        if not opts.external:
            record = [sys.executable, "-m", "recorder.process", "--run-id", run_id, "--connect", connect_to]
            record += ["--out", str(recording), "--timeout", f"{join_timeout:g}"]
            record += _member(folder, "recorder")
            group.start("recorder", record)
            for a in topology.agents:
                # agents.process is the lean entry point: no YAML, schema or plotting imported.
                argv = [sys.executable, "-m", "agents.process", "--run-id", run_id, "--id", a]
                argv += ["--connect", connect_to, "--timeout", f"{join_timeout:g}"]
                argv += _member(folder, f"agent-{a}")
                proc = group.start(f"agent-{a}", argv)
                coordinator.pids[a] = proc.pid
            driver = coordinator.driver

            def watch() -> None:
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
        pauses.cancel()
        group.end()
        bus.close()
    report = outcome.recorder_report or {}
    return build_summary(
        topology,
        opts.clock,
        t_end,
        outcome.reports,
        links=links_of(topology, outcome),
        recorded_broadcasts=report.get("recorded_broadcasts"),
        processes={a: outcome.summaries[a].pid for a in topology.agents},
        control_messages=outcome.grants + outcome.plans + outcome.control,
        recording=str(recording),  # our own path: never one that came off the wire
        security=security,
        run_id=run_id,
        verification={"ok": report.get("ok"), "rejected": report.get("rejected")},
        rejected={a: outcome.summaries[a].rejected for a in topology.agents},
        wall_seconds=outcome.wall_seconds,
        timing=timing_of(outcome),
        max_rss_kb={a: outcome.summaries[a].max_rss_kb for a in topology.agents},
        rss_anon_kb={a: outcome.summaries[a].rss_anon_kb for a in topology.agents},
        **(realtime_figures(outcome, opts.speed) if opts.clock == "realtime" else {}),
    )


def realtime_figures(outcome: CoordinatorOutcome, speed: float) -> JSONObject:
    """lateness_ms (wall fired - wall planned, per broadcast after t = 0) and delivery_delay_ms
    (sim time applied - stamp, per applied copy): over the run and per agent."""
    restarts = {a: s.psi_restarts for a, s in outcome.summaries.items()}
    out: JSONObject = {"speed": speed, "psi_restarts": restarts}
    for key, field_name in (("lateness_ms", "lateness"), ("delivery_delay_ms", "delivery_delay")):
        per = {a: [1e3 * v for v in getattr(s, field_name)] for a, s in outcome.summaries.items()}
        out[key] = {
            **percentiles([v for vs in per.values() for v in vs]),
            "per_agent": {a: percentiles(vs) for a, vs in per.items()},
        }
    return out
