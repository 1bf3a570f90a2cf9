"""What bench/floor.py and bench/floor_realtime.py share: the floor swarm (a launcher embedding the
router, one client process per agent running ``bench/floor.py --agent``, a recorder draining a FIFO),
the exact run whose messages it sends, the real ``etswarm run`` beside it, and the side-by-side loop."""

from __future__ import annotations

import argparse
import contextlib
import json
import os
import signal
import statistics
import subprocess
import sys
import threading
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

import msgpack  # noqa: E402

from etswarm.bus.session import free_tcp_endpoint, open_session  # noqa: E402
from etswarm.bus.transport import ZenohBus  # noqa: E402
from etswarm.bus.wire import encode_plan, encode_state  # noqa: E402

ENTRY = Path(__file__).resolve().with_name("floor.py")  # the processes' entry point

PREFIX = "etswarm/floor"
WAIT_S = 120.0  # every wait is bounded
# payloads of the real messages' sizes (a 3-vector state, a plan naming its cause and next event)
STATE = encode_state(7, 0.123456789, [0.1234567, -1.2345678, 2.3456789], 1.7e9)
PLAN = encode_plan("state", "a12", 7, 0.2345678, "fire", None, 0, 1.7e9)


def cpu_s(pid: int) -> float:
    """User + system CPU seconds of process ``pid`` so far, every thread (/proc/PID/stat)."""
    with open(f"/proc/{pid}/stat") as f:
        fields = f.read().rsplit(")", 1)[1].split()
    return (int(fields[11]) + int(fields[12])) / os.sysconf("SC_CLK_TCK")


def agent(endpoint: str, me: str, neighbours: list[str]) -> None:
    """Answer a grant with a broadcast and a plan, a neighbour's broadcast with a plan."""
    bus = ZenohBus(open_session("client", connect=[endpoint]))
    lock = threading.Lock()
    handled = [0, 0.0]  # messages, thread CPU seconds (as agent_handler_cpu_mean_s is taken)
    state_key, plan_key = f"{PREFIX}/agent/{me}/state", f"{PREFIX}/agent/{me}/plan"
    quit_ = threading.Event()

    def on_grant(_key: str, _payload: bytes) -> None:
        t0 = time.thread_time()
        with lock:
            bus.publish(state_key, STATE)
            bus.publish(plan_key, PLAN)
            handled[0] += 1
            handled[1] += time.thread_time() - t0

    def on_state(_key: str, _payload: bytes) -> None:
        t0 = time.thread_time()
        with lock:
            bus.publish(plan_key, PLAN)
            handled[0] += 1
            handled[1] += time.thread_time() - t0

    bus.subscribe(f"{PREFIX}/clock/{me}", on_grant)
    for j in neighbours:
        bus.subscribe(f"{PREFIX}/agent/{j}/state", on_state)
    bus.subscribe(f"{PREFIX}/quit", lambda k, p: quit_.set())
    bus.declare_token(f"{PREFIX}/alive/{me}")
    quit_.wait(WAIT_S * 5)
    with lock:
        bus.publish(f"{PREFIX}/report/{me}", msgpack.packb(handled))
    time.sleep(0.5)  # a session closed right after a put can lose it
    bus.close()


def recorder(endpoint: str) -> None:
    """Take every message of the run from a FIFO every 5 ms, as the recorder does; count them."""
    bus = ZenohBus(open_session("client", connect=[endpoint]))
    drain = bus.subscribe_drain(f"{PREFIX}/agent/**")
    drain_clock = bus.subscribe_drain(f"{PREFIX}/clock/**")
    quit_ = threading.Event()
    bus.subscribe(f"{PREFIX}/quit", lambda k, p: quit_.set())
    bus.declare_token(f"{PREFIX}/alive/recorder")
    count = 0
    deadline = time.monotonic() + WAIT_S * 5
    while not quit_.is_set() and time.monotonic() < deadline:
        count += len(drain()) + len(drain_clock())
        time.sleep(0.005)
    count += len(drain()) + len(drain_clock())
    bus.publish(f"{PREFIX}/report/recorder", msgpack.packb([count, 0.0]))
    time.sleep(0.5)
    bus.close()


Sent = tuple[str, int, float]  # a broadcast of the exact run: agent, seq, t


def exact_run(topology_name: str, t_end: float) -> tuple[list[str], list[list[str]], list[Sent]]:
    """The agents, their neighbours and the exact run's broadcasts in order, each (agent, seq, t)
    (``simulate``, x0 seed 0): the run both floors replay."""
    from etswarm.coordinator.simulate import simulate
    from etswarm.topology import load_topology
    from etswarm.topology.initial import initial_states

    topo = load_topology(topology_name, {"horizon": t_end})
    result = simulate(topo, initial_states(topo, 0))
    nbrs = [[topo.agents[j] for j, _ in topo.neighbours(i)] for i in range(topo.n)]
    return list(topo.agents), nbrs, [(b.agent, b.seq, b.t) for b in result.broadcasts]


class FloorSwarm:
    """The launcher's side of a floor run: the router, the children in one process group of their
    own (ended by its id), their liveliness tokens and their reports."""

    def __init__(self, agents: list[str], agent_args: list[list[str]]) -> None:
        self.endpoint = free_tcp_endpoint()
        self.bus = ZenohBus(open_session("router", listen=[self.endpoint]))
        self.want = len(agents) + 1
        self.alive: set[str] = set()
        self.reports: dict[str, Any] = {}
        self._joined, self._reported = threading.Event(), threading.Event()
        self.bus.watch_tokens(f"{PREFIX}/alive/*", self._on_token)
        self.bus.subscribe(f"{PREFIX}/report/*", self._on_report)
        me = [sys.executable, str(ENTRY), "--endpoint", self.endpoint]
        self.procs = [subprocess.Popen([*me, "--recorder"], process_group=0)]
        self.pgid = self.procs[0].pid
        self.procs += [subprocess.Popen([*me, *args], process_group=self.pgid) for args in agent_args]

    def _on_token(self, key: str, up: bool) -> None:
        if up:
            self.alive.add(key)
            if len(self.alive) == self.want:
                self._joined.set()

    def _on_report(self, key: str, payload: bytes) -> None:
        self.reports[key.rsplit("/", 1)[1]] = msgpack.unpackb(payload)
        if len(self.reports) == self.want:
            self._reported.set()

    def join(self) -> list[int]:
        """Wait for every child's token, then a second for the routes to settle; the pids to
        measure (the launcher's first, the recorder's second)."""
        if not self._joined.wait(WAIT_S):
            raise RuntimeError(
                f"only {len(self.alive)} of {self.want} floor processes joined in {WAIT_S:g} s"
            )
        time.sleep(1.0)
        return [os.getpid()] + [p.pid for p in self.procs]

    def finish(self, agents_report_first: bool = False) -> dict[str, Any]:
        """Tell the children to quit (the real-time agents report on their own first) and take
        their reports."""
        deadline = time.monotonic() + 30
        while agents_report_first and len(self.reports) < self.want - 1 and time.monotonic() < deadline:
            time.sleep(0.05)
        self.bus.publish(f"{PREFIX}/quit", b"")
        if not self._reported.wait(30):
            raise RuntimeError(f"only {len(self.reports)} of {self.want} floor processes reported")
        for p in self.procs:
            p.wait(30)
        return self.reports

    def close(self) -> None:
        if any(p.poll() is None for p in self.procs):
            with contextlib.suppress(ProcessLookupError):
                os.killpg(self.pgid, signal.SIGKILL)
        for p in self.procs:
            p.wait(30)
        self.bus.close()


def real_run(topology_name: str, t_end: float, *extra: str) -> dict[str, Any]:
    """``etswarm run`` of ``topology_name``, x0 seed 0, with ``extra`` options: its summary, with
    ``start_t0``, the wall time t0 its start message carried (0 on the virtual clock)."""
    import tempfile

    with tempfile.TemporaryDirectory() as tmp:
        argv = [sys.executable, "-m", "etswarm.cli.main", "run", topology_name, "--x0-seed", "0",
                "--t-end", str(t_end), "--out", f"{tmp}/o", "--listen", free_tcp_endpoint(),
                "--json", *extra]  # fmt: skip
        out = subprocess.run(argv, cwd=ROOT, capture_output=True, text=True, timeout=1800)
        if out.returncode != 0:
            raise RuntimeError(f"etswarm run {topology_name} failed: {out.stderr.strip()[-500:]}")
        summary: dict[str, Any] = json.loads(out.stdout)
        summary["start_t0"] = _start_t0(Path(tmp) / "o" / "recording.mcap")
    return summary


def _start_t0(recording: Path) -> float:
    """The wall time t0 of a recorded run's start message (0 on the virtual clock, which has none)."""
    from mcap.reader import make_reader

    from etswarm.recorder.topics import CONTROL

    with recording.open("rb") as f:
        for _, _, message in make_reader(f).iter_messages(topics=[CONTROL]):
            data = json.loads(message.data)
            if data.get("kind") == "start":
                return float(data.get("t0") or 0.0)
    raise RuntimeError(f"{recording}: no start message")


def median_of(runs: list[dict[str, Any]], key: str) -> float:
    return statistics.median(r[key] for r in runs)


def side_by_side(
    floor: Callable[[], dict[str, Any]], real: Callable[[], dict[str, Any]], repeats: int,
    line: Callable[[dict[str, Any], dict[str, Any]], str],
) -> tuple[list[dict[str, Any]], list[dict[str, Any]]]:  # fmt: skip
    """``repeats`` floor runs and real runs, alternating so that drift falls on both; each
    pair printed by ``line``."""
    floors, reals = [], []
    for _ in range(repeats):
        floors.append(floor())
        reals.append(real())
        print(line(floors[-1], reals[-1]), flush=True)
    return floors, reals


if __name__ == "__main__":  # a module the benchmarks import, not a benchmark: --help says so
    epilog = "imported by the bench/ scripts: runs nothing"
    argparse.ArgumentParser(description=__doc__, epilog=epilog).parse_args()
