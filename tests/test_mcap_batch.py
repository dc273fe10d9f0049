"""core/mcap_batch.py against mcap's own writer: the same messages added as batches and one by one must give the same
file, byte for byte — records, chunk boundaries, message indexes, statistics and summary — and the file reads back."""

from __future__ import annotations

import io

import numpy as np
import pytest

pytest.importorskip("mcap")

from imuedge.core.mcap_batch import BatchWriter  # noqa: E402


def _file(batched: bool, batches, chunk_size: int) -> bytes:
    from mcap.writer import CompressionType, Writer

    out = io.BytesIO()
    writer = Writer(out, chunk_size=chunk_size, compression=CompressionType.ZSTD)
    writer.start(profile="", library="test")
    schema = writer.register_schema("s", "jsonschema", b"{}")
    channels = [writer.register_channel(f"/t{i}", "json", schema) for i in range(2)]
    batch = BatchWriter(writer)
    assert batch.batched
    for k, (channel, stamps, bodies) in enumerate(batches):
        if k % 3 == 2:  # single messages between batches (the health topic) go through add_message either way
            writer.add_message(channels[0], stamps[0], b'{"single": true}', stamps[0])
        if batched:
            batch.add_messages(channels[channel], stamps, bodies)
        else:
            for stamp, body in zip(stamps, bodies):
                writer.add_message(channels[channel], stamp, body, stamp)
    writer.finish()
    return out.getvalue()


@pytest.mark.parametrize("chunk_size", [300, 4096, 1 << 20])
def test_batches_write_the_file_add_message_writes(chunk_size):
    from mcap.reader import make_reader

    rng = np.random.default_rng(3)
    batches, t = [], 1_000
    for k in range(40):
        n = int(rng.integers(1, 120))
        stamps = (t + np.cumsum(rng.integers(0, 3_000_000, n))).tolist()
        if k == 7:
            stamps = stamps[::-1]  # out of order within a batch: start and end times are min and max, as one by one
        t = max(stamps)
        bodies = [b'{"x":%d,"pad":"%s"}' % (i, b"z" * int(rng.integers(0, 200))) for i in range(n)]
        batches.append((k % 2, stamps, bodies))
    one_by_one, batched = _file(False, batches, chunk_size), _file(True, batches, chunk_size)
    assert batched == one_by_one
    reader = make_reader(io.BytesIO(batched))
    summary = reader.get_summary()
    assert summary.statistics.message_count == sum(len(b[2]) for b in batches) + len(batches) // 3
    assert len(summary.chunk_indexes) > (1 if chunk_size < 1 << 20 else 0)
    written = [body for k, (_, _, bodies) in enumerate(batches) for body in ([b'{"single": true}'] if k % 3 == 2 else []) + bodies]
    assert [m.data for _, _, m in reader.iter_messages(log_time_order=False)] == written


def test_a_writer_without_the_private_chunk_builder_gets_add_message_per_message():
    """An mcap release whose Writer lacks what the batch path uses: every message still goes in, one by one."""
    class Writer:
        def __init__(self):
            self.added = []

        def add_message(self, channel_id, log_time, data, publish_time):
            self.added.append((channel_id, log_time, data, publish_time))

    writer = Writer()
    batch = BatchWriter(writer)
    assert not batch.batched
    batch.add_messages(3, [10, 20], [b"a", b"b"])
    assert writer.added == [(3, 10, b"a", 10), (3, 20, b"b", 20)]
