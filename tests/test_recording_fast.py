"""The recorder's own loop into the MCAP writer's chunk (``RecordingWriter._add_messages``) writes
the very bytes that ``mcap``'s ``Writer.add_message`` writes: statistics, chunks, indexes."""

from __future__ import annotations

from pathlib import Path

import pytest
from hypothesis import given, settings
from mcap.reader import make_reader

from etswarm.recorder.mcap_writer import RecordingWriter
from tests.strategies import recording_batches

pytestmark = pytest.mark.pure


def _write(path: Path, batches: list[list[tuple[str, int, int, int, int]]], fast: bool) -> bytes:
    writer = RecordingWriter(path, chunk_size=4096, fast=fast)
    assert writer._fast is fast  # the fast path is there to take with this mcap
    for k, batch in enumerate(batches):
        for topic, log_ns, publish_ns, seq, size in batch:
            writer.add(topic, "swarm", {"pad": "x" * size, "k": k}, log_ns, publish_ns, seq)
        writer.flush(full=k % 2 == 0)  # partial flushes keep the newest log time back
    writer.metadata("m", {"k": "v"})
    writer.close()
    return path.read_bytes()


@settings(max_examples=60, deadline=None)
@given(st_batches=recording_batches.map(lambda b: [b[: len(b) // 2], b[len(b) // 2 :]]))
def test_the_fast_path_writes_add_messages_bytes(
    tmp_path_factory: pytest.TempPathFactory, st_batches: list[list[tuple[str, int, int, int, int]]]
) -> None:
    """Any messages, flushed fully and partly, chunks split past their size: the same file."""
    folder = tmp_path_factory.mktemp("fast")
    fast = _write(folder / "fast.mcap", st_batches, fast=True)
    slow = _write(folder / "slow.mcap", st_batches, fast=False)
    assert fast == slow


def test_a_fast_recording_reads_back_in_order(tmp_path: Path) -> None:
    """The mcap reader takes the file: every message, in log-time order, with its indexes."""
    batch = [("/a", t, 10 * t, t, 100) for t in (5, 1, 3, 3, 2)] + [("/b", 4, 0, 9, 5000)]
    _write(tmp_path / "r.mcap", [batch], fast=True)
    with (tmp_path / "r.mcap").open("rb") as f:
        reader = make_reader(f)
        times = [m.log_time for _, _, m in reader.iter_messages(log_time_order=True)]
        stats = reader.get_summary().statistics  # type: ignore[union-attr]
    assert times == [1, 2, 3, 3, 4, 5] and stats is not None and stats.message_count == 6
