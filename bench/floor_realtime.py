"""The real-time half of ``bench/floor.py`` (``--clock realtime``): the messages alone in real time.

Each agent process publishes its broadcasts at the wall times of the exact run's trigger times
at speed 1 (``simulate`` of the same topology and x0), a receiver does nothing with a copy and
the recorder drains its FIFO, through the run's zenoh settings. Printed beside ``etswarm run
--clock realtime``'s own figures: lateness p99 (wall time published minus wall time planned,
after t = 0) and the machine's busy share over the steps (/proc/stat).
"""

from __future__ import annotations

import argparse
import json
import tempfile
import threading
import time
from pathlib import Path
from typing import Any

import msgpack
from floor_swarm import PREFIX, STATE, WAIT_S, FloorSwarm, exact_run, median_of, real_run, side_by_side

from etswarm.bus.clock import Wake
from etswarm.bus.session import open_session
from etswarm.bus.transport import ZenohBus


class BusySampler:
    """The machine's busy share of all its cores (/proc/stat), sampled every 0.1 s in a thread."""

    def __init__(self) -> None:
        self.samples: list[tuple[float, int, int]] = []  # (wall time, busy ticks, all ticks)
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._sample, daemon=True)
        self._thread.start()

    def _sample(self) -> None:
        while not self._stop.wait(0.1):
            with open("/proc/stat") as f:
                ticks = [int(v) for v in f.readline().split()[1:]]
            idle = ticks[3] + ticks[4]  # idle, iowait
            self.samples.append((time.time(), sum(ticks) - idle, sum(ticks)))

    def share(self, start: float, end: float) -> float:
        """The busy share between wall times ``start`` and ``end`` (the samples inside)."""
        self._stop.set()
        self._thread.join(5)
        inside = [s for s in self.samples if start <= s[0] <= end]
        if len(inside) < 2:
            raise RuntimeError("too short a window to sample the machine's busy share")
        return (inside[-1][1] - inside[0][1]) / (inside[-1][2] - inside[0][2])


def rt_agent(endpoint: str, me: str, neighbours: list[str], times_file: str) -> None:
    """Publish a broadcast at each of this agent's trigger times (speed 1); ignore every copy."""
    from etswarm.agents.realtime import lower_timer_slack

    lower_timer_slack()  # as a real-time agent does
    times = json.loads(Path(times_file).read_text())[me]
    bus = ZenohBus(open_session("client", connect=[endpoint]))
    for j in neighbours:
        bus.subscribe(f"{PREFIX}/agent/{j}/state", lambda k, p: None)
    got = threading.Event()
    t0: list[float] = []
    bus.subscribe(f"{PREFIX}/start", lambda k, p: (t0.append(msgpack.unpackb(p)), got.set()))
    bus.declare_token(f"{PREFIX}/alive/{me}")
    late: list[float] = []
    if got.wait(WAIT_S):
        state_key, never = f"{PREFIX}/agent/{me}/state", Wake()  # the driver's own wait
        for t in times:
            planned = t0[0] + t
            never.wait(max(0.0, planned - time.time()))  # a bounded wait, as the driver's
            bus.publish(state_key, STATE)
            late.append(time.time() - planned)
    bus.publish(f"{PREFIX}/report/{me}", msgpack.packb([len(late), late]))
    time.sleep(0.5)  # a session closed right after a put can lose it
    bus.close()


def rt_floor_run(topology_name: str, t_end: float) -> dict[str, Any]:
    """One real-time floor run: broadcasts, lateness p99 and the machine's busy share."""
    agents, nbrs, broadcasts = exact_run(topology_name, t_end)
    times: dict[str, list[float]] = {a: [] for a in agents}
    for agent, _, t in broadcasts:
        times[agent].append(t)
    with tempfile.TemporaryDirectory() as tmp:
        times_file = f"{tmp}/times.json"
        Path(times_file).write_text(json.dumps(times))
        swarm = FloorSwarm(agents, [["--rt-agent", times_file, a, *nbrs[i]] for i, a in enumerate(agents)])
        try:
            swarm.join()
            t0 = time.time() + 0.5 + 0.01 * len(agents)  # the coordinator's start lead
            swarm.bus.publish(f"{PREFIX}/start", msgpack.packb(t0))
            sampler = BusySampler()
            time.sleep(max(0.0, t0 + t_end - time.time()))
            busy = sampler.share(t0 + 0.2, t0 + t_end - 0.2)
            reports = swarm.finish(agents_report_first=True)
        finally:
            swarm.close()
    late = sorted(x for a in agents for x in reports[a][1][1:])  # after t = 0, as lateness_ms
    return {
        "broadcasts": sum(reports[a][0] for a in agents),
        "busy": busy,
        "late_p99_ms": late[int(0.99 * (len(late) - 1))] * 1e3,
        "recorded": reports["recorder"][0],
    }


def realtime_figures(topology_name: str, t_end: float) -> dict[str, Any]:
    """``etswarm run --clock realtime``: lateness p99, broadcasts, the busy share over its steps."""
    sampler = BusySampler()
    summary = real_run(topology_name, t_end, "--clock", "realtime")
    t0 = summary["start_t0"]
    return {
        "late_p99_ms": summary["lateness_ms"]["p99"],
        "broadcasts": summary["recorded_broadcasts"],
        "busy": sampler.share(t0 + 0.2, t0 + t_end - 0.2),
    }


def _realtime_line(f: dict[str, Any], r: dict[str, Any]) -> str:
    return (
        f"  floor: {f['broadcasts']} broadcasts, lateness p99 {f['late_p99_ms']:.2f} ms, "
        f"{100 * f['busy']:.0f}% of the cores busy, {f['recorded']} messages recorded; "
        f"etswarm run: {r['broadcasts']} broadcasts, lateness p99 {r['late_p99_ms']:.2f} ms, "
        f"{100 * r['busy']:.0f}% of the cores busy"
    )


def realtime_main(topology: str, t_end: float, repeats: int) -> None:
    floors, reals = side_by_side(
        lambda: rt_floor_run(topology, t_end),
        lambda: realtime_figures(topology, t_end),
        repeats,
        _realtime_line,
    )
    print(f"{topology} to t = {t_end:g} in real time at speed 1, medians of {repeats} side by side:")
    print(
        f"  lateness p99: the messages alone {median_of(floors, 'late_p99_ms'):.2f} ms, "
        f"etswarm {median_of(reals, 'late_p99_ms'):.2f} ms"
    )
    print(
        f"  the cores kept busy: the messages alone {100 * median_of(floors, 'busy'):.0f}%, "
        f"etswarm {100 * median_of(reals, 'busy'):.0f}%"
    )


if __name__ == "__main__":  # a module the benchmarks import, not a benchmark: --help says so
    epilog = "imported by the bench/ scripts: runs nothing"
    argparse.ArgumentParser(description=__doc__, epilog=epilog).parse_args()
