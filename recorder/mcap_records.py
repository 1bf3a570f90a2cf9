"""The records of an MCAP file, read in one bounded pass (what :mod:`etswarm.recorder.mcap_io` reads).

Bounds, so that a small file cannot cost unbounded time or memory:

- a record is read only if the file holds all of it (its length is checked against what is
  left of the file), so memory is bounded by the largest record;
- a chunk's declared decompressed size is checked before it is decompressed: at most
  ``MAX_CHUNK_BYTES`` (256 MiB) for one chunk, and at most ``ETSWARM_MAX_RECORDING_BYTES``
  for the whole file, counted with the records outside chunks;
- at most ``ETSWARM_MAX_MESSAGES`` records are read (messages, and the channels, schemas and
  metadata around them), so a chunk of a million empty records stops at the limit;
- inside a chunk only schemas, channels and messages are valid (the MCAP specification): any
  other opcode is damage, and a zero-filled chunk ends at its first record.

A file cut short, or damaged, ends quietly at its last complete intact record (the caller marks
it truncated); a file over a limit raises :class:`RecordingTooLarge`, naming the limit.
"""

from __future__ import annotations

import struct
import zlib
from collections.abc import Iterator
from pathlib import Path
from typing import NamedTuple, Protocol

import zstandard
from mcap.data_stream import ReadDataStream
from mcap.exceptions import EndOfFile, McapError
from mcap.opcode import Opcode
from mcap.records import Channel, Footer, McapRecord, Metadata, Schema

from etswarm.topology.errors import TopologyError
from etswarm.topology.limits import MAX_CHUNK_BYTES, RECORDING_BYTES, RECORDING_RECORDS, size_text

MAGIC = b"\x89MCAP0\r\n"
_HEAD = struct.Struct("<BQ")  # opcode, length
_MESSAGE = struct.Struct("<HIQQ")  # channel id, sequence, log time, publish time
_CHUNK_HEAD = struct.Struct("<QQQII")  # start, end, uncompressed size, crc, compression length
_RECORD_LIMIT = MAX_CHUNK_BYTES + 2**20  # one record outside a chunk: a compressed chunk at most


class RecordingFormatError(ValueError):
    """Not an MCAP file at all (no magic); the text says why, in one line."""


class RecordingTooLarge(ValueError):
    """A recording over one of the reading limits; the text names it and how to raise it."""


class Msg(NamedTuple):
    """A message record: what the reader needs of it."""

    channel_id: int
    log_time: int
    data: bytes
    publish_time: int = 0


class ChunkInfo(NamedTuple):
    """A chunk, told before its records: its compression and sizes (as its chunk index has them)."""

    compression: str
    compressed_size: int
    uncompressed_size: int


class _Damaged(Exception):
    """A complete record whose bytes are not a record of its kind."""


# What the record parsers raise on bytes that are not a record of their kind.
_PARSE_ERRORS = (struct.error, McapError, EndOfFile, ValueError, zstandard.ZstdError)


class _ExactStream(ReadDataStream):
    """A record's bytes, read strictly: a read past its end is damage, not a short string."""

    def read(self, length: int) -> bytes:
        data = super().read(length)
        if len(data) != length:
            raise EndOfFile()
        return data


class _Budget:
    """What the file may still cost: bytes decompressed (or read outside chunks), records."""

    def __init__(self) -> None:
        try:
            self.bytes_limit = int(RECORDING_BYTES.value())
            self.records_limit = int(RECORDING_RECORDS.value())
        except TopologyError as exc:  # a bad value of the variable
            raise RecordingTooLarge(str(exc)) from None
        self.bytes = self.records = 0

    def spend_bytes(self, n: int, what: str) -> None:
        if n > MAX_CHUNK_BYTES:
            raise RecordingTooLarge(
                f"{what} of {size_text(n)}, over the limit of {size_text(MAX_CHUNK_BYTES)} for one chunk"
            )
        self.bytes += n
        if self.bytes > self.bytes_limit:
            raise RecordingTooLarge(
                f"more than {size_text(self.bytes_limit)} decompressed, over the limit for a recording "
                f"({RECORDING_BYTES.hint()})"
            )

    def spend_record(self) -> None:
        self.records += 1
        if self.records > self.records_limit:
            raise RecordingTooLarge(
                f"more than {self.records_limit} messages, over the limit for a recording "
                f"({RECORDING_RECORDS.hint()})"
            )


def records(path: Path) -> Iterator[McapRecord | Msg | ChunkInfo]:
    """Every complete record in file order, chunks opened, each chunk told first by a
    :class:`ChunkInfo` (module docstring for the bounds)."""
    budget = _Budget()
    with path.open("rb") as f:
        if f.read(len(MAGIC)) != MAGIC:
            raise RecordingFormatError("not an MCAP file (it does not start with the MCAP magic)")
        remaining = path.stat().st_size - len(MAGIC)
        while True:
            head = f.read(_HEAD.size)
            if len(head) < _HEAD.size:
                return
            opcode, length = _HEAD.unpack(head)
            remaining -= _HEAD.size
            if length > remaining:  # the file ends inside this record
                return
            if length > _RECORD_LIMIT:
                raise RecordingTooLarge(f"a record of {size_text(length)}, over the limit for one record")
            budget.spend_record()
            if opcode != Opcode.CHUNK:
                budget.spend_bytes(length, "a record")
            body = f.read(length)
            if len(body) < length:
                return
            remaining -= length
            try:
                if opcode == Opcode.CHUNK:
                    yield from _chunk(body, budget)
                else:
                    record = _parse(opcode, body, top=True)
                    if record is not None:
                        yield record
            except _Damaged:
                return
            if opcode == Opcode.FOOTER:
                return


def _parse(opcode: int, body: bytes | memoryview, top: bool) -> McapRecord | Msg | None:
    """One record from its body; None for a kind this reader skips (indexes, statistics)."""
    try:
        if opcode == Opcode.MESSAGE:
            channel, _seq, log_time, publish = _MESSAGE.unpack_from(body)
            return Msg(channel, log_time, bytes(body[_MESSAGE.size :]), publish)
        stream = _ExactStream(_Bytes(body))  # type: ignore[arg-type]  # it reads, like a file
        record: McapRecord
        if opcode == Opcode.CHANNEL:
            record = Channel.read(stream)
            return record
        if opcode == Opcode.SCHEMA:
            record = Schema.read(stream)
            return record
    except _PARSE_ERRORS:
        raise _Damaged() from None
    if not top:  # inside a chunk only schemas, channels and messages are valid
        raise _Damaged()
    try:
        if opcode == Opcode.METADATA:
            record = Metadata.read(stream)
            return record
        if opcode == Opcode.FOOTER:
            record = Footer.read(stream)
            return record
    except _PARSE_ERRORS:
        raise _Damaged() from None
    return None  # header, indexes, statistics, attachments, data end: nothing this reader needs


def _chunk(body: bytes, budget: _Budget) -> Iterator[McapRecord | Msg | ChunkInfo]:
    """The records inside a chunk, decompressed as they are read (memory: the largest record,
    not the chunk). Its declared size is checked before anything is decompressed, and no more
    than that size is ever decompressed, whatever the compressed frame claims. A chunk found
    damaged (a bad record, more or fewer bytes than declared, a failed CRC) ends the reading
    there."""
    try:
        _start, _end, size, crc, clen = _CHUNK_HEAD.unpack_from(body)
        compression = bytes(body[_CHUNK_HEAD.size : _CHUNK_HEAD.size + clen]).decode()
        (data_len,) = struct.unpack_from("<Q", body, _CHUNK_HEAD.size + clen)
    except (struct.error, UnicodeDecodeError):
        raise _Damaged() from None
    offset = _CHUNK_HEAD.size + clen + 8
    if data_len != len(body) - offset:
        raise _Damaged()
    budget.spend_bytes(size, "a chunk")
    compressed = memoryview(body)[offset:]
    if compression == "zstd":
        stream: _Reader = zstandard.ZstdDecompressor().stream_reader(compressed)
    elif compression == "":
        stream = _Bytes(compressed)
    else:
        raise _Damaged()
    yield ChunkInfo(compression, data_len, size)
    got, check = 0, 0
    try:
        while got < size:
            head = _read_exact(stream, _HEAD.size)
            opcode, length = _HEAD.unpack(head)
            if length > size - got - _HEAD.size:
                raise _Damaged()
            data = _read_exact(stream, length)
            got += _HEAD.size + length
            if crc:
                check = zlib.crc32(data, zlib.crc32(head, check))
            budget.spend_record()
            record = _parse(opcode, data, top=False)
            if record is not None:
                yield record
        if stream.read(1) or (crc and check != crc):
            raise _Damaged()
    except zstandard.ZstdError:
        raise _Damaged() from None


class _Reader(Protocol):
    def read(self, n: int) -> bytes: ...


def _read_exact(stream: _Reader, n: int) -> bytes:
    """``n`` bytes of a decompressing stream (which may hand them out in pieces), or damage."""
    data = stream.read(n)
    while len(data) < n:
        more = stream.read(n - len(data))
        if not more:
            raise _Damaged()
        data += more
    return data


class _Bytes:
    """The ``read`` of a byte string (a memoryview slice), for the mcap record parsers."""

    def __init__(self, data: bytes | memoryview) -> None:
        self._data = data
        self._at = 0

    def read(self, n: int) -> bytes:
        out = bytes(self._data[self._at : self._at + n])
        self._at += len(out)
        return out
