"""The floor under etswarm's CPU: a run's very messages with no work in them (issue 17).

A virtual-clock event is a grant to the agent that fires, its broadcast to its neighbours, and a
plan from it and from each neighbour to the coordinator, the recorder taking a copy of every one.
This benchmark sends exactly those messages, of the real messages' sizes, on the keys and
through the zenoh settings of a run (`etswarm.bus.session`, `etswarm.bus.transport.ZenohBus`), between
the same processes (a launcher embedding the router and the coordinator, one client process per agent, a
recorder draining a FIFO every 5 ms), for the firings of the real run (``simulate`` of the same
topology and x0, in order). The handlers only publish: no decoding, no law, no checks, no
sequencer, no recording. What the swarm spends per event there is what zenoh, its binding and
the kernel cost for this pattern of messages, before any of etswarm's own work.

Each repeat runs the floor and the real ``etswarm run`` side by side (alternating), and prints
both: the swarm's CPU per event, by process kind, and an agent handler's CPU per message.

``--clock realtime`` (``bench/floor_realtime.py``): the real-time clock's messages (no grants,
no plans), each broadcast at the wall time of the exact run's trigger time at speed 1; printed
beside ``etswarm run --clock realtime``'s lateness p99 and the share of the two cores kept busy.

``python bench/floor.py [--topology random-50] [--t-end 2.0] [--repeats 3] [--clock realtime]``
"""

from __future__ import annotations

import argparse
import sys
import threading
import time
from pathlib import Path
from typing import Any

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from floor_realtime import realtime_main, rt_agent  # noqa: E402
from floor_swarm import (  # noqa: E402
    PREFIX,
    WAIT_S,
    FloorSwarm,
    agent,
    cpu_s,
    exact_run,
    median_of,
    real_run,
    recorder,
    side_by_side,
)

from etswarm.bus.wire import encode_grant  # noqa: E402


def floor_run(topology_name: str, t_end: float) -> dict[str, Any]:
    """One floor run: the swarm's CPU per event by process kind, the handlers' CPU per message."""
    agents, nbrs, broadcasts = exact_run(topology_name, t_end)
    index = {a: i for i, a in enumerate(agents)}
    order = [index[agent] for agent, seq, _ in broadcasts if seq > 1]  # the firings, in order
    swarm = FloorSwarm(agents, [["--agent", a, *nbrs[i]] for i, a in enumerate(agents)])
    bus = swarm.bus
    step = [0, 0]  # the event granted, the plans still due for it
    finished = threading.Event()
    lock = threading.Lock()
    clock_keys = [f"{PREFIX}/clock/{a}" for a in agents]

    def grant(k: int) -> None:
        i = order[k]
        step[0], step[1] = k, 1 + len(nbrs[i])
        bus.publish(clock_keys[i], encode_grant(k + 1, agents[i], "fire", 0.5, 0, None, time.time()))

    def on_plan(_key: str, _payload: bytes) -> None:
        with lock:
            step[1] -= 1
            if step[1] == 0:
                if step[0] + 1 == len(order):
                    finished.set()
                else:
                    grant(step[0] + 1)

    bus.subscribe(f"{PREFIX}/agent/*/plan", on_plan)
    try:
        pids = swarm.join()
        before = [cpu_s(p) for p in pids]
        t0 = time.perf_counter()
        with lock:
            grant(0)
        if not finished.wait(WAIT_S):
            raise RuntimeError(f"the floor stalled at event {step[0]} of {len(order)}")
        wall = time.perf_counter() - t0
        used = [cpu_s(p) - b for p, b in zip(pids, before, strict=True)]
        reports = swarm.finish()
    finally:
        swarm.close()
    events = len(order)
    handled = sum(reports[a][0] for a in agents)
    return {
        "events": events, "wall_per_event_ms": wall / events * 1e3,
        "cpu_per_event_ms": sum(used) / events * 1e3,
        "launcher_ms": used[0] / events * 1e3, "recorder_ms": used[1] / events * 1e3,
        "agents_ms": sum(used[2:]) / events * 1e3,
        "handler_us": sum(reports[a][1] for a in agents) / handled * 1e6,
        "recorded": reports["recorder"][0],
    }  # fmt: skip


def virtual_figures(topology_name: str, t_end: float) -> dict[str, Any]:
    """``etswarm run`` on the virtual clock: its timing figures."""
    timing = real_run(topology_name, t_end)["timing"]
    return {
        "events": timing["events"], "wall_per_event_ms": timing["per_event_mean_s"] * 1e3,
        "cpu_per_event_ms": timing["swarm_cpu_per_event_s"] * 1e3,
        "handler_us": timing["agent_handler_cpu_mean_s"] * 1e6,
    }  # fmt: skip


def main() -> None:
    parser = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    parser.add_argument(
        "--topology", default=None, help="default random-50 (virtual), random-200 (real time)"
    )
    parser.add_argument("--t-end", type=float, default=None, help="default 2.0 (virtual), 3.0 (real time)")
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--clock", choices=("virtual", "realtime"), default="virtual")
    parser.add_argument("--endpoint", help=argparse.SUPPRESS)
    parser.add_argument("--agent", nargs="+", help=argparse.SUPPRESS)
    parser.add_argument("--rt-agent", nargs="+", help=argparse.SUPPRESS)
    parser.add_argument("--recorder", action="store_true", help=argparse.SUPPRESS)
    args = parser.parse_args()
    if args.agent:
        agent(args.endpoint, args.agent[0], args.agent[1:])
    elif args.rt_agent:
        rt_agent(args.endpoint, args.rt_agent[1], args.rt_agent[2:], args.rt_agent[0])
    elif args.recorder:
        recorder(args.endpoint)
    elif args.clock == "realtime":
        realtime_main(args.topology or "random-200", args.t_end or 3.0, args.repeats)
    else:
        virtual_main(args.topology or "random-50", args.t_end or 2.0, args.repeats)


def _virtual_line(f: dict[str, Any], r: dict[str, Any]) -> str:
    return (
        f"  floor: {f['events']} events, {f['cpu_per_event_ms']:.2f} ms CPU per event (agents "
        f"{f['agents_ms']:.2f}, launcher {f['launcher_ms']:.2f}, recorder {f['recorder_ms']:.2f}), "
        f"handler {f['handler_us']:.0f} us, {f['wall_per_event_ms']:.2f} ms per event, "
        f"{f['recorded']} messages recorded; etswarm run: {r['events']} events, "
        f"{r['cpu_per_event_ms']:.2f} ms CPU per event, handler {r['handler_us']:.0f} us, "
        f"{r['wall_per_event_ms']:.2f} ms per event"
    )


def virtual_main(topology: str, t_end: float, repeats: int) -> None:
    floors, reals = side_by_side(
        lambda: floor_run(topology, t_end), lambda: virtual_figures(topology, t_end), repeats, _virtual_line
    )
    print(f"{topology} to t = {t_end:g} on the virtual clock, medians of {repeats} side by side:")
    for key, what, unit in (("cpu_per_event_ms", "swarm CPU per event", "ms"),
                            ("handler_us", "agent handler CPU per message", "us"),
                            ("wall_per_event_ms", "wall time per event", "ms")):  # fmt: skip
        f, r = median_of(floors, key), median_of(reals, key)
        print(
            f"  {what}: the messages alone {f:.2f} {unit}, etswarm {r:.2f} {unit} "
            f"(etswarm's own work {r - f:.2f} {unit}, {100 * (r - f) / r:.0f}%)"
        )
    print(
        "  the floor by process, per event: "
        + ", ".join(f"{k} {median_of(floors, k + '_ms'):.2f} ms" for k in ("agents", "launcher", "recorder"))
    )


if __name__ == "__main__":
    main()
