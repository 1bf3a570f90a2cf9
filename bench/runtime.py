"""Benchmark of the networked swarm on the virtual clock (prints its figures).

1. A raw zenoh ping-pong between two processes: the one-way latency floor (bench/pingpong.py).
2. `etswarm run` (router, recorder, one process per agent) on paper-g1 and on a 50-agent
   network: wall time per broadcast event, and its ratio to 3 one-way latencies (grant,
   broadcast, plan: the critical path of a step). Target: at most 3.
3. Where the time goes: CPU time of the whole swarm (all its processes) per event while it
   steps, and the floor that puts under the wall time per event on this machine's cores.
4. Peak RSS per agent process (target: at most 60 MB).
5. A 100-agent run that completes and matches `simulate` bit for bit.

`python bench/runtime.py [--quick]`
"""

from __future__ import annotations

import argparse
import os
import sys
import tempfile
from pathlib import Path
from typing import Any

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
sys.path.insert(0, str(ROOT / "bench"))

from pingpong import ping  # noqa: E402

from etswarm.bus.session import free_tcp_endpoint  # noqa: E402
from tests.helpers import exact_trigger_times  # noqa: E402
from tests.procs import run_json  # noqa: E402


def run(name: str, out: Path, *extra: str) -> dict[str, Any]:
    argv = ["run", name, "--x0-seed", "0", "--out", str(out), "--listen", free_tcp_endpoint(), *extra]
    return run_json(argv, timeout=1800, cwd=ROOT)


def matches_simulate(name: str, summary: dict[str, Any], t_end: float | None = None) -> bool:
    return summary["trigger_times"] == exact_trigger_times(name, t_end or None)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--quick", action="store_true", help="skip the 50- and 100-agent runs")
    args = parser.parse_args()
    pp = ping(300)
    one_way = pp["one_way_s"]
    rtt = pp["rtt_median_s"]
    print(f"zenoh ping-pong: round trip {rtt * 1e6:.0f} us median, one way {one_way * 1e6:.0f} us")
    cases = [("paper-g1", ())] if args.quick else [("paper-g1", ()), ("random-50", ("--t-end", "2.0"))]
    with tempfile.TemporaryDirectory() as tmp:
        for name, extra in cases:
            s = run(name, Path(tmp) / name, *extra)
            tm = s["timing"]
            mean, median = tm["per_event_mean_s"], tm["per_event_median_s"]
            rss = max(s["max_rss_kb"].values()) / 1024
            anon = max(s["rss_anon_kb"].values()) / 1024
            same = matches_simulate(name, s, float(extra[1]) if extra else None)
            print(
                f"{name} (n = {len(s['agents'])}): {tm['events']} events in {tm['steps_s']:.2f} s "
                f"(join {tm['join_s']:.1f} s): {mean * 1e3:.2f} ms/event mean, {median * 1e3:.2f} ms median; "
                f"ratio to 3 one-way latencies {mean / (3 * one_way):.2f} mean, "
                f"{median / (3 * one_way):.2f} median "
                f"(target <= 3); peak RSS per agent {rss:.1f} MiB ({anon:.1f} MiB its own, the rest shared "
                f"library pages); recorded {s['recorded_broadcasts']} = "
                f"{s['total_broadcasts']} sent; identical to simulate: {same}; "
                f"agent handler CPU {tm['agent_handler_cpu_mean_s'] * 1e6:.0f} us per message"
            )
            cpu = tm["swarm_cpu_per_event_s"]
            cores = len(os.sched_getaffinity(0))
            print(
                f"{name}: CPU of the whole swarm while stepping {cpu * 1e3:.2f} ms per event; on "
                f"{cores} cores the wall time per event cannot go below {cpu / cores * 1e3:.2f} ms "
                f"= {cpu / cores / (3 * one_way):.2f} x 3 one-way latencies"
            )
        if not args.quick:
            s = run("random-100", Path(tmp) / "r100", "--t-end", "0.2")
            same = matches_simulate("random-100", s, 0.2)
            tm = s["timing"]
            print(
                f"random-100 (n = 100, t_end 0.2): completed, {s['total_broadcasts']} broadcasts, "
                f"{tm['steps_s']:.1f} s stepping after {tm['join_s']:.1f} s joining, "
                f"{tm['per_event_mean_s'] * 1e3:.2f} ms/event; verified {s['verification']['ok']}; "
                f"identical to simulate: {same}; "
                f"peak RSS per agent {max(s['max_rss_kb'].values()) / 1024:.1f} MiB"
            )


if __name__ == "__main__":
    main()
