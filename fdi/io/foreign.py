"""Schemas the run logs carry but do not define: Foxglove's and ROS 2's own.

A run log's own channels are :class:`~fdi.io.schema.MessageSpec` messages
(flat protobuf, bulk-encoded). A few channels are there for other tools and
use those tools' schemas as published: ``foxglove.FrameTransforms`` (protobuf,
from the ``foxglove-schemas-protobuf`` package) for the 3D panel's
transforms, and ``std_msgs/msg/String`` (``ros2msg`` schema, CDR messages) for
``/robot_description``, the schema name and topic Foxglove's 3D panel loads a
URDF from. Their messages are encoded by their producers; the writer takes
the bytes (:class:`MessageBatch`).
"""

from __future__ import annotations

import struct
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

__all__ = [
    "ROS2_STRING",
    "ForeignSchema",
    "MessageBatch",
    "cdr_string",
    "protobuf_schema",
    "varint_columns",
    "varint_lengths",
]


@dataclass(frozen=True)
class ForeignSchema:
    """A schema given as its MCAP Schema record's content.

    Attributes:
        full_name: Schema name, e.g. ``"foxglove.FrameTransforms"``.
        encoding: Schema encoding: ``"protobuf"`` or ``"ros2msg"``.
        data: The schema data (a serialized ``FileDescriptorSet`` for protobuf,
            the ``.msg`` text for ``ros2msg``).
        message_encoding: The channel's message encoding (``"protobuf"``, ``"cdr"``).
    """

    full_name: str
    encoding: str
    data: bytes
    message_encoding: str

    def descriptor_set(self) -> bytes:
        """The schema record's data (the name :class:`~fdi.io.schema.MessageSpec` uses)."""
        return self.data


@dataclass(frozen=True)
class MessageBatch:
    """Messages of one channel with a foreign schema, encoded.

    Attributes:
        topic: Channel topic.
        schema: Their schema.
        log_time: Log time of each message, ns.
        payloads: The encoded messages.
    """

    topic: str
    schema: ForeignSchema
    log_time: Sequence[int]
    payloads: Sequence[bytes]


def protobuf_schema(message_class: Any) -> ForeignSchema:
    """The schema of a compiled protobuf message class, its imports included.

    The ``FileDescriptorSet`` lists the message's file after every file it
    imports, as MCAP readers expect.
    """
    from google.protobuf import descriptor_pb2

    files: list[Any] = []
    seen: set[str] = set()

    def add(fd: Any) -> None:
        if fd.name in seen:
            return
        seen.add(fd.name)
        for dep in fd.dependencies:
            add(dep)
        files.append(fd)

    add(message_class.DESCRIPTOR.file)
    fds = descriptor_pb2.FileDescriptorSet()
    for fd in files:
        fd.CopyToProto(fds.file.add())
    return ForeignSchema(
        message_class.DESCRIPTOR.full_name, "protobuf", fds.SerializeToString(), "protobuf"
    )


#: ``std_msgs/msg/String`` as rosbag2 writes it (``ros2msg``, CDR).
ROS2_STRING = ForeignSchema("std_msgs/msg/String", "ros2msg", b"string data\n", "cdr")


def cdr_string(text: str) -> bytes:
    """A ``std_msgs/msg/String`` message in little-endian CDR.

    Encapsulation header ``00 01 00 00``, then the string: a ``uint32`` byte
    count including the terminating NUL, the UTF-8 bytes and the NUL.
    """
    data = text.encode("utf-8") + b"\x00"
    return b"\x00\x01\x00\x00" + struct.pack("<I", len(data)) + data


def varint_columns(values: np.ndarray, length: int) -> np.ndarray:
    """Protobuf varints of ``values`` (``(n,)`` non-negative) that all take ``length`` bytes.

    Returns ``(n, length)`` bytes: 7 bits each, low first, the high bit set on
    every byte but the last.
    """
    v = np.asarray(values, dtype=np.uint64)
    shifts = np.arange(length, dtype=np.uint64) * np.uint64(7)
    out = ((v[:, None] >> shifts[None, :]) & np.uint64(0x7F)).astype(np.uint8)
    out[:, :-1] |= 0x80
    return out


#: The smallest value whose varint takes ``k + 2`` bytes: ``2^(7 (k + 1))``, k = 0..8.
_VARINT_STEPS = np.array([1 << (7 * k) for k in range(1, 10)], dtype=np.uint64)


def varint_lengths(values: np.ndarray) -> np.ndarray:
    """Bytes of the protobuf varint of each non-negative value: ceil(bits / 7), at least 1.

    One plus the number of the powers ``2^7, 2^14, ..., 2^63`` the value reaches.
    """
    v = np.asarray(values).astype(np.uint64)
    return 1 + np.searchsorted(_VARINT_STEPS, v, side="right").astype(np.int64)
