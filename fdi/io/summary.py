"""The structure of an MCAP file and its summary section, checked and parsed.

:func:`read_summary` checks the magic at both ends, the footer, the summary's
place and its CRC, and parses the summary's Schema, Channel, ChunkIndex,
Statistics and MetadataIndex records into a :class:`Summary`: the index
:class:`fdi.io.reader.McapLog` reads the file's chunks and metadata by.
"""

from __future__ import annotations

import io
import struct
import zlib
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from mcap.data_stream import ReadDataStream
from mcap.records import Channel, ChunkIndex, MetadataIndex, Schema, Statistics

from fdi.errors import LogFormatError
from fdi.io.schema import MessageSpec, spec_from_schema
from fdi.io.writer import MAGIC

__all__ = ["ChannelInfo", "Summary", "read_summary"]

_FOOTER = struct.Struct("<BQQQI")  # opcode, length, summary_start, summary_offset_start, crc
_RECORD = struct.Struct("<BQ")  # opcode, length
_SUMMARY_READERS = {
    0x03: Schema.read,
    0x04: Channel.read,
    0x08: ChunkIndex.read,
    0x0B: Statistics.read,
    0x0D: MetadataIndex.read,
}


@dataclass(frozen=True)
class ChannelInfo:
    """One channel of a log, from the summary.

    Attributes:
        id: Channel id.
        topic: Topic, e.g. ``"/torque"``.
        schema_name: Protobuf message full name.
        message: The message's description (``None`` when the schema is not one pin-fdi reads).
        widths: Field widths of a fixed-size channel (0 for a ``double``); ``None`` otherwise.
        message_count: Messages on the channel (from the Statistics record).
    """

    id: int
    topic: str
    schema_name: str
    message: MessageSpec | None
    widths: tuple[int, ...] | None
    message_count: int

    @property
    def fixed(self) -> bool:
        """Whether the channel decodes in bulk."""
        return self.widths is not None and self.message is not None


@dataclass(frozen=True)
class Summary:
    """The summary section of an MCAP file.

    Attributes:
        statistics: The Statistics record, or ``None`` when the file has none.
        chunk_indexes: The chunk indexes in message-start-time order.
        metadata_index: Per metadata record name, its index.
        channels: Per topic, its channel.
        by_id: Per channel id, its channel.
    """

    statistics: Statistics | None
    chunk_indexes: list[ChunkIndex]
    metadata_index: dict[str, MetadataIndex]
    channels: dict[str, ChannelInfo]
    by_id: dict[int, ChannelInfo]


def read_summary(path: Path) -> Summary:
    """Check an MCAP file's structure and parse its summary section.

    Raises:
        LogFormatError: If the file is missing, not an MCAP file, truncated (no
            footer or summary), or its summary is corrupt.
    """
    if not path.exists():
        raise LogFormatError(f"{path}: no such run log")
    if not path.is_file():
        raise LogFormatError(f"{path}: not a file")
    with open(path, "rb") as f:
        size = f.seek(0, io.SEEK_END)
        f.seek(0)
        if f.read(8) != MAGIC:
            raise LogFormatError(f"{path}: not an MCAP file (no MCAP magic at its start)")
        tail_len = _FOOTER.size + len(MAGIC)
        if size < len(MAGIC) + tail_len:
            raise LogFormatError(_truncated(path, "too short for a footer"))
        f.seek(size - tail_len)
        tail = f.read(tail_len)
        op, length, summary_start, _, summary_crc = _FOOTER.unpack_from(tail)
        if tail[-8:] != MAGIC or op != 0x02 or length != 20:
            raise LogFormatError(_truncated(path, "no footer at its end"))
        footer_pos = size - tail_len
        if summary_start == 0:
            raise LogFormatError(_truncated(path, "no summary section"))
        if not len(MAGIC) < summary_start <= footer_pos:
            raise LogFormatError(f"{path}: corrupt footer (summary at {summary_start})")
        f.seek(summary_start)
        summary = f.read(footer_pos - summary_start)
    if summary_crc and zlib.crc32(tail[:-12], zlib.crc32(summary)) != summary_crc:
        raise LogFormatError(f"{path}: summary CRC mismatch (the file is corrupt)")
    return _parse_summary(path, summary)


def _truncated(path: Path, what: str) -> str:
    return (
        f"{path}: truncated MCAP file ({what}); it was not closed, e.g. the writer was interrupted"
    )


def _parse_summary(path: Path, summary: bytes) -> Summary:
    records: dict[int, list[Any]] = {op: [] for op in _SUMMARY_READERS}
    pos = 0
    try:
        while pos < len(summary):
            op, length = _RECORD.unpack_from(summary, pos)
            body = summary[pos + 9 : pos + 9 + length]
            if len(body) != length:
                raise ValueError(f"record at {pos} runs past the summary")
            if op in _SUMMARY_READERS:
                records[op].append(_SUMMARY_READERS[op](ReadDataStream(io.BytesIO(body))))
            pos += 9 + length
    except Exception as e:  # struct.error, mcap's EndOfFile, UnicodeDecodeError
        raise LogFormatError(f"{path}: corrupt summary section: {e}") from e
    stats: list[Statistics] = records[0x0B]
    statistics = stats[0] if stats else None
    counts = statistics.channel_message_counts if statistics else {}
    chunk_indexes = sorted(
        records[0x08], key=lambda c: (c.message_start_time, c.chunk_start_offset)
    )
    metadata_index = {m.name: m for m in records[0x0D]}
    schemas: dict[int, Schema] = {s.id: s for s in records[0x03]}
    channels: dict[str, ChannelInfo] = {}
    by_id: dict[int, ChannelInfo] = {}
    for ch in records[0x04]:
        schema = schemas.get(ch.schema_id)
        spec = None
        if schema is not None and schema.encoding == "protobuf":
            try:
                spec = spec_from_schema(schema.name, schema.data)
            except LogFormatError:
                spec = None
        widths = None
        if ch.metadata.get("fdi.layout") == "fixed" and spec is not None:
            try:
                widths = tuple(int(w) for w in ch.metadata["fdi.widths"].split(","))
            except (KeyError, ValueError) as e:
                raise LogFormatError(
                    f"{path}: channel {ch.topic} has bad 'fdi.widths' metadata"
                ) from e
        info = ChannelInfo(
            id=ch.id,
            topic=ch.topic,
            schema_name=schema.name if schema else "",
            message=spec,
            widths=widths,
            message_count=int(counts.get(ch.id, -1)),
        )
        channels[ch.topic] = info
        by_id[ch.id] = info
    return Summary(statistics, chunk_indexes, metadata_index, channels, by_id)
