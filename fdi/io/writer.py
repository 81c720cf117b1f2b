"""Chunked, indexed MCAP writing with the per-step bulk encoded by numpy.

File layout (MCAP spec): magic, Header, Schema and Channel records, zstd Chunks
each followed by its MessageIndex records, Metadata records, DataEnd (with the
data-section CRC), then the summary section (Schemas, Channels, Statistics,
ChunkIndexes, MetadataIndexes, SummaryOffsets), the Footer (with the summary
CRC) and the magic again. The file is written as ``<name>.partial`` and renamed
over ``<name>`` (``os.replace``, after an ``fsync``) only once complete; on any
failure the partial file is removed, and an ``OSError`` (a full disk, a
file-size limit) is raised as one :class:`~fdi.errors.OutputError` line.
"""

from __future__ import annotations

import functools
import os
import struct
import zlib
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from types import TracebackType
from typing import BinaryIO

import numpy as np
import zstandard

from fdi._output import output_error, sync_folder
from fdi.errors import LogFormatError
from fdi.io import _records
from fdi.io._chunk_records import message_indexes, message_records, step_buffer, step_indexes
from fdi.io.encode import MESSAGE_HEADER, ChannelData, StepLayout, step_layout
from fdi.io.foreign import ForeignSchema
from fdi.io.schema import MessageSpec

__all__ = ["DEFAULT_CHUNK_BYTES", "DEFAULT_ZSTD_LEVEL", "MAGIC", "McapWriter"]

#: The 8 bytes that open and close every MCAP file.
MAGIC = b"\x89MCAP0\r\n"
#: Target uncompressed size of one chunk (bytes).
DEFAULT_CHUNK_BYTES = 1 << 20
#: zstd level of the chunks. zstd's fast mode (negative levels) compresses run data
#: (noisy float64) about 1.5x faster than level 1 for about 10 % more bytes, and
#: decompresses faster too; compression dominates the cost of writing a log.
DEFAULT_ZSTD_LEVEL = -3

_CHUNK_HEAD = struct.Struct("<BQQQQI")  # opcode, length, start, end, uncompressed size, crc


@dataclass(frozen=True)
class _Channel:
    id: int
    schema_id: int
    widths: tuple[int, ...] | None


@functools.lru_cache(maxsize=256)
def _schema_record(schema_id: int, message: MessageSpec | ForeignSchema) -> bytes:
    encoding = message.encoding if isinstance(message, ForeignSchema) else "protobuf"
    return _records.schema(schema_id, message.full_name, encoding, message.descriptor_set())


@functools.lru_cache(maxsize=1024)
def _channel_record(
    channel_id: int,
    schema_id: int,
    topic: str,
    widths: tuple[int, ...] | None,
    message_encoding: str = "protobuf",
) -> bytes:
    meta = {"fdi.layout": "variable" if widths is None else "fixed"}
    if widths is not None:
        meta["fdi.widths"] = ",".join(map(str, widths))
    return _records.channel(channel_id, schema_id, topic, message_encoding, meta)


class McapWriter:
    """Writes one MCAP file; use as a context manager.

    Example:
        >>> with McapWriter(path) as w:  # doctest: +SKIP
        ...     w.write_steps(log_time, [ChannelData("/torque", TORQUE, {...})])
        ...     w.add_metadata("pin-fdi", {"name": "run"})

    Args:
        path: Final file name; ``<path>.partial`` holds the file until :meth:`close`.
        chunk_bytes: Target uncompressed bytes per chunk.
        zstd_level: zstd compression level of the chunks.
        library: Header ``library`` string.
    """

    def __init__(
        self,
        path: str | os.PathLike[str],
        *,
        chunk_bytes: int = DEFAULT_CHUNK_BYTES,
        zstd_level: int = DEFAULT_ZSTD_LEVEL,
        library: str = "pin-fdi",
    ) -> None:
        if chunk_bytes < 1:
            raise LogFormatError(f"chunk_bytes must be >= 1, got {chunk_bytes}")
        self.path = Path(path)
        self.partial = self.path.with_name(self.path.name + ".partial")
        self._chunk_bytes = int(chunk_bytes)
        self._zstd = zstandard.ZstdCompressor(level=zstd_level)
        self._library = library
        self._file: BinaryIO | None = None
        self._pos = 0
        self._crc = 0
        self._schemas: dict[str, tuple[int, bytes]] = {}  # full name -> id, record
        self._channels: dict[str, _Channel] = {}
        self._channel_records: list[bytes] = []
        self._counts: dict[int, int] = {}
        self._chunk_indexes: list[bytes] = []
        self._metadata_indexes: list[bytes] = []
        self._start_time: int | None = None
        self._end_time = 0

    # -- lifecycle -------------------------------------------------------------------------
    def __enter__(self) -> McapWriter:
        self.open()
        return self

    def __exit__(
        self,
        exc_type: type[BaseException] | None,
        exc: BaseException | None,
        tb: TracebackType | None,
    ) -> None:
        if exc_type is None:
            self.close()
        else:
            self.abort()
            if isinstance(exc, OSError):  # a full disk, a file-size limit: one line
                raise output_error(exc, self.path) from exc

    def open(self) -> None:
        """Create ``<path>.partial`` and write the magic and the Header record."""
        if self._file is not None:
            raise LogFormatError(f"{self.partial}: already open")
        try:
            self._file = open(self.partial, "wb")
        except OSError as e:
            raise output_error(e, self.path, f"create {self.partial.name}") from e
        try:
            self._write(MAGIC)
            self._write(_records.header("", self._library))
        except OSError as e:
            self.abort()
            raise output_error(e, self.path) from e

    def close(self) -> Path:
        """Write DataEnd, the summary and the footer; rename the partial file to ``path``.

        Returns:
            The final path.
        """
        f = self._require_open()
        try:
            self._write(_records.data_end(self._crc))
            self._write_summary()
            f.flush()
            os.fsync(f.fileno())  # the bytes are on the disk before the name is
            f.close()
            os.replace(self.partial, self.path)
            sync_folder(self.path.parent)
        except OSError as e:
            self.abort()
            raise output_error(e, self.path) from e
        except BaseException:
            self.abort()
            raise
        self._file = None
        return self.path

    def abort(self) -> None:
        """Close and delete the partial file (nothing is left at ``path``)."""
        f, self._file = self._file, None
        try:
            if f is not None:
                f.close()  # flushing the buffer may fail on a full disk: the file goes anyway
        except OSError:
            pass
        finally:
            try:
                self.partial.unlink(missing_ok=True)
            except OSError:
                pass

    # -- schemas and channels --------------------------------------------------------------
    def channel_id(
        self,
        topic: str,
        message: MessageSpec | ForeignSchema,
        widths: Sequence[int] | None = None,
    ) -> int:
        """Register (once) the channel ``topic`` carrying ``message`` and return its id.

        Fixed-size channels record their field widths in the channel metadata
        (``"fdi.widths"``, comma-separated, 0 for a ``double``) so that readers
        can lay out the records without parsing a message.
        """
        self._require_open()
        widths_t = None if widths is None else tuple(int(w) for w in widths)
        known = self._channels.get(topic)
        if known is not None:
            if self._schemas[message.full_name][0] != known.schema_id or known.widths != widths_t:
                raise LogFormatError(
                    f"{self.path}: channel {topic} was registered with another message or widths"
                )
            return known.id
        if message.full_name not in self._schemas:
            sid = len(self._schemas) + 1
            record = _schema_record(sid, message)
            self._schemas[message.full_name] = (sid, record)
            self._write(record)
        schema_id = self._schemas[message.full_name][0]
        cid = len(self._channels) + 1
        encoding = message.message_encoding if isinstance(message, ForeignSchema) else "protobuf"
        record = _channel_record(cid, schema_id, topic, widths_t, encoding)
        self._channels[topic] = _Channel(cid, schema_id, widths_t)
        self._channel_records.append(record)
        self._counts[cid] = 0
        self._write(record)
        return cid

    # -- messages --------------------------------------------------------------------------
    def write_steps(self, log_time: np.ndarray, channels: Sequence[ChannelData]) -> None:
        """Write one message per step on each fixed-size channel, in zstd chunks.

        May be called again with the next steps of the same channels; sequence
        numbers continue.

        Args:
            log_time: Log time of each step, ns, ``(n,)`` non-decreasing.
            channels: Channels whose arrays all have ``n`` rows.
        """
        self._require_open()
        log_time = np.asarray(log_time, dtype=np.uint64)
        n = log_time.shape[0]
        for c in channels:
            if c.n != n:
                raise LogFormatError(f"channel {c.topic}: {c.n} messages for {n} log times")
        if n > 1 and np.any(log_time[1:] < log_time[:-1]):
            raise LogFormatError(f"{self.path}: log times must be non-decreasing")
        ids = [self.channel_id(c.topic, c.message, c.widths) for c in channels]
        if n == 0 or not channels:
            return
        layout: StepLayout = step_layout(
            tuple((i, c.message, c.widths) for i, c in zip(ids, channels, strict=True))
        )
        per_chunk = max(1, min(n, self._chunk_bytes // layout.itemsize))
        buffer, views = step_buffer(layout, per_chunk)
        counter = np.arange(per_chunk, dtype=np.uint32)
        for start in range(0, n, per_chunk):
            stop = min(n, start + per_chunk)
            m = stop - start
            t = log_time[start:stop]
            for cid, c, v in zip(ids, channels, views, strict=True):
                v["sequence"][:m] = counter[:m] + np.uint32(self._counts[cid])
                v["log_time"][:m] = t
                v["publish_time"][:m] = t
                for name, a in c.arrays.items():
                    v[name][:m] = a[start:stop]
            indexes = step_indexes(layout, m)
            indexes["entries"][:, :, 0] = t
            self._write_chunk(buffer[:m].view(np.uint8).data, t, indexes)
            for cid in ids:
                self._counts[cid] += m

    def write_messages(
        self,
        topic: str,
        message: MessageSpec | ForeignSchema,
        log_time: Sequence[int],
        payloads: Sequence[bytes],
    ) -> None:
        """Write a few variable-size messages (e.g. events) in chunks of their own.

        Args:
            topic: Channel topic.
            message: The protobuf message the payloads encode.
            log_time: Log time of each message, ns.
            payloads: Serialized messages.
        """
        cid = self.channel_id(topic, message)
        if len(log_time) != len(payloads):
            raise LogFormatError(
                f"channel {topic}: {len(payloads)} messages for {len(log_time)} log times"
            )
        n = len(payloads)
        if n == 0:
            return
        times = np.asarray(log_time, dtype=np.uint64)
        order = np.argsort(times, kind="stable")  # log-time order, ties as given
        times = times[order]
        data = [bytes(payloads[k]) for k in order.tolist()]
        sizes = np.array([len(d) for d in data], dtype=np.uint64) + np.uint64(MESSAGE_HEADER)
        ends = np.cumsum(sizes)  # each record's end in the messages' bytes
        first = self._counts[cid]
        self._counts[cid] += n
        i = 0
        while i < n:
            # a chunk takes messages while the bytes before each are under chunk_bytes
            base = int(ends[i - 1]) if i else 0
            j = min(n, int(np.searchsorted(ends, base + self._chunk_bytes, side="left")) + 1)
            records, starts = message_records(cid, first + i, times[i:j], data[i:j])
            indexes = message_indexes((cid,), starts[None, :])
            indexes["entries"][:, :, 0] = times[i:j]
            self._write_chunk(records.data, times[i:j], indexes)
            i = j

    def add_metadata(self, name: str, data: Mapping[str, str]) -> None:
        """Write a Metadata record (a named map of strings) and index it."""
        self._require_open()
        for k, v in data.items():
            if not isinstance(k, str) or not isinstance(v, str):
                raise LogFormatError(
                    f"{self.path}: metadata {name!r} entry {k!r} must map str to str, got "
                    f"{type(k).__name__} -> {type(v).__name__}"
                )
        record = _records.metadata(name, data)
        self._metadata_indexes.append(_records.metadata_index(self._pos, len(record), name))
        self._write(record)

    # -- internals -------------------------------------------------------------------------
    def _require_open(self) -> BinaryIO:
        if self._file is None:
            raise LogFormatError(f"{self.path}: the writer is not open")
        return self._file

    def _write(self, data: bytes | memoryview) -> None:
        self._require_open().write(data)
        self._pos += len(data)
        self._crc = zlib.crc32(data, self._crc)

    def _write_chunk(
        self, records: bytes | memoryview, log_time: np.ndarray, indexes: np.ndarray
    ) -> None:
        """Compress one chunk of Message records; write it and its MessageIndex records.

        Args:
            records: The chunk's Message records.
            log_time: Their log times, ns.
            indexes: Their MessageIndex records, one per channel, log times filled in
                (:func:`fdi.io._chunk_records.message_indexes`).
        """
        start, end = int(log_time.min()), int(log_time.max())
        compressed = self._zstd.compress(records)
        crc = zlib.crc32(records)
        body = 8 + 8 + 8 + 4 + 4 + 4 + 8 + len(compressed)
        chunk_offset = self._pos
        self._write(
            _CHUNK_HEAD.pack(0x06, body, start, end, len(records), crc)
            + b"\x04\x00\x00\x00zstd"
            + struct.pack("<Q", len(compressed))
        )
        self._write(compressed)
        index_start = self._pos
        size = indexes.dtype.itemsize
        index_offsets = {
            int(cid): index_start + k * size for k, cid in enumerate(indexes["channel"].tolist())
        }
        self._write(indexes.view(np.uint8).data)
        self._chunk_indexes.append(
            _records.chunk_index(
                start,
                end,
                chunk_offset,
                index_start - chunk_offset,
                index_offsets,
                self._pos - index_start,
                "zstd",
                len(compressed),
                len(records),
            )
        )
        self._start_time = start if self._start_time is None else min(self._start_time, start)
        self._end_time = max(self._end_time, end)

    def _write_summary(self) -> None:
        summary_start = self._pos
        stats = _records.statistics(
            sum(self._counts.values()),
            len(self._schemas),
            len(self._channels),
            0,
            len(self._metadata_indexes),
            len(self._chunk_indexes),
            self._start_time or 0,
            self._end_time,
            self._counts,
        )
        groups = [
            (0x03, [r for _, r in self._schemas.values()]),
            (0x04, self._channel_records),
            (0x0B, [stats]),
            (0x08, self._chunk_indexes),
            (0x0D, self._metadata_indexes),
        ]
        parts: list[bytes] = []
        offsets: list[bytes] = []
        pos = summary_start
        for opcode, records in groups:
            if records:
                group = b"".join(records)
                offsets.append(_records.summary_offset(opcode, pos, len(group)))
                parts.append(group)
                pos += len(group)
        summary_offset_start = pos
        summary = b"".join(parts + offsets)
        # summary_crc covers the summary section and the footer up to its crc field.
        footer = _records.footer(summary_start, summary_offset_start, 0)
        summary_crc = zlib.crc32(footer[:-4], zlib.crc32(summary))
        self._write(summary)
        self._write(_records.footer(summary_start, summary_offset_start, summary_crc))
        self._write(MAGIC)
