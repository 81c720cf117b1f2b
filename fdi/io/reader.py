"""Reading MCAP logs back into numpy arrays, a whole channel at a time.

:class:`McapLog` opens a file by its summary (:func:`fdi.io.summary.read_summary`
checks the file's structure and parses the summary), reads its Metadata records,
and decodes fixed-size channels with ``np.frombuffer`` over each decompressed
chunk: a chunk written by :class:`fdi.io.writer.McapWriter` is an array of steps
(one Message record per channel), recognised from its first step and checked
byte for byte against the constant bytes of the layout. Chunks in any other
arrangement (e.g. rewritten by other MCAP tools) still decode with numpy, by
gathering each channel's records at their offsets, provided every message of a
channel has the same size.
"""

from __future__ import annotations

import io
import os
import struct
import zlib
from collections.abc import Iterable
from dataclasses import dataclass
from pathlib import Path
from typing import IO

import numpy as np
import zstandard
from mcap.data_stream import ReadDataStream
from mcap.records import ChunkIndex, Metadata, MetadataIndex, Statistics

from fdi.errors import LogFormatError
from fdi.io.encode import StepLayout, step_layout
from fdi.io.schema import MessageSpec
from fdi.io.summary import ChannelInfo, read_summary

__all__ = ["ChannelArrays", "ChannelInfo", "McapLog"]

_RECORD = struct.Struct("<BQ")  # opcode, length
_CHUNK_HEAD = struct.Struct("<QQQII")  # start, end, uncompressed size, crc, compression length


@dataclass(frozen=True)
class ChannelArrays:
    """The messages of one fixed-size channel as arrays.

    Attributes:
        topic: Topic.
        log_time: Log time of each message, ns, ``uint64`` ``(n,)``.
        fields: Per field name, float64 ``(n,)`` or ``(n, width)``.
    """

    topic: str
    log_time: np.ndarray
    fields: dict[str, np.ndarray]


class McapLog:
    """An MCAP file opened for reading.

    Args:
        path: The ``.mcap`` file.
        validate_crcs: Check each chunk's CRC-32 of its uncompressed records.

    Raises:
        LogFormatError: If the file is missing, not an MCAP file, truncated (no
            footer or summary), or its summary is corrupt.
    """

    def __init__(self, path: str | os.PathLike[str], *, validate_crcs: bool = True) -> None:
        self.path = Path(path)
        self.validate_crcs = validate_crcs
        self._dctx = zstandard.ZstdDecompressor()
        summary = read_summary(self.path)
        self.statistics: Statistics | None = summary.statistics
        self.chunk_indexes: list[ChunkIndex] = summary.chunk_indexes
        self._metadata_index: dict[str, MetadataIndex] = summary.metadata_index
        self.channels: dict[str, ChannelInfo] = summary.channels
        self._by_id: dict[int, ChannelInfo] = summary.by_id

    # -- metadata --------------------------------------------------------------------------
    @property
    def metadata_names(self) -> tuple[str, ...]:
        """Names of the file's Metadata records."""
        return tuple(self._metadata_index)

    def metadata(self, name: str) -> dict[str, str]:
        """The Metadata record ``name`` as a dict.

        Raises:
            LogFormatError: If the file has no such record.
        """
        index = self._metadata_index.get(name)
        if index is None:
            raise LogFormatError(
                f"{self.path}: no metadata record {name!r}; it has {list(self._metadata_index)}"
            )
        with open(self.path, "rb") as f:
            f.seek(index.offset)
            raw = f.read(index.length)
        try:
            op, length = _RECORD.unpack_from(raw)
            if op != 0x0C:
                raise ValueError(f"opcode {op:#x} is not a Metadata record")
            record = Metadata.read(ReadDataStream(io.BytesIO(raw[9 : 9 + length])))
        except Exception as e:
            raise LogFormatError(f"{self.path}: corrupt metadata record {name!r}: {e}") from e
        return record.metadata

    # -- messages --------------------------------------------------------------------------
    def read(self, topics: Iterable[str] | None = None) -> dict[str, ChannelArrays]:
        """Decode whole fixed-size channels into arrays.

        Args:
            topics: Topics to read; all fixed-size channels when ``None``.

        Returns:
            Per topic, its arrays in log-time order.
        """
        wanted = (
            [self._channel(t, fixed=True) for t in topics]
            if topics is not None
            else [c for c in self.channels.values() if c.fixed]
        )
        ids = {c.id for c in wanted}
        parts: dict[int, list[tuple[np.ndarray, dict[str, np.ndarray]]]] = {i: [] for i in ids}
        layouts: dict[tuple[int, ...], StepLayout] = {}
        with open(self.path, "rb") as f:
            for ci in self.chunk_indexes:
                present = set(ci.message_index_offsets) or ids
                if not present & ids:
                    continue
                buf = self._chunk_data(f, ci)
                for cid, (times, fields) in self._decode_chunk(buf, ids, layouts, ci).items():
                    parts[cid].append((times, fields))
        out = {}
        for c in wanted:
            chunks = parts[c.id]
            log_time = (
                np.concatenate([p[0] for p in chunks], dtype=np.uint64)
                if chunks
                else np.empty(0, np.uint64)
            )
            fields = {}
            for name, w in zip(_spec(c).field_names, c.widths or (), strict=True):
                if chunks:
                    fields[name] = np.concatenate([p[1][name] for p in chunks], dtype=np.float64)
                else:
                    fields[name] = np.empty((0,) if w == 0 else (0, w))
            if log_time.size > 1 and np.any(log_time[1:] < log_time[:-1]):
                order = np.argsort(log_time, kind="stable")
                log_time = log_time[order]
                fields = {k: v[order] for k, v in fields.items()}
            if c.message_count >= 0 and log_time.size != c.message_count:
                raise LogFormatError(
                    f"{self.path}: channel {c.topic} has {log_time.size} messages, its "
                    f"statistics say {c.message_count}"
                )
            out[c.topic] = ChannelArrays(c.topic, log_time, fields)
        return out

    def read_messages(self, topic: str) -> list[tuple[int, bytes]]:
        """Every message of one channel as ``(log_time, payload)``, in log-time order.

        Message by message in Python: meant for the few messages of a variable-size
        channel such as ``/events``.
        """
        cid = self._channel(topic, fixed=False).id
        found: list[tuple[int, int, bytes]] = []
        with open(self.path, "rb") as f:
            for ci in self.chunk_indexes:
                if ci.message_index_offsets and cid not in ci.message_index_offsets:
                    continue
                buf = self._chunk_data(f, ci)
                for off in _scan(buf, cid):
                    (seq, t) = struct.unpack_from("<IQ", buf, off + 11)
                    (length,) = struct.unpack_from("<Q", buf, off + 1)
                    found.append((t, seq, bytes(buf[off + 31 : off + 9 + length])))
        found.sort(key=lambda x: x[0])
        return [(t, data) for t, _, data in found]

    # -- internals -------------------------------------------------------------------------
    def _channel(self, topic: str, *, fixed: bool) -> ChannelInfo:
        info = self.channels.get(topic)
        if info is None:
            raise LogFormatError(
                f"{self.path}: no channel {topic!r}; it has {sorted(self.channels)}"
            )
        if fixed and not info.fixed:
            raise LogFormatError(
                f"{self.path}: channel {topic} is not a fixed-size pin-fdi channel; "
                "read it with read_messages()"
            )
        return info

    def _chunk_data(self, f: IO[bytes], ci: ChunkIndex) -> bytes:
        """The decompressed, CRC-checked records of one chunk."""
        where = f"{self.path}: chunk at offset {ci.chunk_start_offset}"
        f.seek(ci.chunk_start_offset)
        raw = f.read(ci.chunk_length)
        try:
            op, _ = _RECORD.unpack_from(raw)
            _, _, usize, crc, clen = _CHUNK_HEAD.unpack_from(raw, 9)
            compression = raw[41 : 41 + clen].decode()
            (dlen,) = struct.unpack_from("<Q", raw, 41 + clen)
            data = memoryview(raw)[49 + clen : 49 + clen + dlen]
            if op != 0x06 or len(data) != dlen:
                raise ValueError("not a complete Chunk record")
            if compression == "zstd":
                buf = self._dctx.decompress(data, max_output_size=usize)
            elif compression == "":
                buf = bytes(data)
            elif compression == "lz4":
                import lz4.frame

                buf = lz4.frame.decompress(data)
            else:
                raise ValueError(f"unknown compression {compression!r}")
        except Exception as e:
            raise LogFormatError(f"{where} is corrupt: {e}") from e
        if len(buf) != usize:
            raise LogFormatError(f"{where}: {len(buf)} bytes uncompressed, expected {usize}")
        if self.validate_crcs and crc and zlib.crc32(buf) != crc:
            raise LogFormatError(f"{where}: CRC mismatch (the file is corrupt)")
        return buf

    def _decode_chunk(
        self,
        buf: bytes,
        ids: set[int],
        layouts: dict[tuple[int, ...], StepLayout],
        ci: ChunkIndex,
    ) -> dict[int, tuple[np.ndarray, dict[str, np.ndarray]]]:
        out: dict[int, tuple[np.ndarray, dict[str, np.ndarray]]] = {}
        step = self._first_step(buf)
        layout = None
        if step:
            layout = layouts.get(step)
            if layout is None:
                layout = layouts[step] = self._layout(step)
            if len(buf) % layout.itemsize or not layout.check(
                np.frombuffer(buf, np.uint8).reshape(-1, layout.itemsize)
            ):
                layout = None
        if layout is not None:
            steps = np.frombuffer(buf, layout.dtype)
            for cid in ids & set(layout.channel_ids):
                out[cid] = _fields(steps[str(cid)], self._by_id[cid])
        missing = ids - set(out)
        if ci.message_index_offsets:
            missing &= set(ci.message_index_offsets)
        for cid in missing:  # any other arrangement: gather each channel's records
            offsets = np.asarray(_scan(buf, cid), np.intp)
            if offsets.size == 0:
                continue
            single = layouts.get((cid,)) or layouts.setdefault((cid,), self._layout((cid,)))
            u8 = np.frombuffer(buf, np.uint8)
            if offsets[-1] + single.itemsize > u8.size:
                raise LogFormatError(f"{self.path}: channel {cid} record runs past its chunk")
            recs = u8[offsets[:, None] + np.arange(single.itemsize)]
            if not single.check(recs):
                raise LogFormatError(
                    f"{self.path}: channel {self._by_id[cid].topic} has a message whose size "
                    "or field tags differ from its declared widths"
                )
            out[cid] = _fields(recs.reshape(-1).view(single.dtype)[str(cid)], self._by_id[cid])
        return out

    def _first_step(self, buf: bytes) -> tuple[int, ...]:
        """Channel ids of the records before the first repeated channel, if all fixed-size."""
        seen: list[int] = []
        pos = 0
        while pos + 11 <= len(buf):
            op, length = _RECORD.unpack_from(buf, pos)
            (cid,) = struct.unpack_from("<H", buf, pos + 9)
            info = self._by_id.get(cid)
            if op != 0x05 or info is None or not info.fixed:
                return ()
            if cid in seen:
                break
            seen.append(cid)
            pos += 9 + length
        return tuple(seen)

    def _layout(self, ids: tuple[int, ...]) -> StepLayout:
        chans = [self._by_id[i] for i in ids]
        return step_layout(tuple((c.id, _spec(c), c.widths or ()) for c in chans))


def _scan(buf: bytes, cid: int) -> list[int]:
    """Offsets of the Message records of channel ``cid`` in a chunk's records."""
    offsets = []
    pos = 0
    n = len(buf)
    while pos + 9 <= n:
        op, length = _RECORD.unpack_from(buf, pos)
        if op == 0x05 and struct.unpack_from("<H", buf, pos + 9)[0] == cid:
            offsets.append(pos)
        pos += 9 + length
    return offsets


def _fields(records: np.ndarray, info: ChannelInfo) -> tuple[np.ndarray, dict[str, np.ndarray]]:
    """Views of the log times and values in a channel's records."""
    data = records["data"]
    return records["log_time"], {name: data[name] for name in _spec(info).field_names}


def _spec(info: ChannelInfo) -> MessageSpec:
    if info.message is None:
        raise LogFormatError(f"channel {info.topic}: schema {info.schema_name!r} is not readable")
    return info.message
