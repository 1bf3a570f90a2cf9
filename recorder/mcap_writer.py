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
import errno
import json
import json.encoder
import os
import stat
import struct
from collections.abc import Callable
from pathlib import Path
from typing import IO, Any

from mcap.records import MessageIndex
from mcap.writer import CompressionType, Writer

from etswarm.recorder.schemas import schema_of

ZSTD = CompressionType.ZSTD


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

# A Message record's opcode, length and fixed fields (MCAP: u8, u64, then u16 channel, u32
# sequence, u64 log time, u64 publish time; little-endian), then the data.
_MESSAGE = 0x05
_MESSAGE_HEAD: Callable[..., bytes] = struct.Struct("<BQHIQQ").pack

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

    def __init__(self, path: Path, chunk_size: int = 64 * 1024, fast: bool = True) -> None:
        self.path = path
        self.chunk_size = chunk_size
        # Never through a link: a symbolic link at the path is an error (ELOOP), not followed; never
        # into a device or a FIFO (O_NONBLOCK: a FIFO nobody reads is an error, not a wait).
        flags = os.O_WRONLY | os.O_CREAT | os.O_TRUNC | os.O_NOFOLLOW | os.O_CLOEXEC | os.O_NONBLOCK
        fd = os.open(path, flags, 0o644)
        if not stat.S_ISREG(os.fstat(fd).st_mode):
            os.close(fd)
            raise OSError(errno.EINVAL, "not a regular file", str(path))
        self._stream: IO[bytes] = os.fdopen(fd, "wb")
        # The mcap writer's own chunking only splits a batch larger than two chunks.
        self._mcap_chunk_size = 2 * chunk_size
        self._writer = Writer(self._stream, chunk_size=self._mcap_chunk_size, compression=ZSTD)
        self._writer.start(profile="", library="etswarm")
        # The messages go into the writer's chunk as add_message puts them, but in one compiled
        # loop (_add_messages), through the writer's own chunk builder and statistics; with an
        # mcap that keeps them elsewhere, through add_message itself.
        self._builder: Any = getattr(self._writer, "_Writer__chunk_builder", None)
        self._stats: Any = getattr(self._writer, "_Writer__statistics", None)
        self._finish_chunk: Callable[[], None] | None = getattr(self._writer, "_Writer__finalize_chunk", None)
        self._fast = (
            fast and self._finish_chunk is not None
            and hasattr(getattr(self._builder, "record_writer", None), "_buffer")
            and all(hasattr(self._stats, a) for a in ("channel_message_counts", "message_count"))
        )  # fmt: skip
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
        if self._fast:
            self._add_messages(held[:cut])
        else:
            for log_ns, _, channel, payload, publish_ns, seq in held[:cut]:
                self._writer.add_message(
                    channel_id=channel, log_time=log_ns, data=payload, publish_time=publish_ns, sequence=seq
                )
        self._held = held[cut:]
        self._held_bytes = sum(len(h[3]) for h in self._held)

    def _add_messages(self, batch: list[tuple[int, int, int, bytes, int, int]]) -> None:
        """What ``Writer.add_message`` does for each message, byte for byte, without its ten
        Python frames a message (a Message record made, its fields written one ``struct.pack``
        each): the same statistics, chunk times, message index entries and record bytes, and
        the chunk finished where ``add_message`` finishes it (tests/test_recording_fast.py)."""
        stats, builder, finish_chunk = self._stats, self._builder, self._finish_chunk
        assert finish_chunk is not None  # the fast path only with the writer's own
        buffer: Any = builder.record_writer._buffer
        counts = stats.channel_message_counts
        indices = builder.message_indices
        for log_ns, _, channel, payload, publish_ns, seq in batch:
            if stats.message_count == 0:
                stats.message_start_time = log_ns
            else:
                stats.message_start_time = min(log_ns, stats.message_start_time)
            stats.message_end_time = max(log_ns, stats.message_end_time)
            counts[channel] += 1
            stats.message_count += 1
            if builder.num_messages == 0:
                builder.message_start_time = log_ns
            else:
                builder.message_start_time = min(builder.message_start_time, log_ns)
            builder.message_end_time = max(builder.message_end_time, log_ns)
            index = indices.get(channel)
            if not index:
                index = indices[channel] = MessageIndex(channel_id=channel, records=[])
            index.records.append((log_ns, buffer.tell()))
            builder.num_messages += 1
            buffer.write(_MESSAGE_HEAD(_MESSAGE, 22 + len(payload), channel, seq, log_ns, publish_ns))
            buffer.write(payload)
            if buffer.tell() > self._mcap_chunk_size:
                finish_chunk()  # where add_message's __maybe_finalize_chunk does
                buffer = builder.record_writer._buffer  # a new one for the next chunk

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
