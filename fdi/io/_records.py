"""Serialization of the small MCAP records with ``struct`` (MCAP spec, little-endian).

Every record is ``opcode: u8 | length: u64 | body``; strings are ``u32`` byte
length then UTF-8; maps are ``u32`` byte length then their entries. These
functions build exactly the bytes of :mod:`mcap.records`' ``write`` methods,
an order of magnitude faster, which matters for short runs.
"""

from __future__ import annotations

import struct
from collections.abc import Mapping

__all__ = [
    "channel",
    "chunk_index",
    "data_end",
    "footer",
    "header",
    "metadata",
    "metadata_index",
    "schema",
    "statistics",
    "summary_offset",
]

_HEAD = struct.Struct("<BQ")
_U16 = struct.Struct("<H")
_U32 = struct.Struct("<I")


def _record(opcode: int, body: bytes) -> bytes:
    return _HEAD.pack(opcode, len(body)) + body


def _str(value: str) -> bytes:
    data = value.encode()
    return _U32.pack(len(data)) + data


def _str_map(values: Mapping[str, str]) -> bytes:
    body = b"".join(_str(k) + _str(v) for k, v in values.items())
    return _U32.pack(len(body)) + body


def _id_map(values: Mapping[int, int]) -> bytes:
    body = b"".join(struct.pack("<HQ", k, v) for k, v in values.items())
    return _U32.pack(len(body)) + body


def header(profile: str, library: str) -> bytes:
    """Header record (0x01)."""
    return _record(0x01, _str(profile) + _str(library))


def footer(summary_start: int, summary_offset_start: int, summary_crc: int) -> bytes:
    """Footer record (0x02)."""
    return _record(0x02, struct.pack("<QQI", summary_start, summary_offset_start, summary_crc))


def schema(schema_id: int, name: str, encoding: str, data: bytes) -> bytes:
    """Schema record (0x03)."""
    return _record(
        0x03, _U16.pack(schema_id) + _str(name) + _str(encoding) + _U32.pack(len(data)) + data
    )


def channel(
    channel_id: int, schema_id: int, topic: str, message_encoding: str, meta: Mapping[str, str]
) -> bytes:
    """Channel record (0x04)."""
    body = struct.pack("<HH", channel_id, schema_id) + _str(topic) + _str(message_encoding)
    return _record(0x04, body + _str_map(meta))


def chunk_index(
    start: int,
    end: int,
    chunk_start_offset: int,
    chunk_length: int,
    message_index_offsets: Mapping[int, int],
    message_index_length: int,
    compression: str,
    compressed_size: int,
    uncompressed_size: int,
) -> bytes:
    """ChunkIndex record (0x08)."""
    body = (
        struct.pack("<QQQQ", start, end, chunk_start_offset, chunk_length)
        + _id_map(message_index_offsets)
        + struct.pack("<Q", message_index_length)
        + _str(compression)
        + struct.pack("<QQ", compressed_size, uncompressed_size)
    )
    return _record(0x08, body)


def statistics(
    message_count: int,
    schema_count: int,
    channel_count: int,
    attachment_count: int,
    metadata_count: int,
    chunk_count: int,
    start: int,
    end: int,
    channel_message_counts: Mapping[int, int],
) -> bytes:
    """Statistics record (0x0B)."""
    body = struct.pack(
        "<QHIIIIQQ",
        message_count,
        schema_count,
        channel_count,
        attachment_count,
        metadata_count,
        chunk_count,
        start,
        end,
    )
    return _record(0x0B, body + _id_map(channel_message_counts))


def metadata(name: str, values: Mapping[str, str]) -> bytes:
    """Metadata record (0x0C)."""
    return _record(0x0C, _str(name) + _str_map(values))


def metadata_index(offset: int, length: int, name: str) -> bytes:
    """MetadataIndex record (0x0D)."""
    return _record(0x0D, struct.pack("<QQ", offset, length) + _str(name))


def summary_offset(opcode: int, group_start: int, group_length: int) -> bytes:
    """SummaryOffset record (0x0E)."""
    return _record(0x0E, struct.pack("<BQQ", opcode, group_start, group_length))


def data_end(data_section_crc: int) -> bytes:
    """DataEnd record (0x0F)."""
    return _record(0x0F, _U32.pack(data_section_crc))
