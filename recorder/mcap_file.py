"""A chunked, indexed MCAP writer that takes whole blocks of fixed-size messages.

``mcap.writer.Writer`` spends ~3-7 us of Python per message; at 1 kHz with a
dozen streams that is most of the recorder's budget. Here a block of N
messages of one channel becomes N Message records in one numpy operation,
and its Message Index entries likewise. Everything else (header, schemas,
channels, metadata, chunk, chunk index, statistics, summary offsets,
footer) is serialised by the record classes of the ``mcap`` package, so the
file is what ``mcap`` readers expect (MCAP spec, format version 0).

Schemas, channels and metadata go to the data section as they are
registered, outside chunks, so a file cut anywhere still declares them
before its first message. Messages gather in an open chunk until
:meth:`flush` writes it (compressed) with its message indexes.
"""
from __future__ import annotations

import struct
import zlib
from collections import defaultdict
from typing import BinaryIO

import numpy as np
from mcap.data_stream import RecordBuilder
from mcap.opcode import Opcode
from mcap.records import (
    Channel,
    Chunk,
    ChunkIndex,
    DataEnd,
    Footer,
    Header,
    McapRecord,
    Metadata,
    MetadataIndex,
    Schema,
    Statistics,
    SummaryOffset,
)

try:
    import zstandard
except ImportError:  # the mcap package's zstd support is optional too
    zstandard = None

MAGIC = b"\x89MCAP0\r\n"
_MESSAGE_HEADER = np.dtype(
    [("opcode", "u1"), ("length", "<u8"), ("channel_id", "<u2"), ("sequence", "<u4"), ("log_time", "<u8"), ("publish_time", "<u8")]
)  # 31 bytes, packed
_MESSAGE_FIELDS_BYTES = 2 + 4 + 8 + 8


class McapFileError(RuntimeError):
    """Bad use of the block writer (unknown channel, wrong block shape, finished file)."""


class BlockMcapWriter:
    """Writes an MCAP file to an open binary stream; :meth:`finish` adds the summary and footer."""

    def __init__(self, stream: BinaryIO, profile: str, library: str, compression: str = "zstd", level: int = 1):
        if compression not in ("zstd", ""):
            raise McapFileError(f"unsupported chunk compression {compression!r} (use 'zstd' or '')")
        if compression == "zstd" and zstandard is None:
            raise McapFileError("zstd chunk compression needs the zstandard package")
        self._stream = stream
        self._compression = compression
        self._compressor = zstandard.ZstdCompressor(level=level) if compression else None
        self._offset = 0
        self._schemas: dict[int, Schema] = {}
        self._channels: dict[int, Channel] = {}
        self._chunk_indexes: list[ChunkIndex] = []
        self._metadata_indexes: list[MetadataIndex] = []
        self._channel_counts: dict[int, int] = defaultdict(int)
        self._message_count = 0
        self._start_time: int | None = None
        self._end_time = 0
        self._finished = False
        self._templates: dict[tuple[int, int], np.ndarray] = {}
        self._reset_chunk()
        self._write_raw(MAGIC)
        self._write_records(Header(profile=profile, library=library))

    # --- low level -------------------------------------------------------
    def _write_raw(self, data: bytes) -> None:
        self._stream.write(data)
        self._offset += len(data)

    def _write_records(self, *records: McapRecord) -> int:
        start = self._offset
        self._write_raw(_serialise(list(records)))
        return start

    def _check_open(self) -> None:
        if self._finished:
            raise McapFileError("the MCAP file is already finished")

    def _reset_chunk(self) -> None:
        self._blocks: list[bytes] = []
        self._chunk_size = 0
        self._index_times: dict[int, list[np.ndarray]] = defaultdict(list)
        self._index_offsets: dict[int, list[np.ndarray]] = defaultdict(list)
        self._chunk_start_time: int | None = None
        self._chunk_end_time = 0

    # --- declarations ----------------------------------------------------
    def register_schema(self, name: str, encoding: str, data: bytes) -> int:
        self._check_open()
        schema = Schema(id=len(self._schemas) + 1, name=name, encoding=encoding, data=data)
        self._schemas[schema.id] = schema
        self._write_records(schema)
        return schema.id

    def register_channel(self, topic: str, message_encoding: str, schema_id: int, metadata: dict[str, str] | None = None) -> int:
        self._check_open()
        if schema_id and schema_id not in self._schemas:
            raise McapFileError(f"channel {topic} refers to unknown schema id {schema_id}")
        channel = Channel(
            id=len(self._channels) + 1, topic=topic, message_encoding=message_encoding, schema_id=schema_id, metadata=metadata or {}
        )
        self._channels[channel.id] = channel
        self._write_records(channel)
        return channel.id

    def add_metadata(self, name: str, values: dict[str, str]) -> None:
        self._check_open()
        builder = RecordBuilder()
        Metadata(name=name, metadata=values).write(builder)
        data = builder.end()
        self._metadata_indexes.append(MetadataIndex(offset=self._offset, length=len(data), name=name))
        self._write_raw(data)

    # --- messages --------------------------------------------------------
    def add_message_block(self, channel_id: int, log_time_ns: np.ndarray, sequence: np.ndarray, payloads: np.ndarray) -> None:
        """N messages of one channel: ``payloads`` is uint8 (N, L), one fixed-size message per row.

        Publish time equals log time.
        """
        self._check_open()
        if channel_id not in self._channels:
            raise McapFileError(f"unknown channel id {channel_id}")
        payloads = np.ascontiguousarray(payloads, dtype=np.uint8)
        if payloads.ndim != 2 or len(log_time_ns) != len(payloads) or len(sequence) != len(payloads):
            raise McapFileError("a message block needs payloads (N, L) and N log times and sequences")
        n, size = payloads.shape
        if n == 0:
            return
        times = np.asarray(log_time_ns, dtype=np.uint64)
        block = self._block_template(channel_id, size, n)
        block["sequence"] = np.asarray(sequence, dtype=np.uint64) & np.uint64(0xFFFFFFFF)
        block["log_time"] = times
        block["publish_time"] = times
        block["data"] = payloads
        record_size = block.dtype.itemsize
        self._append(channel_id, times, self._chunk_size + np.arange(n, dtype=np.uint64) * np.uint64(record_size), block.tobytes())

    def _block_template(self, channel_id: int, size: int, n: int) -> np.ndarray:
        """N Message records of one channel with the constant fields filled (cached per shape)."""
        key = (channel_id, size)
        cached = self._templates.get(key)
        if cached is None or len(cached) < n:
            dtype = np.dtype(_MESSAGE_HEADER.descr + [("data", "u1", (size,))])
            cached = np.zeros(max(n, 64), dtype=dtype)
            cached["opcode"] = Opcode.MESSAGE
            cached["length"] = _MESSAGE_FIELDS_BYTES + size
            cached["channel_id"] = channel_id
            self._templates[key] = cached
        return cached[:n].copy()

    def add_message(self, channel_id: int, log_time_ns: int, data: bytes, sequence: int = 0) -> None:
        """One message of any size (low-rate channels)."""
        self._check_open()
        if channel_id not in self._channels:
            raise McapFileError(f"unknown channel id {channel_id}")
        record = struct.pack("<BQHIQQ", Opcode.MESSAGE, _MESSAGE_FIELDS_BYTES + len(data), channel_id, sequence & 0xFFFFFFFF, log_time_ns, log_time_ns)
        self._append(channel_id, np.array([log_time_ns], dtype=np.uint64), np.array([self._chunk_size], dtype=np.uint64), record + data)

    def _append(self, channel_id: int, times: np.ndarray, offsets: np.ndarray, data: bytes) -> None:
        self._blocks.append(data)
        self._chunk_size += len(data)
        self._index_times[channel_id].append(times)
        self._index_offsets[channel_id].append(offsets)
        t_min, t_max = int(times.min()), int(times.max())
        self._chunk_start_time = t_min if self._chunk_start_time is None else min(self._chunk_start_time, t_min)
        self._chunk_end_time = max(self._chunk_end_time, t_max)
        self._channel_counts[channel_id] += len(times)
        self._message_count += len(times)

    @property
    def open_chunk_bytes(self) -> int:
        return self._chunk_size

    # --- chunks ----------------------------------------------------------
    def flush(self) -> None:
        """Write the open chunk and its message indexes, then flush the stream (no fsync)."""
        self._check_open()
        self._finish_chunk()
        self._stream.flush()

    def _finish_chunk(self) -> None:
        if not self._blocks:
            return
        data = b"".join(self._blocks)
        compressed = self._compressor.compress(data) if self._compressor else data
        chunk = Chunk(
            compression=self._compression,
            data=compressed,
            message_start_time=self._chunk_start_time,
            message_end_time=self._chunk_end_time,
            uncompressed_crc=zlib.crc32(data),
            uncompressed_size=len(data),
        )
        chunk_start = self._write_records(chunk)
        chunk_length = self._offset - chunk_start
        index_start = self._offset
        index_offsets = {}
        parts = []
        position = index_start
        for channel_id in sorted(self._index_times):
            record = _message_index_record(channel_id, np.concatenate(self._index_times[channel_id]), np.concatenate(self._index_offsets[channel_id]))
            index_offsets[channel_id] = position
            position += len(record)
            parts.append(record)
        self._write_raw(b"".join(parts))
        self._chunk_indexes.append(
            ChunkIndex(
                message_start_time=chunk.message_start_time,
                message_end_time=chunk.message_end_time,
                chunk_start_offset=chunk_start,
                chunk_length=chunk_length,
                message_index_offsets=index_offsets,
                message_index_length=self._offset - index_start,
                compression=chunk.compression,
                compressed_size=len(compressed),
                uncompressed_size=len(data),
            )
        )
        self._start_time = chunk.message_start_time if self._start_time is None else min(self._start_time, chunk.message_start_time)
        self._end_time = max(self._end_time, chunk.message_end_time)
        self._reset_chunk()

    # --- summary ---------------------------------------------------------
    def finish(self) -> None:
        """Write the last chunk, data end, summary, summary offsets, footer and closing magic."""
        self._check_open()
        self._finish_chunk()
        self._write_records(DataEnd(data_section_crc=0))
        summary_start = self._offset
        statistics = Statistics(
            message_count=self._message_count,
            schema_count=len(self._schemas),
            channel_count=len(self._channels),
            attachment_count=0,
            metadata_count=len(self._metadata_indexes),
            chunk_count=len(self._chunk_indexes),
            message_start_time=self._start_time or 0,
            message_end_time=self._end_time,
            channel_message_counts=dict(self._channel_counts),
        )
        groups = (
            (Opcode.SCHEMA, list(self._schemas.values())),
            (Opcode.CHANNEL, list(self._channels.values())),
            (Opcode.STATISTICS, [statistics]),
            (Opcode.CHUNK_INDEX, list(self._chunk_indexes)),
            (Opcode.METADATA_INDEX, list(self._metadata_indexes)),
        )
        summary = bytearray()
        offsets = []
        for opcode, records in groups:
            if not records:
                continue
            data = _serialise(records)
            offsets.append(SummaryOffset(group_opcode=opcode, group_start=summary_start + len(summary), group_length=len(data)))
            summary += data
        summary_offset_start = summary_start + len(summary)
        summary += _serialise(offsets)
        # The footer's CRC covers the summary section and the footer fields before the CRC.
        footer_fields = struct.pack("<BQQQ", Opcode.FOOTER, 8 + 8 + 4, summary_start, summary_offset_start)
        summary_crc = zlib.crc32(footer_fields, zlib.crc32(summary))
        self._write_raw(bytes(summary))
        self._write_records(Footer(summary_start=summary_start, summary_offset_start=summary_offset_start, summary_crc=summary_crc))
        self._write_raw(MAGIC)
        self._stream.flush()
        self._finished = True


def _serialise(records: list[McapRecord]) -> bytes:
    builder = RecordBuilder()
    for record in records:
        record.write(builder)
    return builder.end()


def _message_index_record(channel_id: int, times: np.ndarray, offsets: np.ndarray) -> bytes:
    order = np.argsort(times, kind="stable")
    pairs = np.empty((len(times), 2), dtype="<u8")
    pairs[:, 0] = times[order]
    pairs[:, 1] = offsets[order]
    body = pairs.tobytes()
    return struct.pack("<BQHI", Opcode.MESSAGE_INDEX, 2 + 4 + len(body), channel_id, len(body)) + body
