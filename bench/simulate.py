"""Benchmark of `simulate` (exact clock): events per second against network size, and the
fixed-step integrator needed for the same event-time accuracy. Prints its figures; run with
`make bench` or `.venv/bin/python bench/simulate.py [--quick]`.
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from etswarm.bus.native import status
from etswarm.coordinator.simulate import simulate
from etswarm.topology import load_topology
from etswarm.topology.initial import initial_states
from tests.test_simulate import _brute_force


def events_per_second(n: int, horizon: float, repeats: int) -> tuple[float, int, float]:
    """(events/s, events, seconds) of the best of ``repeats`` runs on random-n (mean degree 4).

    The best of several runs, because this machine is shared: the slower runs measure the
    neighbours, not the code.
    """
    topology = load_topology(f"random-{n}-1", {"horizon": horizon})
    x0 = initial_states(topology, 0)
    best = float("inf")
    events = 0
    for _ in range(repeats):
        t0 = time.perf_counter()
        result = simulate(topology, x0)
        best = min(best, time.perf_counter() - t0)
        events = len(result.broadcasts)
    return events / best, events, best


def fixed_step_comparison() -> None:
    """The step a fixed-step integrator needs for event times within 1e-6, and its cost."""
    topology = load_topology("paper-g1")
    x0 = initial_states(topology, 0)
    t_end = 0.1
    t0 = time.perf_counter()
    exact = simulate(topology, x0, t_end)
    exact_s = time.perf_counter() - t0
    exact_times = [r.trigger_times for r in exact.reports]
    for h in (1e-5, 3e-6, 1e-6, 3e-7):
        t0 = time.perf_counter()
        brute = _brute_force(topology, x0, t_end, h)
        elapsed = time.perf_counter() - t0
        same = all(len(a) == len(b) for a, b in zip(exact_times, brute, strict=True))
        err = (
            max(
                max(abs(x - y) for x, y in zip(a, b, strict=True))
                for a, b in zip(exact_times, brute, strict=True)
            )
            if same
            else float("inf")
        )
        print(f"  fixed step h = {h:.0e}: max event-time error {err:.2e}, {elapsed:.2f} s")
        if err <= 1e-6:
            print(
                f"fixed-step needs h = {h:.0e} for 1e-6 event times on paper-g1 to t = {t_end}: "
                f"{elapsed:.2f} s vs exact {exact_s * 1e3:.2f} ms (ratio {elapsed / exact_s:.0f}x)"
            )
            return
    print("fixed-step did not reach 1e-6 within the steps tried")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--quick", action="store_true", help="smaller runs (a smoke test of the bench)")
    args = parser.parse_args()
    sizes = [(5, 6.0), (100, 1.0), (1000, 0.3)] if not args.quick else [(5, 1.0), (100, 0.2)]
    rates = {}
    print("simulate (exact clock), random balanced networks, mean degree 4, d = 3, gain local")
    for n, horizon in sizes:
        rate, events, seconds = events_per_second(n, horizon, repeats=3)
        rates[n] = rate
        print(
            f"  n = {n:5d}: {events:7d} events in {seconds:6.2f} s = {rate:8.0f} events/s, "
            f"{1e6 / rate:6.1f} us/event"
        )
    if 100 in rates and 1000 in rates:
        growth = rates[100] / rates[1000]
        print(f"cost per event n=1000 vs n=100: {growth:.2f}x (target <= 2x)")
        print(f"events/s at n=1000: {rates[1000]:.0f} (target >= 30000; kernel {status()})")
    if not args.quick:
        fixed_step_comparison()


if __name__ == "__main__":
    main()
