"""Start-up recovery of episode files a crash left without summary and footer.

An unfinished file ends without the closing magic. Its records are read in
order with the ``mcap`` stream reader (what ``NonSeekingReader`` uses),
keeping every schema, channel, metadata record and message before the cut
(a torn last chunk is dropped), and rewritten into a new indexed file that
replaces the original; the original is kept beside it as ``*.mcap.partial``.

A file with nothing to recover (empty, the magic alone, not MCAP at all:
what a crash at the very start of an episode leaves) is quarantined
instead: renamed aside to ``*.mcap.quarantined``, so no later start trips
over it, and reported. Either report reads as one sentence (``str()``).
"""
from __future__ import annotations

import os
from dataclasses import dataclass
from pathlib import Path

from mcap.records import Channel, DataEnd, Footer, Header, Message, Metadata, Schema
from mcap.stream_reader import StreamReader

from recorder.mcap_file import MAGIC, BlockMcapWriter

PARTIAL_SUFFIX = ".partial"
QUARANTINE_SUFFIX = ".quarantined"
_CHUNK_BYTES = 4 * 1024 * 1024


class RecoveryError(RuntimeError):
    """An episode file that cannot be recovered (not MCAP, no header)."""


@dataclass(frozen=True)
class RecoveryReport:
    path: Path  # the recovered, indexed file (same name as the unfinished one)
    partial_path: Path  # the original bytes, kept
    messages: int
    metadata_records: int
    first_log_time_ns: int | None
    last_log_time_ns: int | None
    truncated_bytes: int  # bytes after the last complete record
    stop_reason: str

    def __str__(self) -> str:
        span = ""
        if self.first_log_time_ns is not None and self.last_log_time_ns is not None:
            span = f" over {(self.last_log_time_ns - self.first_log_time_ns) * 1e-9:.2f} s"
        return (f"recovered the unfinished recording {self.path}: {self.messages} messages{span} kept, "
                f"{self.truncated_bytes} bytes after the last complete record dropped ({self.stop_reason}); "
                f"the original bytes are kept in {self.partial_path.name}")


@dataclass(frozen=True)
class QuarantineReport:
    path: Path  # where the file was
    quarantined_path: Path  # where it is now
    size_bytes: int
    reason: str

    def __str__(self) -> str:
        return (f"quarantined the recording {self.path} ({self.size_bytes} bytes, {self.reason}): "
                f"nothing to recover, renamed to {self.quarantined_path.name}")


def is_unfinished(path: str | Path) -> bool:
    """True when the file does not end with MCAP's closing magic (no footer was written)."""
    p = Path(path)
    size = p.stat().st_size
    if size < 2 * len(MAGIC):
        return True
    with open(p, "rb") as f:
        f.seek(size - len(MAGIC))
        return f.read() != MAGIC


def find_unfinished(data_dir: str | Path) -> list[Path]:
    """Episode files under ``data_dir`` (recursively) that have no footer."""
    return sorted(p for p in Path(data_dir).rglob("*.mcap") if p.is_file() and is_unfinished(p))


class _CountingFile:
    """A read-only wrapper that remembers how far the reader consumed the file."""

    def __init__(self, f):
        self._f = f
        self.position = 0

    def read(self, n: int = -1) -> bytes:
        data = self._f.read(n)
        self.position += len(data)
        return data


def recover(path: str | Path) -> RecoveryReport:
    """Rewrite an unfinished episode file into a valid, indexed one; returns what it holds."""
    src = Path(path)
    partial = src.with_name(src.name + PARTIAL_SUFFIX)
    tmp = src.with_name(src.name + ".recovering")
    total = src.stat().st_size
    messages = metadata_records = 0
    first_t = last_t = None
    stop_reason = "end of file"
    good_bytes = 0
    with open(src, "rb") as f_in, open(tmp, "wb") as f_out:
        counting = _CountingFile(f_in)
        records = iter(StreamReader(counting, skip_magic=False, validate_crcs=True).records)
        writer: BlockMcapWriter | None = None
        schema_ids: dict[int, int] = {}
        channel_ids: dict[int, int] = {}
        while True:
            try:
                record = next(records)
            except StopIteration:
                break
            except Exception as error:  # noqa: BLE001 - whatever the parser trips on marks the cut
                stop_reason = f"truncated: {type(error).__name__}: {error}"
                break
            if isinstance(record, Header):
                writer = BlockMcapWriter(f_out, profile=record.profile, library=record.library)
            elif writer is None:
                break
            elif isinstance(record, Schema):
                schema_ids[record.id] = writer.register_schema(record.name, record.encoding, record.data)
            elif isinstance(record, Channel):
                channel_ids[record.id] = writer.register_channel(
                    record.topic, record.message_encoding, schema_ids.get(record.schema_id, 0), dict(record.metadata)
                )
            elif isinstance(record, Message):
                writer.add_message(channel_ids[record.channel_id], record.log_time, record.data, record.sequence)
                messages += 1
                if writer.open_chunk_bytes >= _CHUNK_BYTES:
                    writer.flush()
                first_t = record.log_time if first_t is None else min(first_t, record.log_time)
                last_t = record.log_time if last_t is None else max(last_t, record.log_time)
            elif isinstance(record, Metadata):
                writer.add_metadata(record.name, dict(record.metadata))
                metadata_records += 1
            elif isinstance(record, (DataEnd, Footer)):
                stop_reason = "complete data section"
                break
            good_bytes = counting.position
        if writer is None:
            tmp.unlink(missing_ok=True)
            raise RecoveryError(f"{src}: not an MCAP file or no complete header")
        writer.add_metadata("recovery", {"source_bytes": str(total), "kept_bytes": str(good_bytes), "reason": stop_reason})
        writer.finish()
        f_out.flush()
        os.fsync(f_out.fileno())
    os.replace(src, partial)
    os.replace(tmp, src)
    return RecoveryReport(src, partial, messages, metadata_records, first_t, last_t, total - good_bytes, stop_reason)


def quarantine(path: str | Path, reason: str) -> QuarantineReport:
    """Rename a file with nothing to recover aside (``*.mcap.quarantined``, numbered if taken)."""
    src = Path(path)
    size = src.stat().st_size
    dest = src.with_name(src.name + QUARANTINE_SUFFIX)
    n = 1
    while dest.exists():
        n += 1
        dest = src.with_name(f"{src.name}{QUARANTINE_SUFFIX}.{n}")
    os.replace(src, dest)
    return QuarantineReport(src, dest, size, reason)


def recover_all(data_dir: str | Path, store=None) -> list[RecoveryReport | QuarantineReport]:
    """Recover every unfinished file under ``data_dir`` (store episode 'recovered'),
    or quarantine it when there is nothing to recover (store episode 'failed')."""
    reports = []
    for path in find_unfinished(data_dir):
        try:
            report = recover(path)
        except RecoveryError as exc:
            report = quarantine(path, str(exc).removeprefix(f"{path}: "))
        reports.append(report)
        if store is not None:
            row = store.find_episode_by_path(path)
            if row is not None:
                store.finish_episode(row.id, "recovered" if isinstance(report, RecoveryReport) else "failed")
    return reports
