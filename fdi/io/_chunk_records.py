"""The bytes of a chunk's records laid out by numpy: steps, messages, MessageIndexes.

A chunk of fixed-size steps is a buffer of :class:`~fdi.io.encode.StepLayout` steps
whose constant bytes are set once; its MessageIndex records (MCAP spec: opcode
``0x07``, ``u64`` length, ``u16`` channel id, ``u32`` byte length of the entries, then
per message ``u64`` log time and ``u64`` offset in the chunk) are one structured array
per channel, whose offsets are fixed by the layout. Each thread keeps its own buffers
(:data:`BUFFERS_KEPT` at most), so that writers in threads never share one.
"""

from __future__ import annotations

import threading
from collections.abc import Callable, Sequence
from typing import Any, TypeVar, cast

import numpy as np

from fdi.io.encode import MESSAGE_HEADER, StepLayout

__all__ = ["message_indexes", "message_records", "step_buffer", "step_indexes"]

_T = TypeVar("_T")


_buffers = threading.local()  # per thread: (kind, layout, steps) -> (layout, arrays)
#: Buffers (and index arrays) each thread keeps.
BUFFERS_KEPT = 32
#: The header of a Message record: opcode, length, channel, sequence, log and publish time.
_MESSAGE_DTYPE = np.dtype(
    [
        ("op", "u1"),
        ("length", "<u8"),
        ("channel", "<u2"),
        ("sequence", "<u4"),
        ("log_time", "<u8"),
        ("publish_time", "<u8"),
    ],
    align=False,
)


def _kept(kind: str, layout: StepLayout, steps: int, make: Callable[[], _T]) -> _T:
    """This thread's ``make()`` for ``(kind, layout, steps)``, made once and reused."""
    kept: dict[tuple[str, int, int], tuple[StepLayout, Any]]
    kept = getattr(_buffers, "kept", None) or {}
    _buffers.kept = kept
    key = (kind, id(layout), steps)
    hit = kept.get(key)
    if hit is not None and hit[0] is layout:
        return cast(_T, hit[1])
    if len(kept) >= BUFFERS_KEPT:
        kept.pop(next(iter(kept)))
    value = make()
    kept[key] = (layout, value)
    return value


def step_buffer(layout: StepLayout, steps: int) -> tuple[np.ndarray, list[dict[str, np.ndarray]]]:
    """A buffer of ``steps`` steps of ``layout`` with its constant bytes set, and its views.

    Writing a chunk overwrites every variable byte of the steps it fills (sequence, log
    times, fields) and leaves the constant ones, so a buffer serves every chunk and log
    of its layout written in this thread: its template is copied in once.
    """

    def make() -> tuple[np.ndarray, list[dict[str, np.ndarray]]]:
        buffer = layout.empty(steps)
        return buffer, layout.field_views(buffer)

    return _kept("steps", layout, steps, make)


def _index_dtype(entries: int) -> np.dtype:
    """One MessageIndex record of ``entries`` entries: opcode, length, channel, entries."""
    return np.dtype(
        [
            ("op", "u1"),
            ("length", "<u8"),
            ("channel", "<u2"),
            ("bytes", "<u4"),
            ("entries", "<u8", (entries, 2)),  # (log_time, offset in the chunk)
        ],
        align=False,
    )


def message_indexes(ids: Sequence[int], offsets: np.ndarray) -> np.ndarray:
    """The MessageIndex records ``(channels,)`` of a chunk, log times left to fill.

    Args:
        ids: Channel ids, one record each.
        offsets: Each message's offset in the chunk, ``(channels, entries)``.
    """
    entries = offsets.shape[1]
    out = np.zeros(len(ids), _index_dtype(entries))
    out["op"] = 0x07
    out["length"] = 2 + 4 + 16 * entries  # channel id, byte length, entries
    out["channel"] = ids
    out["bytes"] = 16 * entries
    out["entries"][:, :, 1] = offsets
    return out


def step_indexes(layout: StepLayout, steps: int) -> np.ndarray:
    """This thread's MessageIndex records of a chunk of ``steps`` steps of ``layout``."""

    def make() -> np.ndarray:
        # a channel's message of step k lies at k·itemsize + its offset in the step
        at = np.arange(steps, dtype=np.uint64) * np.uint64(layout.itemsize)
        offsets = np.asarray(layout.offsets, np.uint64)[:, None] + at[None, :]
        return message_indexes(layout.channel_ids, offsets)

    return _kept("index", layout, steps, make)


def message_records(
    channel: int, sequence: int, log_time: np.ndarray, payloads: Sequence[bytes]
) -> tuple[np.ndarray, np.ndarray]:
    """One chunk's Message records of variable-size payloads, in the order given.

    Args:
        channel: Channel id.
        sequence: Sequence number of the first message (the others follow).
        log_time: Each message's log (and publish) time, ns, ``(n,)`` ``uint64``.
        payloads: The messages' bytes.

    Returns:
        The records' bytes and each record's offset in them (``uint64``).
    """
    sizes = np.array([len(d) for d in payloads], dtype=np.uint64) + np.uint64(MESSAGE_HEADER)
    starts = np.cumsum(sizes) - sizes
    heads = np.empty(len(payloads), _MESSAGE_DTYPE)
    heads["op"] = 0x05
    heads["length"] = sizes - np.uint64(9)  # the record after its opcode and length
    heads["channel"] = channel
    heads["sequence"] = np.arange(sequence, sequence + len(payloads), dtype=np.uint32)
    heads["log_time"] = heads["publish_time"] = log_time
    records = np.empty(int(sizes.sum()), np.uint8)
    head_at = (starts[:, None] + np.arange(MESSAGE_HEADER, dtype=np.uint64)).ravel()
    is_payload = np.ones(records.size, bool)
    is_payload[head_at] = False
    records[head_at] = heads.view(np.uint8)
    records[is_payload] = np.frombuffer(b"".join(payloads), np.uint8)
    return records, starts
