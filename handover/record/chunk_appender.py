"""Appending the episode log's 500 Hz messages straight into the MCAP writer's open chunk.

``Writer.add_message`` costs about 9 us a message (a record object, a field-by-field record
builder, two seeks): for the four 500 Hz topics, the recorder's largest cost.
:class:`ChunkAppender` writes the same bytes with one ``struct`` pack and keeps the same chunk
index and statistics, so the file is byte-identical (a test compares the two).
"""

from __future__ import annotations

import struct

from mcap.records import MessageIndex
from mcap.writer import Writer

#: An MCAP message record's fixed part: opcode, record length, channel id, sequence,
#: log time, publish time (the spec's little-endian layout; the data follows).
_MESSAGE_RECORD = struct.Struct("<BQHIQQ")
_MESSAGE_OPCODE = 0x05
_MESSAGE_FIXED_B = 22  # channel id + sequence + two times


class ChunkAppender:
    """Appends messages straight into ``writer``'s open chunk (see the module docstring).

    It reaches into the writer's private state (mcap 1.x); when that is not there,
    ``available`` is False and the recorder uses ``add_message``.
    """

    def __init__(self, writer: Writer) -> None:
        self._writer = writer
        self._chunk = getattr(writer, "_Writer__chunk_builder", None)
        self._stats = getattr(writer, "_Writer__statistics", None)
        self._finalize = getattr(writer, "_Writer__maybe_finalize_chunk", None)
        builder = getattr(self._chunk, "record_writer", None)
        self.available = (
            self._chunk is not None
            and self._stats is not None
            and callable(self._finalize)
            and hasattr(builder, "_buffer")
            and hasattr(self._chunk, "message_indices")
            and hasattr(self._stats, "channel_message_counts")
        )

    def add(self, channel_id: int, time_ns: int, sequence: int, data: bytes) -> None:
        """One message, log and publish time ``time_ns``; call :meth:`flush` after each."""
        chunk, stats = self._chunk, self._stats
        assert chunk is not None and stats is not None
        buffer = chunk.record_writer._buffer
        offset = buffer.tell()
        buffer.write(
            _MESSAGE_RECORD.pack(
                _MESSAGE_OPCODE,
                _MESSAGE_FIXED_B + len(data),
                channel_id,
                sequence,
                time_ns,
                time_ns,
            )
        )
        buffer.write(data)
        index = chunk.message_indices.get(channel_id)
        if not index:
            index = chunk.message_indices[channel_id] = MessageIndex(channel_id, [])
        index.records.append((time_ns, offset))
        if chunk.num_messages == 0:
            chunk.message_start_time = time_ns
        else:
            chunk.message_start_time = min(chunk.message_start_time, time_ns)
        chunk.message_end_time = max(chunk.message_end_time, time_ns)
        chunk.num_messages += 1
        if stats.message_count == 0:
            stats.message_start_time = time_ns
        else:
            stats.message_start_time = min(time_ns, stats.message_start_time)
        stats.message_end_time = max(time_ns, stats.message_end_time)
        stats.channel_message_counts[channel_id] += 1
        stats.message_count += 1

    def flush(self) -> None:
        """Close the chunk when it has grown past the writer's chunk size (as mcap does)."""
        assert self._finalize is not None
        self._finalize()
