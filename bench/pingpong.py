"""Raw zenoh ping-pong between two processes: the one-way latency floor for etswarm's hops.

The pinger embeds a router (as `etswarm run` does); the ponger is a client connected to it
(as every agent is). Sporadic messages, one in flight at a time, like a virtual-clock step.
`python bench/pingpong.py [--count N]` prints the round trip and one-way latency.
"""

from __future__ import annotations

import argparse
import os
import statistics
import subprocess
import sys
import threading
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from etswarm.bus.session import free_tcp_endpoint, open_session
from etswarm.bus.transport import ZenohBus


def pong(endpoint: str) -> None:
    bus = ZenohBus(open_session("client", connect=[endpoint]))
    done = threading.Event()

    def on_ping(_key: str, payload: bytes) -> None:
        if payload == b"quit":
            done.set()
        else:
            bus.publish("bench/pong", payload)

    bus.subscribe("bench/ping", on_ping)
    bus.declare_token("bench/alive/pong")
    done.wait(120)
    bus.close()


def ping(count: int) -> dict[str, float]:
    """Round trips through a client -> embedded router hop, measured in this process."""
    endpoint = free_tcp_endpoint()
    bus = ZenohBus(open_session("router", listen=[endpoint]))
    alive = threading.Event()
    bus.watch_tokens("bench/alive/pong", lambda k, a: alive.set() if a else None)
    proc = subprocess.Popen([sys.executable, __file__, "--pong", endpoint])
    got = threading.Event()
    bus.subscribe("bench/pong", lambda k, p: got.set())
    try:
        if not alive.wait(60):
            raise RuntimeError("ponger did not join")
        time.sleep(0.3)
        rtts = []
        cpu_before = (_cpu_s(os.getpid()), _cpu_s(proc.pid))
        for k in range(count + 50):
            got.clear()
            t0 = time.perf_counter()
            bus.publish("bench/ping", k.to_bytes(4, "little") + bytes(60))
            if not got.wait(5):
                raise RuntimeError("lost a pong")
            if k >= 50:  # warm-up
                rtts.append(time.perf_counter() - t0)
            time.sleep(0.002)  # sporadic, as virtual-clock steps are
        cpu_after = (_cpu_s(os.getpid()), _cpu_s(proc.pid))
        bus.publish("bench/ping", b"quit")
        proc.wait(30)
    finally:
        if proc.poll() is None:
            proc.kill()
        bus.close()
    median = statistics.median(rtts)
    trips = count + 50
    return {
        "rtt_median_s": median, "rtt_p90_s": sorted(rtts)[int(0.9 * len(rtts))], "one_way_s": median / 2,
        # CPU of a round trip (two messages), all threads: the pinger with its router, the ponger
        "pinger_cpu_per_rt_s": (cpu_after[0] - cpu_before[0]) / trips,
        "ponger_cpu_per_rt_s": (cpu_after[1] - cpu_before[1]) / trips,
    }  # fmt: skip


def _cpu_s(pid: int) -> float:
    """User + system CPU seconds of process ``pid`` so far, every thread (/proc/PID/stat)."""
    with open(f"/proc/{pid}/stat") as f:
        fields = f.read().rsplit(")", 1)[1].split()
    return (int(fields[11]) + int(fields[12])) / os.sysconf("SC_CLK_TCK")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--count", type=int, default=500)
    parser.add_argument("--pong", metavar="ENDPOINT", help=argparse.SUPPRESS)
    args = parser.parse_args()
    if args.pong:
        pong(args.pong)
        return
    r = ping(args.count)
    print(
        f"zenoh ping-pong (client <-> embedded router, {args.count} sporadic 64-byte messages): "
        f"round trip median {r['rtt_median_s'] * 1e6:.0f} us, p90 {r['rtt_p90_s'] * 1e6:.0f} us, "
        f"one way {r['one_way_s'] * 1e6:.0f} us; CPU per round trip (two messages): pinger and its router "
        f"{r['pinger_cpu_per_rt_s'] * 1e6:.0f} us, ponger {r['ponger_cpu_per_rt_s'] * 1e6:.0f} us"
    )


if __name__ == "__main__":
    main()
