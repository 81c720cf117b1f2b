"""Bulk encoding of fixed-size protobuf messages and MCAP Message records with numpy.

Every message on a fixed-size channel has the same bytes except its values, so
a whole block of steps is one numpy structured array laid out in protobuf wire
format (unaligned). Field number ``k`` of a message encodes as

- ``double``: tag ``(k << 3) | 1`` (wire type 1, fixed64), then 8 bytes little-endian;
- ``repeated double`` of width ``w`` (packed): tag ``(k << 3) | 2``, the varint
  ``8 w`` (constant for the channel), then ``8 w`` bytes,

so no varint ever depends on a value. The MCAP Message record around a payload
is ``opcode 0x05 | u64 record length | u16 channel id | u32 sequence | u64
log_time | u64 publish_time | payload``. A *step* is one record per channel,
in channel order; a chunk's records are consecutive steps, so messages come in
log-time order within a chunk, and the chunk's bytes are the array's buffer.

Log times are integer nanoseconds from :data:`EPOCH_NS`
(2000-01-01T00:00:00Z): ``log_time = EPOCH_NS + round(t * 1e9)``.
"""

from __future__ import annotations

import functools
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field

import numpy as np

from fdi.errors import LogFormatError
from fdi.io.schema import FieldKind, MessageSpec

__all__ = [
    "EPOCH_ISO",
    "EPOCH_NS",
    "MESSAGE_HEADER",
    "ChannelData",
    "StepLayout",
    "encode_payloads",
    "log_times",
    "payload_dtype",
    "record_dtype",
    "step_layout",
    "varint",
]

#: Epoch of every log time: 2000-01-01T00:00:00Z as nanoseconds since the Unix epoch.
EPOCH_NS: int = 946_684_800 * 1_000_000_000
#: :data:`EPOCH_NS` in ISO 8601.
EPOCH_ISO = "2000-01-01T00:00:00Z"
#: Bytes of a Message record before its payload: opcode, length, channel, sequence, 2 times.
MESSAGE_HEADER = 1 + 8 + 2 + 4 + 8 + 8
_OP_MESSAGE = 0x05


def log_times(t: np.ndarray, epoch_ns: int = EPOCH_NS) -> np.ndarray:
    """Log times of samples at ``t`` seconds from the start of a run.

    Args:
        t: Times, s, ``(n,)``, finite and non-decreasing.
        epoch_ns: Nanoseconds since the Unix epoch of ``t = 0``.

    Returns:
        ``epoch_ns + round(t * 1e9)`` as ``uint64`` ns, ``(n,)``.

    Raises:
        LogFormatError: If ``t`` is not finite or not non-decreasing, or falls before 1970.
    """
    t = np.asarray(t, dtype=np.float64)
    if t.ndim != 1:
        raise LogFormatError(f"times must be 1-D, got shape {t.shape}")
    if t.size and not np.all(np.isfinite(t)):
        raise LogFormatError("times must be finite")
    if t.size > 1 and np.any(t[1:] < t[:-1]):
        raise LogFormatError("times must be non-decreasing")
    ns = np.rint(t * 1e9).astype(np.int64) + np.int64(epoch_ns)  # log_time = epoch + round(t·1e9)
    if ns.size and ns[0] < 0:
        raise LogFormatError(f"time {t[0]} s falls before the Unix epoch")
    return ns.astype(np.uint64)


def varint(value: int) -> bytes:
    """The protobuf varint of a non-negative ``value``: 7 bits a byte, low first."""
    out = bytearray()
    while True:
        byte = value & 0x7F
        value >>= 7
        if value:
            out.append(byte | 0x80)
        else:
            out.append(byte)
            return bytes(out)


def _prefix(number: int, kind: FieldKind, width: int) -> bytes:
    if kind is FieldKind.DOUBLE:
        return varint((number << 3) | 1)  # wire type 1: fixed64
    return varint((number << 3) | 2) + varint(8 * width)  # wire type 2: packed, 8·w bytes


def _check_widths(spec: MessageSpec, widths: Sequence[int]) -> tuple[int, ...]:
    if not spec.fixed_width:
        raise LogFormatError(
            f"message {spec.full_name} is not fixed-size: only double and repeated double fields "
            "can be encoded in bulk"
        )
    widths = tuple(int(w) for w in widths)
    if len(widths) != len(spec.fields):
        raise LogFormatError(
            f"message {spec.full_name} has {len(spec.fields)} fields, got {len(widths)} widths"
        )
    for f, w in zip(spec.fields, widths, strict=True):
        if f.kind is FieldKind.DOUBLE and w != 0:
            raise LogFormatError(f"{spec.full_name}.{f.name} is a double: width must be 0")
        if f.kind is FieldKind.REPEATED_DOUBLE and w < 1:
            raise LogFormatError(f"{spec.full_name}.{f.name} needs a width >= 1, got {w}")
    return widths


def payload_dtype(spec: MessageSpec, widths: Sequence[int]) -> np.dtype:
    """Structured dtype of one encoded message (unaligned protobuf wire format).

    Args:
        spec: A fixed-size message.
        widths: Per field, 0 for ``double`` or the number of values of a ``repeated double``.

    Returns:
        A dtype whose fields named after the message's fields hold the values; the
        fields named ``"#<i>"`` hold the constant tag and length bytes of field ``i``.
    """
    widths = _check_widths(spec, widths)
    parts: list[tuple] = []
    for i, (f, w) in enumerate(zip(spec.fields, widths, strict=True)):
        parts.append((f"#{i}", np.uint8, (len(_prefix(i + 1, f.kind, w)),)))
        parts.append((f.name, "<f8") if w == 0 else (f.name, "<f8", (w,)))
    return np.dtype(parts, align=False)


def _payload_constants(spec: MessageSpec, widths: Sequence[int]) -> dict[str, bytes]:
    return {
        f"#{i}": _prefix(i + 1, f.kind, w)
        for i, (f, w) in enumerate(zip(spec.fields, widths, strict=True))
    }


def record_dtype(spec: MessageSpec, widths: Sequence[int]) -> np.dtype:
    """Structured dtype of one whole MCAP Message record carrying ``spec``."""
    return np.dtype(
        [
            ("op", np.uint8),
            ("length", "<u8"),
            ("channel", "<u2"),
            ("sequence", "<u4"),
            ("log_time", "<u8"),
            ("publish_time", "<u8"),
            ("data", payload_dtype(spec, widths)),
        ],
        align=False,
    )


@dataclass(frozen=True, eq=False)
class ChannelData:
    """Values of one fixed-size channel over ``n`` steps.

    Attributes:
        topic: MCAP topic, e.g. ``"/joint_state/true"``.
        message: The channel's message; every field ``double`` or ``repeated double``.
        arrays: Per field name, ``(n,)`` for a ``double`` or ``(n, width)`` for a
            ``repeated double``; converted to float64.
    """

    topic: str
    message: MessageSpec
    arrays: Mapping[str, np.ndarray]
    widths: tuple[int, ...] = field(init=False)
    n: int = field(init=False)

    def __post_init__(self) -> None:
        spec = self.message
        if set(self.arrays) != set(spec.field_names):
            raise LogFormatError(
                f"channel {self.topic}: arrays {sorted(self.arrays)} do not match the fields "
                f"{list(spec.field_names)} of {spec.full_name}"
            )
        arrays: dict[str, np.ndarray] = {}
        widths: list[int] = []
        lengths = set()
        for f in spec.fields:
            a = np.asarray(self.arrays[f.name], dtype=np.float64)
            want = 1 if f.kind is FieldKind.DOUBLE else 2
            if a.ndim != want:
                raise LogFormatError(
                    f"channel {self.topic}: field {f.name!r} ({f.kind.value}) needs a "
                    f"{want}-D array, got shape {a.shape}"
                )
            arrays[f.name] = a
            widths.append(0 if a.ndim == 1 else a.shape[1])
            lengths.add(a.shape[0])
        if len(lengths) != 1:
            raise LogFormatError(f"channel {self.topic}: fields differ in length {sorted(lengths)}")
        _check_widths(spec, widths)
        object.__setattr__(self, "arrays", arrays)
        object.__setattr__(self, "widths", tuple(widths))
        object.__setattr__(self, "n", lengths.pop())


def encode_payloads(channel: ChannelData) -> np.ndarray:
    """Encode every message of a channel: ``(n,)`` array, row ``i`` is message ``i``'s bytes.

    ``out[i].tobytes()`` or ``out.view(np.uint8).reshape(n, -1)[i]`` gives one payload.
    """
    dtype = payload_dtype(channel.message, channel.widths)
    out = np.empty(channel.n, dtype)
    for name, const in _payload_constants(channel.message, channel.widths).items():
        out[name] = np.frombuffer(const, np.uint8)
    for name, a in channel.arrays.items():
        out[name] = a
    return out


def _field(dtype: np.dtype, name: str) -> tuple[np.dtype, int]:
    """Dtype and byte offset of one field of a structured dtype."""
    if dtype.fields is None:
        raise LogFormatError(f"dtype {dtype} has no fields")
    sub, offset = dtype.fields[name][:2]
    return sub, int(offset)


class StepLayout:
    """The records of one step: one Message record per channel, in channel order.

    Args:
        channels: ``(channel_id, message, widths)`` per channel.

    Attributes:
        dtype: Structured dtype of a step; its fields are the channel ids as strings.
        itemsize: Bytes per step.
        offsets: Byte offset of each channel's record within a step.
        record_sizes: Bytes of each channel's record.
    """

    def __init__(self, channels: Sequence[tuple[int, MessageSpec, Sequence[int]]]) -> None:
        if not channels:
            raise LogFormatError("a step needs at least one channel")
        ids = [c[0] for c in channels]
        if len(set(ids)) != len(ids):
            raise LogFormatError(f"channel ids repeat in a step: {ids}")
        self.channel_ids = tuple(ids)
        self.specs = tuple(c[1] for c in channels)
        self.widths = tuple(_check_widths(c[1], c[2]) for c in channels)
        self.dtype = np.dtype(
            [
                (str(cid), record_dtype(s, w))
                for cid, s, w in zip(ids, self.specs, self.widths, strict=True)
            ],
            align=False,
        )
        self.itemsize = self.dtype.itemsize
        self.offsets = tuple(_field(self.dtype, str(cid))[1] for cid in ids)
        self.record_sizes = tuple(_field(self.dtype, str(cid))[0].itemsize for cid in ids)
        template = np.zeros((), self.dtype)
        for cid, spec, widths, size in zip(
            ids, self.specs, self.widths, self.record_sizes, strict=True
        ):
            rec = template[str(cid)]
            rec["op"] = _OP_MESSAGE
            rec["length"] = size - 9  # record length excludes opcode and length
            rec["channel"] = cid
            for name, const in _payload_constants(spec, widths).items():
                rec["data"][name] = np.frombuffer(const, np.uint8)
        self.template = template
        self.template_bytes = np.frombuffer(template.tobytes(), np.uint8)
        # The bytes that every well-formed step repeats: header minus times/sequence, tags.
        variable = np.zeros(self.itemsize, bool)
        for cid, spec in zip(ids, self.specs, strict=True):
            rec_t, base = _field(self.dtype, str(cid))
            for name in ("sequence", "log_time", "publish_time"):
                sub, off = _field(rec_t, name)
                variable[base + off : base + off + sub.itemsize] = True
            data_t, data_off = _field(rec_t, "data")
            for fname in spec.field_names:
                sub, off = _field(data_t, fname)
                start = base + data_off + off
                variable[start : start + sub.itemsize] = True
        self.constant_index = np.flatnonzero(~variable)
        self.constant_bytes = self.template_bytes[self.constant_index]

    def empty(self, steps: int) -> np.ndarray:
        """A ``(steps,)`` buffer of steps with every constant byte already set."""
        raw = np.empty((steps, self.itemsize), np.uint8)
        raw[:] = self.template_bytes  # a row copy per step, ~10x faster than a struct assignment
        return raw.reshape(-1).view(self.dtype)

    def field_views(self, buffer: np.ndarray) -> list[dict[str, np.ndarray]]:
        """Per channel, views into ``buffer`` of the record's times, sequence and fields."""
        views = []
        for cid, spec in zip(self.channel_ids, self.specs, strict=True):
            rec = buffer[str(cid)]
            v = {k: rec[k] for k in ("sequence", "log_time", "publish_time")}
            data = rec["data"]
            v.update({name: data[name] for name in spec.field_names})
            views.append(v)
        return views

    def check(self, steps: np.ndarray) -> bool:
        """Whether every constant byte of ``steps`` (a ``(m, itemsize)`` uint8 array) is right."""
        return bool(
            np.array_equal(
                steps[:, self.constant_index],
                np.broadcast_to(self.constant_bytes, (steps.shape[0], self.constant_bytes.size)),
            )
        )


@functools.lru_cache(maxsize=64)
def step_layout(channels: tuple[tuple[int, MessageSpec, tuple[int, ...]], ...]) -> StepLayout:
    """The (read-only, shared) :class:`StepLayout` of ``channels``, built once per process."""
    return StepLayout(channels)
