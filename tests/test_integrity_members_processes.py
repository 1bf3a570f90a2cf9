"""One member lying on its own keys in a secure run: real processes over zenoh on loopback.

Agent 1's own credentials publish, during the run and on agent 1's own keys (what the router
lets agent 1 send): messages stamped with wall times MCAP cannot hold, a summary in the middle
of the run, a summary in the wrong dimension, a state beyond the horizon, and 20,000 fault
records. The run completes, verified, with every agent's trigger times those of ``simulate``;
what was refused is counted, and the fault records kept are at most one per copy sent.
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import msgpack
import pytest

from etswarm.bus.keys import RunKeys
from etswarm.bus.session import connect_bus
from etswarm.security.credentials import read_member
from tests.helpers import exact_trigger_times, wait_until
from tests.procs import fresh_endpoint, run_json, start_run

pytestmark = [pytest.mark.processes, pytest.mark.slow]

RUN = "liar1"
T_END = 30.0


def _summary(broadcasts: int, d: int = 3, **extra: Any) -> dict[str, Any]:
    return {"pid": 1, "broadcasts": broadcasts, "trigger_times": [0.001 * k for k in range(broadcasts)],
            "final_state": [9.0] * d, "psi": 0.5, "saturated_until": 0.0, "rejected": 0, "received": 0,
            "received_from": {}, "lateness": [], "max_rss_kb": 1, "rss_anon_kb": 1, "wall": 1.0,
            **extra}  # fmt: skip


def _forgeries(keys: RunKeys) -> list[tuple[str, dict[str, Any]]]:
    """Everything agent 1 sends on its own keys but its own run (the first 13 are refused)."""
    out: list[tuple[str, dict[str, Any]]] = []
    for wall in (1e300, -1.0, 2e10):  # int(wall * 1e9) killed the recorder
        out.append((keys.plan("1"), {"cause": "state", "cause_agent": "1", "cause_seq": 2, "t_next": 1.0,
                                     "wall": wall}))  # fmt: skip
        out.append((keys.fault("1"), {"kind": "drop", "sender": "2", "seq": 2, "t": 0.1, "wall": wall}))
        out.append((keys.state("1"), {"seq": 10**6, "t": 1.0, "x_hat": [0.0, 0.0, 0.0], "wall": wall}))
    out.append((keys.summary("1"), _summary(384)))  # mid-run: the coordinator used to keep it
    out.append((keys.summary("1"), _summary(13, d=2)))  # the wrong dimension
    out.append((keys.summary("1"), _summary(13, wall=2e10)))
    out.append((keys.state("1"), {"seq": 10**6, "t": 1e300, "x_hat": [9.0, 9.0, 9.0], "wall": 1.0}))
    for k in range(20_000):  # drops of copies from 2 and 5, seqs 2..10001, each twice
        sender, seq = ("2", "5")[k % 2], 2 + (k // 2) % 10_000
        out.append((keys.fault("1"), {"kind": "drop", "sender": sender, "seq": seq, "t": 0.2, "wall": 1.0}))
    return out


def test_a_member_lying_on_its_own_keys_cannot_crash_fool_or_exhaust_the_verification(
    tmp_path: Path,
) -> None:
    endpoint, out = fresh_endpoint(), tmp_path / "run"
    proc = start_run(["paper-g1", "--secure", "--x0-seed", "0", "--t-end", str(T_END), "--json",
                      "--listen", endpoint, "--run-id", RUN], out)  # fmt: skip
    keys = RunKeys(RUN)
    folder = out / "credentials"
    try:
        wait_until(lambda: (folder / "agent-1.json5").exists(), 30, "the credentials")
        liar = connect_bus(endpoint, 10.0, read_member(folder / "agent-1.json5"))
        try:
            seen: list[int] = []
            # agent 1 may listen to its neighbours' states: the run is stepping once 2 broadcast again
            liar.subscribe(keys.state("2"), lambda k, p: seen.append(msgpack.unpackb(p)["seq"]))
            wait_until(lambda: any(s >= 2 for s in seen), 60, "the run to start stepping")
            forgeries = _forgeries(keys)
            for k, (key, msg) in enumerate(forgeries):
                liar.publish(key, msgpack.packb(msg))
                if k == 13:
                    assert proc.poll() is None  # the summaries and states went out mid-run
            stdout, stderr = proc.communicate(timeout=180)
        finally:
            liar.close()
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.communicate()
    assert proc.returncode == 0, stderr
    summary = json.loads(stdout)
    assert summary["security"] == "usrpwd" and summary["verification"]["ok"]
    assert summary["recorded_broadcasts"] == summary["total_broadcasts"]
    assert summary["trigger_times"] == exact_trigger_times("paper-g1", T_END)
    assert summary["broadcasts"]["1"] == len(summary["trigger_times"]["1"])
    # the neighbours of 1 refused its forged states (the valid-looking one is beyond the horizon)
    assert summary["rejected"]["2"] == summary["rejected"]["5"] == 4
    info = run_json(["inspect", summary["recording"]], timeout=120)
    drops = info["faults"]["drop"]
    assert 0 < drops <= (info["broadcasts"]["2"] - 1) + (info["broadcasts"]["5"] - 1)
    assert summary["verification"]["rejected"] == len(forgeries) - drops == info["rejected"]
