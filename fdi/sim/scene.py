"""The 3D scene of a run log: link transforms and the URDF, for Foxglove's 3D panel.

Two channels with Foxglove's and ROS 2's own schemas go into every run log:

- ``/tf`` (``foxglove.FrameTransforms``): every joint of the link tree
  (:func:`fdi.kinematics.frames.frame_edges`), fixed joints included, from the
  *true* joint positions ``q`` (the simulated arm, not the sensors'
  reading), at :data:`TF_RATE_HZ` (every k-th control step, ``k = round(1 /
  (dt · rate))``, the first step included);
- ``/robot_description`` (``std_msgs/msg/String``, CDR): the URDF text, once
  at the start.

The FrameTransforms payloads are encoded in bulk with numpy: every message
of a run has the same fields in the same order, so it is a fixed template of
bytes with the numbers written in at known offsets; only the varint lengths
of the timestamp change, so rows are grouped by them.
"""

from __future__ import annotations

import functools

import numpy as np

from fdi.io.encode import EPOCH_NS, varint
from fdi.io.foreign import (
    ROS2_STRING,
    ForeignSchema,
    MessageBatch,
    cdr_string,
    protobuf_schema,
    varint_columns,
    varint_lengths,
)
from fdi.kinematics.frames import FrameEdge, edge_transforms, frame_edges
from fdi.records import Run
from fdi.robot import Robot
from fdi.robot_of_run import run_robot

__all__ = [
    "DESCRIPTION_TOPIC",
    "TF_RATE_HZ",
    "TF_TOPIC",
    "frame_transforms",
    "scene_batches",
]

#: Topic of the link transforms.
TF_TOPIC = "/tf"
#: Topic of the URDF.
DESCRIPTION_TOPIC = "/robot_description"
#: Rate of ``/tf`` in a run log, Hz (every 10th step at 1 kHz).
TF_RATE_HZ = 100.0


@functools.lru_cache(maxsize=1)
def _frame_transforms_schema() -> ForeignSchema:
    from foxglove_schemas_protobuf.FrameTransforms_pb2 import FrameTransforms

    return protobuf_schema(FrameTransforms)


def scene_batches(run: Run, robot: Robot | None = None) -> tuple[MessageBatch, ...]:
    """The ``/tf`` and ``/robot_description`` channels of a run's log.

    Args:
        run: The run (its ``t`` and true ``q``).
        robot: Its robot; default :func:`fdi.robot_of_run.run_robot`. A robot built without a
            URDF file, or an empty run, gets no scene.

    Raises:
        RobotLoadError: No robot is given and the run's does not load.
    """
    if robot is None:
        robot = run_robot(run)
    if robot.urdf_path is None or len(run.t) == 0:
        return ()
    t = np.asarray(run.t, dtype=np.float64)
    dt = float(t[1] - t[0]) if len(t) > 1 else 1.0
    rows = np.arange(0, len(t), max(1, round(1.0 / (dt * TF_RATE_HZ))))
    stamps = EPOCH_NS + np.round(t[rows] * 1e9).astype(np.int64)
    edges = frame_edges(robot)
    trans, quat = edge_transforms(robot, np.asarray(run.q)[rows], edges)
    tf = MessageBatch(
        TF_TOPIC,
        _frame_transforms_schema(),
        stamps.tolist(),
        frame_transforms(stamps, edges, trans, quat),
    )
    urdf = MessageBatch(
        DESCRIPTION_TOPIC,
        ROS2_STRING,
        [int(stamps[0])],
        [cdr_string(robot.urdf_path.read_text(encoding="utf-8"))],
    )
    return (tf, urdf)


def frame_transforms(
    stamps_ns: np.ndarray, edges: tuple[FrameEdge, ...], trans: np.ndarray, quat: np.ndarray
) -> list[bytes]:
    """``foxglove.FrameTransforms`` payloads, one per stamp, every edge in each.

    Args:
        stamps_ns: Unix time of each message, ns ``(n,)`` (the transforms' timestamp).
        edges: The edges (parent and child frame names).
        trans: Translations ``(n, E, 3)``, m.
        quat: Quaternions ``(n, E, 4)``, ``x, y, z, w``.
    """
    stamps = np.asarray(stamps_ns, dtype=np.int64)
    sec, nsec = np.divmod(stamps, 1_000_000_000)
    # the varint lengths of the stamp are the only per-row layout choice (each <= 10)
    sec_len, nsec_len = varint_lengths(sec), varint_lengths(nsec)
    layout = sec_len * 16 + nsec_len
    # x, y, z of the translation then x, y, z, w of the rotation, per row and edge
    nums = np.concatenate([trans, quat], axis=2).astype("<f8")
    out: list[bytes] = [b""] * len(stamps)
    for key in np.unique(layout).tolist():
        ls, ln = divmod(key, 16)
        (rows,) = np.nonzero(layout == key)
        template, slots = _template(edges, ls, ln)
        buf = np.tile(np.frombuffer(template, np.uint8), (len(rows), 1))
        sec_bytes, nsec_bytes = varint_columns(sec[rows], ls), varint_columns(nsec[rows], ln)
        values = nums[rows].view(np.uint8).reshape(len(rows), len(edges), 7, 8)
        for k, (o_sec, o_nsec, o_num) in enumerate(slots):
            buf[:, o_sec : o_sec + ls] = sec_bytes
            buf[:, o_nsec : o_nsec + ln] = nsec_bytes
            for j, off in enumerate(o_num):
                buf[:, off : off + 8] = values[:, k, j]
        for i, r in enumerate(rows.tolist()):
            out[r] = buf[i].tobytes()
    return out


@functools.lru_cache(maxsize=64)
def _template(
    edges: tuple[FrameEdge, ...], sec_len: int, nsec_len: int
) -> tuple[bytes, tuple[tuple[int, int, tuple[int, ...]], ...]]:
    """The bytes of one message with zeros for the numbers, and where each number goes.

    FrameTransforms: field 1 (repeated FrameTransform). FrameTransform: 1
    timestamp {1 seconds, 2 nanos}, 2 parent_frame_id, 3 child_frame_id, 4
    translation {1 x, 2 y, 3 z}, 5 rotation {1 x, 2 y, 3 z, 4 w}; doubles are
    wire type 1 (8 bytes little-endian), the rest length-delimited.
    """
    out = bytearray()
    slots = []
    for e in edges:
        stamp = b"\x08" + bytes(sec_len) + b"\x10" + bytes(nsec_len)
        parent, child = e.parent.encode(), e.child.encode()
        vector = b"".join(bytes([tag]) + bytes(8) for tag in (0x09, 0x11, 0x19))
        rotation = b"".join(bytes([tag]) + bytes(8) for tag in (0x09, 0x11, 0x19, 0x21))
        parts = [
            (0x0A, stamp),
            (0x12, parent),
            (0x1A, child),
            (0x22, vector),
            (0x2A, rotation),
        ]
        body = bytearray()
        offsets: dict[int, int] = {}
        for tag, data in parts:
            body += bytes([tag]) + varint(len(data))
            offsets[tag] = len(body)
            body += data
        head = b"\x0a" + varint(len(body))
        base = len(out) + len(head)
        o_stamp = base + offsets[0x0A]
        nums = tuple(base + offsets[0x22] + 1 + 9 * j for j in range(3)) + tuple(
            base + offsets[0x2A] + 1 + 9 * j for j in range(4)
        )
        slots.append((o_stamp + 1, o_stamp + 2 + sec_len, nums))
        out += head + body
    return bytes(out), tuple(slots)
