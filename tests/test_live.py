"""The live view (recorder/live_server.py) seen by a Foxglove WebSocket client this project did not
write (@foxglove/ws-protocol under node), during real runs on both distributed clocks."""

from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from etswarm.recorder.mcap_io import read_recording
from etswarm.topology import load_topology
from tests.helpers import wait_until
from tests.procs import CLI, end_group, fresh_endpoint

pytestmark = [pytest.mark.processes, pytest.mark.slow]

PAPER = load_topology("paper-g1")
LIVE = Path(__file__).parent / "live"
CLIENT = LIVE / "client.cjs"


@pytest.fixture(scope="session")
def node_modules(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """The client's packages, as tests/live/package-lock.json pins them: installed there by `make
    test` (npm ci), else by this set-up into a folder of its own."""
    if shutil.which("node") is None or shutil.which("npm") is None:
        pytest.fail("the live view's client test needs node and npm on PATH")
    installed = LIVE / "node_modules"
    if (installed / ".installed").is_file():
        return installed
    prefix = tmp_path_factory.mktemp("live-client")
    for name in ("package.json", "package-lock.json"):
        shutil.copy(LIVE / name, prefix / name)
    done = subprocess.run(
        ["npm", "ci", "--prefix", str(prefix), "--no-audit", "--no-fund", "--silent"],
        capture_output=True, text=True, timeout=300,
    )  # fmt: skip
    assert done.returncode == 0, f"npm ci failed: {done.stderr[-2000:]}"
    return prefix / "node_modules"


def _free_port() -> int:
    return int(fresh_endpoint().rsplit(":", 1)[1])


def _live_run(clock: str, tmp_path: Path, node_modules: Path) -> tuple[dict[str, Any], list[dict[str, Any]]]:
    """paper-g1 with --external, the live view and its client started before any agent joins:
    the run's summary and every line the client printed."""
    endpoint, port, run_id = fresh_endpoint(), _free_port(), f"live-{clock}"
    out = tmp_path / "out"
    out.mkdir()  # the recorder writes its file there: a folder it must find
    procs: list[subprocess.Popen[bytes]] = []

    def start(argv: list[str], **kw: Any) -> subprocess.Popen[bytes]:
        group = procs[0].pid if procs else 0
        p = subprocess.Popen(argv, stdin=subprocess.DEVNULL, process_group=group, **kw)
        procs.append(p)
        return p

    logs = tmp_path / "logs"
    logs.mkdir()
    files: list[Any] = []

    def log(name: str) -> Any:
        files.append((logs / name).open("wb"))
        return files[-1]

    member = ["--run-id", run_id, "--connect", endpoint, "--timeout", "30"]
    try:
        coordinator = start(
            [*CLI, "run", "paper-g1", "--clock", clock, "--external", "--listen", endpoint,
             "--run-id", run_id, "--out", str(out), "--json", "--t-end", "2"],
            stdout=subprocess.PIPE, stderr=log("run.log"),
        )  # fmt: skip
        live = start(
            [sys.executable, "-m", "etswarm.recorder.live_server", *member, "--port", str(port),
             "--linger", "1"],
            stdout=subprocess.DEVNULL, stderr=log("live.log"),
        )  # fmt: skip
        client_err = logs / "client.log"
        client = start(
            ["node", str(CLIENT), f"ws://127.0.0.1:{port}", "90"], stdout=subprocess.PIPE,
            stderr=log("client.log"), env={**os.environ, "NODE_PATH": str(node_modules)},
        )  # fmt: skip
        channels = 2 + 2 * PAPER.n  # /swarm, /faults, and each agent's state and timing
        subscribed = lambda: client_err.read_text().count("subscribed ") >= channels  # noqa: E731
        wait_until(subscribed, 60, "the client subscribed to every channel")
        start([sys.executable, "-m", "etswarm.recorder.process", *member,
               "--out", str(out / "recording.mcap")],
              stderr=log("recorder.log"))  # fmt: skip
        for a in PAPER.agents:
            start([sys.executable, "-m", "etswarm.agents.process", *member, "--id", a],
                  stderr=log(f"agent-{a}.log"))  # fmt: skip
        summary_text, _ = coordinator.communicate(timeout=120)
        assert coordinator.returncode == 0, (logs / "run.log").read_text()[-2000:]
        assert live.wait(timeout=30) == 0, (logs / "live.log").read_text()[-2000:]
        lines, _ = client.communicate(timeout=30)
    finally:
        if procs:
            end_group(procs[0].pid, procs)
        for f in files:
            f.close()
    return json.loads(summary_text), [json.loads(line) for line in lines.splitlines()]


@pytest.mark.parametrize("clock", ["virtual", "realtime"])
def test_a_foxglove_client_sees_every_broadcast_of_a_live_run_as_the_recording_has_it(
    clock: str, tmp_path: Path, node_modules: Path
) -> None:
    """Every recorded broadcast reaches the client once on /agent/<id>/state at its sim time (ns),
    /swarm counts them and carries the consensus error of the last broadcasts, each agent's
    timing arrives at its end, and nothing is rejected; the recording has the same messages on the
    same topics (one layout for both)."""
    summary, lines = _live_run(clock, tmp_path, node_modules)
    assert summary["recording"] is None  # --external: the run started no recorder of its own
    path = tmp_path / "out" / "recording.mcap"  # where the recorder started by hand wrote
    rec = read_recording(path)
    recorded = sorted((a, m["seq"], m["t"], tuple(m["x_hat"])) for a, m in rec.states)
    states = [ln for ln in lines if ln["topic"].endswith("/state")]
    seen = sorted(
        (ln["topic"].split("/")[2], ln["message"]["seq"], ln["message"]["t"], tuple(ln["message"]["x_hat"]))
        for ln in states
    )
    assert seen == recorded and len(seen) == summary["total_broadcasts"]
    assert all(int(ln["log_time"]) == int(ln["message"]["t"] * 1e9) for ln in states)
    swarm = [ln["message"] for ln in lines if ln["topic"] == "/swarm"]
    assert [m["broadcasts"] for m in swarm] == list(range(1, len(recorded) + 1))
    assert all(m["rejected"] == 0 for m in swarm)
    # the last /swarm consensus error, from the last broadcast of each agent, computed here
    last: dict[str, tuple[int, np.ndarray]] = {}
    for a, m in rec.states:
        if a not in last or m["seq"] > last[a][0]:
            last[a] = (m["seq"], np.asarray(m["x_hat"]))
    gauged = np.array([PAPER.sigma[PAPER.index(a)] * last[a][1] for a in PAPER.agents])
    expected = float(np.linalg.norm(gauged - gauged.mean(axis=0), axis=1).max())
    assert swarm[-1]["consensus_error"] == pytest.approx(expected, rel=1e-12)
    timing = {ln["topic"].split("/")[2]: ln["message"] for ln in lines if ln["topic"].endswith("/timing")}
    assert {a: t["broadcasts"] for a, t in timing.items()} == summary["broadcasts"]
    if clock == "realtime":
        assert all(t["lateness_ms"]["p99"] is not None for t in timing.values())
    # One layout for both: the recording has the live view's channels, with the same messages.
    derived = ["/swarm", *(f"/agent/{a}/timing" for a in PAPER.agents)]
    in_file = _recorded(path, derived)
    assert {topic for topic, _ in in_file} == set(derived)
    assert {topic.split("/")[2]: m for topic, m in in_file if topic.endswith("/timing")} == timing
    got = [m for topic, m in in_file if topic == "/swarm"]
    if clock == "virtual":  # after the initial broadcasts (all at t = 0, in any order), one at a time
        n = PAPER.n
        assert got[n:] == swarm[n:] and sorted(m["agent"] for m in got[:n]) == sorted(PAPER.agents)
    else:
        assert sorted(m["broadcasts"] for m in got) == [m["broadcasts"] for m in swarm]
    states_seen = {(ln["message"]["seq"], ln["topic"]): ln["message"] for ln in states}
    for topic, m in _recorded(path, [f"/agent/{a}/state" for a in PAPER.agents]):
        assert states_seen[(m["seq"], topic)] == m  # sigma_x_hat and wall included


def _recorded(path: Path, topics: list[str]) -> list[tuple[str, dict[str, Any]]]:
    """The recording's messages on ``topics``, in log-time order, as (topic, message)."""
    from mcap.reader import make_reader

    with path.open("rb") as f:
        return [(c.topic, json.loads(m.data)) for _, c, m in make_reader(f).iter_messages(topics=topics)]


def test_run_live_serves_the_whole_run_and_says_where(tmp_path: Path) -> None:
    """`etswarm run paper-g1 --live 0`: the live view joins before any agent, says its address,
    serves a frame per broadcast on each of two channels and one timing per agent, and leaves
    with the run."""
    out = tmp_path / "out"
    done = subprocess.run([*CLI, "run", "paper-g1", "--live", "0", "--out", str(out), "--json"],
                          capture_output=True, text=True, timeout=180)  # fmt: skip
    assert done.returncode == 0, done.stderr
    summary = json.loads(done.stdout)
    assert "live view on ws://127.0.0.1:" in done.stderr
    served = (out / "logs" / "live.log").read_text().strip().splitlines()[-1]
    assert served == f"live view: {2 * summary['total_broadcasts'] + PAPER.n} frames served"


@pytest.mark.parametrize("name", ["random-50-1", "paper-g1-leader"])
def test_the_consensus_error_is_the_largest_norm_exactly(name: str) -> None:
    """/swarm's consensus error is max_i ||sigma_i x_hat_i - centre|| to the last bit, both
    while agents are still unheard and once all are (states spread over 16 decades)."""
    from etswarm.bus.wire import State
    from etswarm.recorder.live import LiveView

    topology = load_topology(name, {"horizon": 1.0})
    view = LiveView(topology, 1.0)
    rng = np.random.default_rng(5)
    sigma = topology.sigma.astype(np.float64)
    last: dict[int, np.ndarray] = {}
    seqs = [0] * topology.n  # each agent's broadcasts are numbered 1, 2, ... (the wire's rule)
    for k in range(4 * topology.n):
        i = k if k < topology.n else int(rng.integers(topology.n))
        x = rng.standard_normal(topology.dimension) * 10.0 ** rng.integers(-8, 8)
        seqs[i] += 1
        view.on_state(topology.agents[i], State(seq=seqs[i], t=0.5, x_hat=x.tolist(), wall=0.0))
        last[i] = sigma[i] * x
        rows = np.array([last[j] for j in sorted(last)])
        target = topology.consensus_target()
        centre = target if target is not None else rows.mean(axis=0)
        assert view.consensus_error() == float(np.linalg.norm(rows - centre, axis=1).max())


def test_a_port_already_taken_is_refused_at_once_in_one_line(endpoint: str) -> None:
    """`etswarm live --port P` with P taken: status 2 and one line naming the address, before
    any wait for the run (no coordinator ever comes here)."""
    import socket

    from etswarm.bus.session import open_session

    router = open_session("router", listen=[endpoint])
    try:
        with socket.create_server(("127.0.0.1", 0)) as taken:
            port = taken.getsockname()[1]
            argv = [*CLI, "live", "--run-id", "r", "--connect", endpoint, "--port", str(port)]
            done = subprocess.run(argv, capture_output=True, text=True, timeout=20, check=False)
    finally:
        router.close()  # type: ignore[no-untyped-call]  # zenoh's stub leaves close() untyped
    assert done.returncode == 2
    lines = done.stderr.strip().splitlines()
    assert len(lines) == 1 and f"cannot serve on 127.0.0.1:{port}: Address already in use" in lines[0]
