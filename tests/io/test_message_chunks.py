"""Variable-size messages in chunks: records, sequence, order, chunk sizes and indexes."""

from __future__ import annotations

import io
import struct
from pathlib import Path

import numpy as np
import zstandard
from mcap.reader import make_reader
from mcap.records import Chunk, MessageIndex
from mcap.stream_reader import StreamReader

from fdi.io.schema import EVENT
from fdi.io.writer import McapWriter

_HEAD = struct.Struct("<BQHIQQ")  # opcode, length, channel, sequence, log/publish time


def _chunks(data: bytes) -> list[tuple[list[tuple[int, int, int, int, bytes]], dict]]:
    """Per chunk: its records (offset, channel, sequence, log time, payload), its indexes."""
    out: list[tuple[list[tuple[int, int, int, int, bytes]], dict]] = []
    for r in StreamReader(io.BytesIO(data), emit_chunks=True).records:
        if isinstance(r, Chunk):
            raw = zstandard.decompress(r.data, r.uncompressed_size)
            records, at = [], 0
            while at < len(raw):
                op, length, cid, seq, log_time, publish = _HEAD.unpack_from(raw, at)
                assert op == 0x05 and publish == log_time
                records.append((at, cid, seq, log_time, raw[at + _HEAD.size : at + 9 + length]))
                at += 9 + length
            out.append((records, {}))
        elif isinstance(r, MessageIndex):
            out[-1][1][r.channel_id] = list(r.records)
    return out


def test_messages_come_in_log_time_order_in_chunks_of_the_stated_size(tmp_path: Path) -> None:
    rng = np.random.default_rng(4)
    n, chunk_bytes = 60, 1000
    times = rng.integers(10**18, 10**18 + 20, n).tolist()  # ties among them
    payloads = [rng.bytes(int(k)) for k in rng.integers(0, 300, n)]
    path = tmp_path / "m.mcap"
    with McapWriter(path, chunk_bytes=chunk_bytes) as w:
        w.write_messages("/events", EVENT, times[:3], payloads[:3])  # sequences continue
        w.write_messages("/events", EVENT, times[3:], payloads[3:])
        w.write_messages("/empty", EVENT, [], [])
    data = path.read_bytes()
    chunks = _chunks(data)
    got = [rec for records, _ in chunks for rec in records]
    first = sorted(range(3), key=lambda i: times[i])  # stable: ties keep their order
    rest = sorted(range(3, n), key=lambda i: times[i])
    want = [(times[i], payloads[i]) for i in (*first, *rest)]
    assert [(r[3], r[4]) for r in got] == want
    assert [r[2] for r in got] == list(range(n))
    assert {r[1] for r in got} == {1}
    for k, (records, indexes) in enumerate(chunks):
        sizes = [_HEAD.size + len(r[4]) for r in records]
        # a chunk takes messages while the bytes before each are under chunk_bytes
        assert sum(sizes[:-1]) < chunk_bytes
        if k not in (0, len(chunks) - 1):  # the first call's chunk, the last of the second
            assert sum(sizes) >= chunk_bytes
        assert indexes == {1: [(r[3], r[0]) for r in records]}
    with open(path, "rb") as f:  # the official reader checks the CRCs and the summary
        reader = make_reader(f)
        assert len(list(reader.iter_messages())) == n
        summary = reader.get_summary()
        assert summary is not None and summary.statistics is not None
        assert summary.statistics.channel_message_counts == {1: n, 2: 0}
        assert len(summary.chunk_indexes) == len(chunks)
