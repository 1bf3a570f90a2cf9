"""Builders for tests/test_integrity_files*.py (no tests here): recordings with chosen parts,
decompression bombs written byte by byte, and real tmpfs mounts (read-only, tiny)."""

from __future__ import annotations

import contextlib
import json
import struct
import subprocess
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import pytest

RUN_ID = "r"


def _run_document() -> dict[str, Any]:
    from etswarm.coordinator.launch import make_run_document
    from etswarm.topology.initial import initial_states
    from etswarm.topology.load import load_document, load_topology

    t = load_topology("paper-g1")
    document, _ = load_document("paper-g1")
    return make_run_document(RUN_ID, document, t, initial_states(t, 0), 1.0)


RUN = _run_document()


def state(seq: int = 1, t: float = 0.0) -> dict[str, Any]:
    return {"seq": seq, "t": t, "x_hat": [0.1, 0.2, 0.3], "wall": 0.0}


def summary(**fields: Any) -> dict[str, Any]:
    """A valid SummaryMsg of an agent that broadcast once, with ``fields`` replaced."""
    base: dict[str, Any] = {
        "pid": 1, "broadcasts": 1, "trigger_times": [0.0], "final_state": [0.1, 0.2, 0.3], "psi": 0.5,
        "saturated_until": 0.0, "rejected": 0, "received": 0, "received_from": {}, "lateness": [],
        "max_rss_kb": 0, "rss_anon_kb": 0, "wall": 0.0,
    }  # fmt: skip
    return {**base, **fields}


def recording(
    path: Path,
    *,
    run: dict[str, Any] | None = None,
    states: list[tuple[str, dict[str, Any]]] | None = None,
    summaries: dict[str, dict[str, Any]] | None = None,
    faults: list[dict[str, Any]] | None = None,
    verification: dict[str, Any] | None = None,
    many_topics: int = 0,
) -> Path:
    """A recording written by the recorder's own writer, on the recorder's topics, with the given
    parts (as they are; log time k ns for the k-th state, 1 ms for the rest)."""
    from etswarm.recorder import mcap_io as io


    path.parent.mkdir(parents=True, exist_ok=True)
    writer = io.RecordingWriter(path)
    # strings plain, the rest as JSON, as the recorder writes them (a string where a number
    # belongs stays a string, so that the reader's type checks see it)
    plain = ("run_id", "clock", "security")
    writer.metadata(io.RUN_METADATA, {k: v if k in plain else json.dumps(v) for k, v in (run or RUN).items()})
    writer.metadata(io.RECORDING_METADATA, io.RECORDING_FORMAT)
    for k, (agent, msg) in enumerate(states or [], start=1):
        writer.add(f"/agent/{agent}/state", "state", msg, k, k, int(msg.get("seq", 0)))
    for agent, msg in (summaries or {}).items():
        writer.add(f"/agent/{agent}/summary", "summary", msg, 10**6, 10**6, 0)
    for msg in faults or []:
        writer.add("/fault_records", "fault", msg, 10**6, 10**6, 0)
    for k in range(many_topics):  # a long topics list: output larger than a pipe's buffer
        refused = {"error": "x", "size": 0, "head_hex": ""}
        writer.add(f"/agent/{k}/plan/rejected", "rejected", refused, 1, 1, 0)
    if verification is not None:
        writer.metadata(io.VERIFICATION_METADATA, {k: io.metadata_text(v) for k, v in verification.items()})
    writer.close()
    return path


def _record(obj: Any) -> bytes:
    from mcap.data_stream import RecordBuilder

    builder = RecordBuilder()
    obj.write(builder)
    data: bytes = builder.end()
    return data


def bomb(
    path: Path, *, size: int = 256 << 20, chunks: int = 8, kind: str = "plan", payload: bytes = b"{}"
) -> Path:
    """A recording of ``chunks`` zstd chunks that each expand to ``size`` bytes of messages on
    one channel of ``kind`` (the same compressed chunk repeated: a few hundred KB on disk)."""
    import zstandard
    from mcap.records import Channel, Footer, Header, Metadata

    message = struct.pack("<BQHIQQ", 5, 22 + len(payload), 1, 0, 1, 1) + payload
    data = message * (min(size, 256 << 20) // len(message))  # (a larger chunk is refused unread)
    declared = size if size > 256 << 20 else len(data)
    compressed = zstandard.ZstdCompressor(level=3).compress(data)
    out = bytearray(b"\x89MCAP0\r\n")
    out += _record(Header(profile="", library="test"))
    out += _record(Metadata(name="etswarm.run", metadata={k: json.dumps(v) for k, v in RUN.items()}))
    topic = f"/agent/1/{kind}"
    out += _record(Channel(id=1, schema_id=0, topic=topic, message_encoding="json", metadata={"kind": kind}))
    head = struct.pack("<QQQII", 0, 0, declared, 0, 4) + b"zstd" + struct.pack("<Q", len(compressed))
    body = head + compressed
    chunk = struct.pack("<BQ", 6, len(body)) + body
    out += chunk * chunks
    out += _record(Footer(summary_start=0, summary_offset_start=0, summary_crc=0))
    out += b"\x89MCAP0\r\n"
    path.write_bytes(bytes(out))
    return path


@contextlib.contextmanager
def tmpfs(where: Path, options: str) -> Iterator[Path]:
    """A real tmpfs mounted at ``where`` with ``options`` (``ro,size=1m``, ``size=64k``), always
    unmounted afterwards; the test is skipped where mounting is not allowed (not root)."""
    where.mkdir(parents=True, exist_ok=True)
    mounted = subprocess.run(["mount", "-t", "tmpfs", "-o", options, "tmpfs", str(where)],
                             capture_output=True, text=True)  # fmt: skip
    if mounted.returncode != 0:
        pytest.skip(f"cannot mount a tmpfs here: {mounted.stderr.strip()}")
    try:
        yield where
    finally:
        subprocess.run(["umount", "-l", str(where)], check=False, capture_output=True)
