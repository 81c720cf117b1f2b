"""A step buffer reused across chunks, logs and layouts gives the bytes of a fresh one."""

from __future__ import annotations

import threading
from pathlib import Path

from mcap.reader import make_reader
from test_io import synthetic_run, write

from fdi.io import _chunk_records


def _messages(path: Path) -> list[tuple[str, int, int, bytes]]:
    with open(path, "rb") as f:
        return [
            (c.topic, m.sequence, m.log_time, m.data)
            for _, c, m in make_reader(f).iter_messages(log_time_order=False)
        ]


def test_reused_buffers_write_the_bytes_of_fresh_ones(tmp_path: Path) -> None:
    a, b = synthetic_run(n=2500, nv=3, seed=1), synthetic_run(n=700, nv=2, seed=2)
    short = synthetic_run(n=2500, nv=3, seed=3)
    _chunk_records._buffers.__dict__.clear()
    fresh = write(a, tmp_path / "fresh.mcap", chunk_bytes=30_000).read_bytes()
    # b and a shorter a-like run fill the same buffers with other values in between
    write(b, tmp_path / "b.mcap", chunk_bytes=30_000)
    write(short, tmp_path / "s.mcap", chunk_bytes=30_000)
    again = write(a, tmp_path / "again.mcap", chunk_bytes=30_000)
    assert again.read_bytes() == fresh
    done: list[bytes] = []
    other = threading.Thread(
        target=lambda: done.append(write(a, tmp_path / "t.mcap", chunk_bytes=30_000).read_bytes())
    )
    other.start()
    other.join()
    assert done == [fresh]
    # message for message through the official reader, chunks of several steps each
    msgs = _messages(again)
    assert len(msgs) > 2500 * 7 and msgs == _messages(tmp_path / "fresh.mcap")
    assert _messages(tmp_path / "s.mcap") != msgs
