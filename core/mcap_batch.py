"""Many messages of one channel into an mcap ``Writer`` at once: the Message records, the chunk's message index and
the file's statistics exactly as ``Writer.add_message`` makes them one by one — the same bytes in the file
(tests/test_mcap_batch.py) — for about a microsecond a message instead of thirteen.

mcap's writer is pure Python and has no batch call: each ``add_message`` builds a record object and packs its
fields one ``struct.pack`` at a time. Here the fixed part of every record (opcode, length, channel, sequence, the two
times: 31 bytes) is one numpy structured array per batch, joined with the message bodies, and written into the
writer's open chunk with its index entries; the chunk is finished where ``add_message`` would have finished it.
That uses the writer's private chunk builder and statistics (name-mangled attributes of mcap 1.x, pinned in
pyproject); where a release lacks them, ``add_messages`` falls back to ``add_message`` — slower, never different.
"""

from __future__ import annotations

import functools

import numpy as np

MESSAGE_OPCODE = 0x05
RECORD_HEAD = np.dtype([("opcode", "u1"), ("length", "<u8"), ("channel_id", "<u2"), ("sequence", "<u4"),
                        ("log_time", "<u8"), ("publish_time", "<u8")])  # packed: 31 bytes, as Message.write
HEAD_BYTES = RECORD_HEAD.itemsize
BODY_HEAD_BYTES = HEAD_BYTES - 9  # the record's length counts what follows opcode and length


@functools.cache
def packed_message_index_class():
    """``MessageIndex`` whose ``write`` packs its (time, offset) pairs in one numpy call instead of two
    ``struct.pack`` calls a message: the same record."""
    from mcap.records import MessageIndex

    class PackedMessageIndex(MessageIndex):
        def write(self, stream) -> None:
            from mcap.opcode import Opcode

            stream.start_record(Opcode.MESSAGE_INDEX)
            stream.write2(self.channel_id)
            stream.write4(len(self.records) * 16)
            stream.write(np.asarray(self.records, "<u8").reshape(-1).tobytes())
            stream.finish_record()

    return PackedMessageIndex


class BatchWriter:
    """``add_messages`` for one ``mcap.writer.Writer`` (chunked: the project's writers always are)."""

    def __init__(self, writer):
        self.writer = writer
        try:
            self._builder = writer._Writer__chunk_builder
            self._statistics = writer._Writer__statistics
            self._chunk_size = writer._Writer__chunk_size
            self._maybe_finish_chunk = writer._Writer__maybe_finalize_chunk
            self._builder.record_writer, self._builder.message_indices  # noqa: B018 — present, or the fallback
        except AttributeError:
            self._builder = None

    @property
    def batched(self) -> bool:
        """False where this mcap release lacks what the batch path uses (then it is ``add_message`` per message)."""
        return self._builder is not None

    def add_messages(self, channel_id: int, log_times_ns: list[int], bodies: list[bytes]) -> None:
        """Messages of ``channel_id`` (publish time = log time, sequence 0, as the project writes them)."""
        if not bodies:
            return
        if self._builder is None:
            for stamp, body in zip(log_times_ns, bodies):
                self.writer.add_message(channel_id, stamp, body, stamp)
            return
        lengths = np.fromiter(map(len, bodies), np.int64, len(bodies))
        record_bytes = HEAD_BYTES + lengths
        start = 0
        while start < len(bodies):
            # add_message finishes the chunk after the first message that takes it past chunk_size: cut the batch there
            filled = self._builder.count + np.cumsum(record_bytes[start:])
            past = np.flatnonzero(filled > self._chunk_size)
            stop = start + int(past[0]) + 1 if len(past) else len(bodies)
            self._append(channel_id, log_times_ns[start:stop], bodies[start:stop], lengths[start:stop])
            self._maybe_finish_chunk()
            start = stop

    def _append(self, channel_id: int, stamps: list[int], bodies: list[bytes], lengths: np.ndarray) -> None:
        builder, statistics, n = self._builder, self._statistics, len(bodies)
        heads = np.zeros(n, RECORD_HEAD)
        heads["opcode"] = MESSAGE_OPCODE
        heads["length"] = BODY_HEAD_BYTES + lengths
        heads["channel_id"] = channel_id
        heads["log_time"] = heads["publish_time"] = stamps
        packed = heads.tobytes()
        parts: list = [None] * (2 * n)
        parts[0::2] = [packed[k:k + HEAD_BYTES] for k in range(0, n * HEAD_BYTES, HEAD_BYTES)]
        parts[1::2] = bodies
        offsets = builder.count + np.concatenate(([0], np.cumsum(HEAD_BYTES + lengths)[:-1]))
        earliest, latest = min(stamps), max(stamps)
        builder.message_start_time = earliest if builder.num_messages == 0 else min(builder.message_start_time, earliest)
        builder.message_end_time = max(builder.message_end_time, latest)
        index = builder.message_indices.get(channel_id)
        packed_index = packed_message_index_class()
        if type(index) is not packed_index:  # none yet, or add_message's (a single message came first)
            index = builder.message_indices[channel_id] = packed_index(channel_id, index.records if index else [])
        index.records.extend(zip(stamps, offsets.tolist()))
        builder.num_messages += n
        builder.record_writer.write(b"".join(parts))
        statistics.message_start_time = (earliest if statistics.message_count == 0
                                         else min(statistics.message_start_time, earliest))
        statistics.message_end_time = max(statistics.message_end_time, latest)
        statistics.channel_message_counts[channel_id] += n
        statistics.message_count += n
