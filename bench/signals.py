"""The signal sweep of issue 29 (class 1): `etswarm run` interrupted the ways users do it, each
try counted. Not timing: it counts exits that were bounded and left nothing.

- two Ctrl-Cs (SIGINT to the run's process group) 0, 1, 5, 20 and 50 ms apart, while the run
  joins (random-50), steps (paper-g1 to t = 400) and draws its figures (random-30);
- two SIGTERMs the same way, and a SIGINT then a SIGTERM;
- `timeout 5 etswarm run random-50` (GNU timeout: SIGTERM to the launcher, then to its own group).

A try passes when the launcher exits within 40 s of its first signal with that signal's status
(130 or 143: two signals at once are taken in either order; 0 if the run was over; 124 from
timeout), no process naming the run id is left, and
the router's port is closed. Prints one line per try and a table of passes per case; exit 1 if
any try failed. `.venv/bin/python bench/signals.py [--tries 20] [--phases join,steps,figures]`
(20 tries of every case: about 40 minutes here).
"""

from __future__ import annotations

import argparse
import signal
import sys
import tempfile
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from tests.signals import PHASES, Try, signal_try, timeout_try  # noqa: E402

GAPS_MS = (0.0, 1.0, 5.0, 20.0, 50.0)
PAIRS = {"INT,INT": (signal.SIGINT, signal.SIGINT), "TERM,TERM": (signal.SIGTERM, signal.SIGTERM),
         "INT,TERM": (signal.SIGINT, signal.SIGTERM)}  # fmt: skip


def passed(t: Try, sigs: tuple[int, int] | None) -> bool:
    """Ended with one of its signals' statuses (two signals at once arrive in either order; 0 if
    the run was over; minus the signal: it came before Python's handlers were up), nothing left."""
    want = {124} if sigs is None else {0} | {128 + s for s in sigs} | {-s for s in sigs}
    return t.ok and t.status in want


def main() -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--tries", type=int, default=20, help="tries of each case (default 20)")
    p.add_argument("--phases", default=",".join(PHASES), help="comma-separated: join, steps, figures")
    p.add_argument("--no-timeout", action="store_true", help="skip the `timeout 5` case")
    args = p.parse_args()
    table: dict[str, tuple[int, int]] = {}
    with tempfile.TemporaryDirectory(prefix="etswarm-signals-") as tmp:
        out = Path(tmp) / "out"
        for phase in [p for p in args.phases.split(",") if p]:  # --phases "": only the timeout case
            for name, sigs in PAIRS.items():
                for k in range(args.tries):
                    gap = GAPS_MS[k % len(GAPS_MS)]
                    t = signal_try(phase, gap, out, sigs)
                    ok = passed(t, sigs)
                    print(f"{name:9s} {t.line()} {'ok' if ok else 'FAILED: ' + t.stderr.strip()[-200:]}",
                          flush=True)  # fmt: skip
                    good, total = table.get(f"{phase} {name}", (0, 0))
                    table[f"{phase} {name}"] = (good + ok, total + 1)
        if not args.no_timeout:
            for _ in range(args.tries):
                t = timeout_try(5.0, out)
                ok = passed(t, None)
                verdict = "ok" if ok else "FAILED: " + t.stderr.strip()[-200:]
                print(f"timeout 5 {t.line()} {verdict}", flush=True)
                good, total = table.get("timeout 5 random-50", (0, 0))
                table["timeout 5 random-50"] = (good + ok, total + 1)
    print("\n| case | passed |\n|---|---|")
    for case, (good, total) in table.items():
        print(f"| {case} | {good} of {total} |")
    return 0 if all(good == total for good, total in table.values()) else 1


if __name__ == "__main__":
    sys.exit(main())
