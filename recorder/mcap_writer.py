"""Writing the recording: one channel per topic, JSON messages with JSON schemas, in log-time order.

Messages are held in memory until a chunk's worth (``chunk_size`` bytes of payload) is there
or :meth:`RecordingWriter.flush` is called, then written sorted by log time (ties in the order
they were added) as one zstd chunk. Except in a full flush (the default, and at the end), the
messages at the newest log time held stay for the next chunk (unless they are all there is): a
message one step late (a fault record published after the plan that lets the coordinator grant
the next event) still lands in order. So each chunk is in log-time order, and the file is too
unless a message arrives later than that (the real-time clock, within its delivery jitter; the
derived x(t) records, written last): MCAP readers that read in log-time order (the mcap
library's, Foxglove's) merge chunks by their indexes. Memory: about one chunk. A crash loses
the messages held and nothing flushed before.

Metadata values are plain strings: a string as itself, anything else (numbers, booleans,
maps, lists) as its JSON text.
"""

from __future__ import annotations

import bisect
import json
import json.encoder
import os
from collections.abc import Callable
from pathlib import Path
from typing import IO, Any

from mcap.writer import CompressionType, Writer

from recorder.schemas import schema_of


def _json_text() -> Callable[[Any], str]:
    """``json.dumps`` with its defaults, for each message: one C encoder made once, where
    ``json.dumps`` makes one per call behind two Python frames (5.2 against 7.5 us for a state).
    No check for cycles: a message is decoded data, which has none."""
    make = json.encoder.c_make_encoder  # type: ignore[attr-defined]  # None without the C accelerator
    if make is None:
        return json.dumps
    encode = make(None, json.JSONEncoder().default, json.encoder.encode_basestring_ascii, None,
                  ": ", ", ", False, False, True)  # fmt: skip
    return lambda data: "".join(encode(data, 0))


_to_json: Callable[[Any], str] = _json_text()

RUN_METADATA = "etswarm.run"
VERIFICATION_METADATA = "etswarm.verification"
# How the recording is made: its topics, times and derived channels (absent before them).
RECORDING_METADATA = "etswarm.recording"
RECORDING_FORMAT = {
    "format": "2",
    "topics": "stable: no run id (the run id is in etswarm.run)",
    "log_time": "sim time in ns (a message without one: the recording's sim time so far)",
    "publish_time": "the recorder's receive time, ns since the epoch (the sender's wall time: field wall)",
    "derived": "/agent/*/x, /agent/*/timing, /swarm, /faults: computed by the recorder, never received",
}


def metadata_text(value: Any) -> str:
    """A metadata value as a plain string (a string as itself, anything else as JSON)."""
    return value if isinstance(value, str) else json.dumps(value)


class RecordingWriter:
    """Writes messages in log-time order per chunk; ``flush()`` writes what is held onto the disk."""

    def __init__(self, path: Path, chunk_size: int = 64 * 1024) -> None:
        self.path = path
        self.chunk_size = chunk_size
        # Never through a link: a symbolic link at the path is an error (ELOOP), not followed.
        fd = os.open(path, os.O_WRONLY | os.O_CREAT | os.O_TRUNC | os.O_NOFOLLOW | os.O_CLOEXEC, 0o644)
        self._stream: IO[bytes] = os.fdopen(fd, "wb")
        # The mcap writer's own chunking only splits a batch larger than two chunks.
        self._writer = Writer(self._stream, chunk_size=2 * chunk_size, compression=CompressionType.ZSTD)
        self._writer.start(profile="", library="etswarm")
        self._schemas: dict[str, int] = {}
        self._channels: dict[str, int] = {}
        # (log time, order added, channel, payload, publish time, sequence)
        self._held: list[tuple[int, int, int, bytes, int, int]] = []
        self._held_bytes = 0
        self._added = 0

    def _schema(self, kind: str) -> int:
        if kind not in self._schemas:
            name, schema = schema_of(kind)
            self._schemas[kind] = self._writer.register_schema(
                name=name, encoding="jsonschema", data=json.dumps(schema).encode()
            )
        return self._schemas[kind]

    def channel(self, topic: str, kind: str, metadata: dict[str, str] | None = None) -> int:
        """The channel of ``topic`` (registered on first use, with its ``kind`` in its metadata)."""
        if topic not in self._channels:
            self._channels[topic] = self._writer.register_channel(
                topic=topic, message_encoding="json", schema_id=self._schema(kind),
                metadata={"kind": kind, **(metadata or {})},
            )  # fmt: skip
        return self._channels[topic]

    def add(self, topic: str, kind: str, data: Any, log_ns: int, publish_ns: int, seq: int) -> None:
        """One message on ``topic`` (its channel is registered at once, the message held)."""
        channel = self.channel(topic, kind)
        payload = _to_json(data).encode()
        self._held.append((log_ns, self._added, channel, payload, publish_ns, seq))
        self._added += 1
        self._held_bytes += len(payload)
        if self._held_bytes >= self.chunk_size:
            self.flush(full=False)

    def _write_held(self, full: bool) -> None:
        held = self._held
        held.sort()  # by log time, then the order added (unique: the rest is never compared)
        cut = len(held)
        if not full and held:
            cut = bisect.bisect_left(held, (held[-1][0],)) or cut  # the first at the newest time
        for log_ns, _, channel, payload, publish_ns, seq in held[:cut]:
            self._writer.add_message(
                channel_id=channel, log_time=log_ns, data=payload, publish_time=publish_ns, sequence=seq
            )
        self._held = held[cut:]
        self._held_bytes = sum(len(h[3]) for h in self._held)

    def metadata(self, name: str, data: dict[str, str]) -> None:
        self._writer.add_metadata(name=name, data=data)

    def flush(self, full: bool = True) -> None:
        """Write the held messages, sorted, as a chunk (``full`` False: but those at the newest
        log time), and hand the file to the OS."""
        self._write_held(full)
        self._writer.flush()  # type: ignore[no-untyped-call]

    def close(self) -> None:
        self._write_held(True)
        self._writer.finish()  # type: ignore[no-untyped-call]
        self._stream.close()
