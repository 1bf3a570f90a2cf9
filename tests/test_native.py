"""The compiled kernel (bus/build.py, bus/native.py): in use, and the same bit for bit.

The modules each package names in COMPILED run compiled by mypyc from their own sources; a
process with ``ETSWARM_PURE=1`` runs those sources as Python. Every float of every result must be
the same in both, and the tests that patch the law (``source_only``) pass on the sources.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import pytest

from etswarm.bus import native

pytestmark = pytest.mark.processes

ROOT = Path(__file__).resolve().parents[1]

# Each case: topology, horizon, fault plan document (or None). The faults exercise the inbox's
# drops and delays and a crash; random-100 a larger network with a leader-free gain.
CASES = [
    ("paper-g1", 4.0, None),
    ("paper-g1-leader", 4.0, None),
    ("random-20", 2.0, {"seed": 3, "links": [{"from": "*", "to": "*", "drop": 0.2,
                                              "delay": {"uniform": [0.0, 0.01]}}],
                        "agents": [{"agent": "4", "crash": 1.0}]}),
    ("random-100", 0.5, None),
]

# Prints, for each case, every broadcast and every report's floats in hex (exact) as JSON.
FINGERPRINT = """
import json, sys
from etswarm.bus import native
from etswarm.coordinator.simulate import simulate
from etswarm.faults.parse import parse_fault_plan
from etswarm.topology import load_topology
from etswarm.topology.initial import initial_states

def fingerprint(name, horizon, doc):
    t = load_topology(name, {"horizon": horizon})
    plan = None if doc is None else parse_fault_plan(doc, agents=t.agents, horizon=horizon, clock="exact")
    kw = {} if plan is None else {"faults": plan, "crashes": plan.crashes}
    r = simulate(t, initial_states(t, 0), **kw)
    return {
        "broadcasts": [[b.agent, b.seq, b.t.hex(), [v.hex() for v in b.x_hat]] for b in r.broadcasts],
        "reports": [[rep.agent, [v.hex() for v in rep.trigger_times], [v.hex() for v in rep.final_state],
                     rep.psi.hex(), rep.received, rep.rejected] for rep in r.reports],
        "stale": len(r.stale), "delayed": len(r.delayed_applied),
    }

cases = json.loads(sys.argv[1])
print(json.dumps({"status": native.status(), "runs": [fingerprint(*c) for c in cases]}))
"""


def _fingerprints(pure: bool) -> dict[str, object]:
    env = {k: v for k, v in os.environ.items() if k != "ETSWARM_PURE"}
    if pure:
        env["ETSWARM_PURE"] = "1"
    out = subprocess.run([sys.executable, "-c", FINGERPRINT, json.dumps(CASES)], cwd=ROOT, env=env,
                         capture_output=True, text=True, timeout=120, check=True)  # fmt: skip
    result: dict[str, object] = json.loads(out.stdout)
    return result


def _no_compiler() -> str | None:
    """Why the kernel cannot be compiled here (no C compiler: the docs' fallback, pure Python)."""
    import shutil
    import sysconfig

    compiler = (sysconfig.get_config_var("CC") or "cc").split()[0]
    return None if shutil.which(compiler) else f"no C compiler ({compiler}): the kernel runs as Python"


def test_the_kernel_is_compiled_from_the_current_sources() -> None:
    """`make` builds the compiled kernel, and this suite runs it (a stale or missing build says why)."""
    why = _no_compiler()
    if why is not None:
        pytest.skip(why)
    assert native.status() == "compiled", f"the kernel is {native.status()}"


def test_compiled_and_pure_python_give_the_same_run_bit_for_bit() -> None:
    """Every broadcast (time, state) and every report (trigger times, final state, psi) of four runs,
    one with drops, delays and a crash, is the same float for float compiled and as Python."""
    why = _no_compiler()
    if why is not None:
        pytest.skip(why)
    compiled, pure = _fingerprints(pure=False), _fingerprints(pure=True)
    assert compiled["status"] == "compiled" and pure["status"].startswith("pure")  # type: ignore[union-attr]
    assert compiled["runs"] == pure["runs"]
    runs = pure["runs"]
    assert isinstance(runs, list) and all(run["broadcasts"] for run in runs)
    assert runs[2]["delayed"] > 0 and runs[2]["stale"] >= 0


def test_the_tests_that_patch_the_law_pass_on_its_sources() -> None:
    """The `source_only` tests (they count the law's evaluations by patching it) all pass as Python."""
    env = {**os.environ, "ETSWARM_PURE": "1"}
    out = subprocess.run(
        [sys.executable, "-m", "pytest", "-m", "source_only", "-q", "-p", "no:cacheprovider", "tests"],
        cwd=ROOT, env=env, capture_output=True, text=True, timeout=300,
    )  # fmt: skip
    last = out.stdout.strip().splitlines()[-1]
    assert out.returncode == 0, out.stdout[-3000:]
    assert "passed" in last and "skipped" not in last and "failed" not in last, last
