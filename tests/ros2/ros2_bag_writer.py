"""Bags for the reader's tests, written with mcap-ros2-support (the reader uses rosbags).

Definitions are the ``ros2msg`` texts rosbag2 embeds: the type's own fields,
then one ``MSG:`` section per dependency.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
from mcap.writer import Writer as McapWriter
from mcap_ros2._dynamic import serialize_dynamic
from mcap_ros2.writer import Writer

SEP = "=" * 80 + "\n"
TIME = "int32 sec\nuint32 nanosec\n"
HEADER = "builtin_interfaces/Time stamp\nstring frame_id\n"
JTP = (
    "float64[] positions\nfloat64[] velocities\nfloat64[] accelerations\n"
    "float64[] effort\nbuiltin_interfaces/Duration time_from_start\n"
)
MDJTP = (
    "geometry_msgs/Transform[] transforms\ngeometry_msgs/Twist[] velocities\n"
    "geometry_msgs/Twist[] accelerations\nbuiltin_interfaces/Duration time_from_start\n"
)


def _defs(main: str, *deps: tuple[str, str]) -> str:
    return main + "".join(f"{SEP}MSG: {name}\n{text}" for name, text in deps)


JOINT_STATE = _defs(
    "std_msgs/Header header\nstring[] name\nfloat64[] position\nfloat64[] velocity\n"
    "float64[] effort\n",
    ("std_msgs/Header", HEADER),
    ("builtin_interfaces/Time", TIME),
)
STRING = "string data\n"
JTC_STATE = _defs(
    "std_msgs/Header header\nstring[] joint_names\n"
    + "".join(
        f"trajectory_msgs/JointTrajectoryPoint {f}\n"
        for f in ("reference", "feedback", "error", "output", "desired", "actual")
    )
    + "string[] multi_dof_joint_names\n"
    + "".join(
        f"trajectory_msgs/MultiDOFJointTrajectoryPoint multi_dof_{f}\n"
        for f in ("reference", "feedback", "error", "output", "desired", "actual")
    ),
    ("std_msgs/Header", HEADER),
    ("builtin_interfaces/Time", TIME),
    ("trajectory_msgs/JointTrajectoryPoint", JTP),
    ("builtin_interfaces/Duration", TIME),
    ("trajectory_msgs/MultiDOFJointTrajectoryPoint", MDJTP),
    (
        "geometry_msgs/Transform",
        "geometry_msgs/Vector3 translation\ngeometry_msgs/Quaternion rotation\n",
    ),
    ("geometry_msgs/Vector3", "float64 x\nfloat64 y\nfloat64 z\n"),
    ("geometry_msgs/Quaternion", "float64 x 0\nfloat64 y 0\nfloat64 z 0\nfloat64 w 1\n"),
    ("geometry_msgs/Twist", "geometry_msgs/Vector3 linear\ngeometry_msgs/Vector3 angular\n"),
)
DYNAMIC_JOINT_STATE = _defs(
    "std_msgs/Header header\nstring[] joint_names\n"
    "control_msgs/InterfaceValue[] interface_values\n",
    ("std_msgs/Header", HEADER),
    ("builtin_interfaces/Time", TIME),
    ("control_msgs/InterfaceValue", "string[] interface_names\nfloat64[] values\n"),
)
TYPES = {
    "sensor_msgs/msg/JointState": JOINT_STATE,
    "std_msgs/msg/String": STRING,
    "control_msgs/msg/JointTrajectoryControllerState": JTC_STATE,
    "control_msgs/msg/DynamicJointState": DYNAMIC_JOINT_STATE,
}


def header(stamp_ns: int) -> dict[str, Any]:
    return {"stamp": {"sec": stamp_ns // 10**9, "nanosec": stamp_ns % 10**9}, "frame_id": ""}


def joint_state(stamp_ns: int, names, q=(), v=(), effort=()) -> dict[str, Any]:
    return {
        "header": header(stamp_ns),
        "name": list(names),
        "position": [float(x) for x in q],
        "velocity": [float(x) for x in v],
        "effort": [float(x) for x in effort],
    }


def _point(effort=()) -> dict[str, Any]:
    return {
        "positions": [],
        "velocities": [],
        "accelerations": [],
        "effort": [float(x) for x in effort],
        "time_from_start": {"sec": 0, "nanosec": 0},
    }


def jtc_state(stamp_ns: int, names, output_effort, reference_effort=()) -> dict[str, Any]:
    msg: dict[str, Any] = {"header": header(stamp_ns), "joint_names": list(names)}
    for f in ("reference", "feedback", "error", "output", "desired", "actual"):
        msg[f] = _point(output_effort if f == "output" else reference_effort)
    msg["multi_dof_joint_names"] = []
    for f in ("reference", "feedback", "error", "output", "desired", "actual"):
        msg[f"multi_dof_{f}"] = {
            "transforms": [],
            "velocities": [],
            "accelerations": [],
            "time_from_start": {"sec": 0, "nanosec": 0},
        }
    return msg


def dynamic_joint_state(stamp_ns: int, names, interfaces) -> dict[str, Any]:
    """``interfaces``: per joint a dict interface name -> value."""
    return {
        "header": header(stamp_ns),
        "joint_names": list(names),
        "interface_values": [
            {"interface_names": list(iv), "values": [float(x) for x in iv.values()]}
            for iv in interfaces
        ],
    }


@dataclass
class Topic:
    name: str
    msgtype: str
    messages: list[tuple[int, dict[str, Any]]] = field(default_factory=list)  # (log_time, msg)
    embed_schema: bool = True


def write_mcap(path: Path, topics: list[Topic], chunk_size: int = 1024 * 1024) -> Path:
    """Write ``topics`` to one MCAP file (ros2 profile, CDR), in log-time order."""
    path.parent.mkdir(parents=True, exist_ok=True)
    items = sorted(
        ((lt, i, k) for i, t in enumerate(topics) for k, (lt, _) in enumerate(t.messages)),
    )
    with path.open("wb") as f:
        w = Writer(f, chunk_size=chunk_size)
        raw: McapWriter = w._writer  # the plain MCAP writer, for a topic without a schema
        schemas = {}
        channels = {}
        encoders = {}
        for i, t in enumerate(topics):
            if t.embed_schema:
                schemas[i] = w.register_msgdef(t.msgtype, TYPES[t.msgtype])
            else:
                sid = raw.register_schema(t.msgtype, "", b"")
                channels[i] = raw.register_channel(t.name, "cdr", sid)
                encoders[i] = serialize_dynamic(t.msgtype, TYPES[t.msgtype])[t.msgtype]
        for lt, i, k in items:
            t = topics[i]
            msg = t.messages[k][1]
            if t.embed_schema:
                w.write_message(t.name, schemas[i], msg, log_time=lt, publish_time=lt)
            else:
                raw.add_message(channels[i], log_time=lt, data=encoders[i](msg), publish_time=lt)
        w.finish()
    return path


def write_bag_folder(folder: Path, topics: list[Topic]) -> Path:
    """A rosbag2 bag folder: ``<name>_0.mcap`` and ``metadata.yaml`` (version 5 layout)."""
    folder.mkdir(parents=True)
    mcap = write_mcap(folder / f"{folder.name}_0.mcap", topics)
    times = [lt for t in topics for lt, _ in t.messages]
    entries = "".join(
        f"""    - topic_metadata:
        name: {t.name}
        type: {t.msgtype}
        serialization_format: cdr
        offered_qos_profiles: ""
      message_count: {len(t.messages)}
"""
        for t in topics
    )
    n = sum(len(t.messages) for t in topics)
    (folder / "metadata.yaml").write_text(
        f"""rosbag2_bagfile_information:
  version: 5
  storage_identifier: mcap
  duration:
    nanoseconds: {max(times) - min(times)}
  starting_time:
    nanoseconds_since_epoch: {min(times)}
  message_count: {n}
  topics_with_message_count:
{entries}  compression_format: ""
  compression_mode: ""
  relative_file_paths:
    - {mcap.name}
  files:
    - path: {mcap.name}
      starting_time:
        nanoseconds_since_epoch: {min(times)}
      duration:
        nanoseconds: {max(times) - min(times)}
      message_count: {n}
"""
    )
    return folder


STAMP0 = 1_760_000_000_123_456_789
"""A header stamp of the first sample (ns since the epoch, not a round number)."""


def arm_trajectory(n: int, nv: int, seed: int = 0) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Distinct, non-round q, v, effort of shape ``(n, nv)``."""
    rng = np.random.default_rng(seed)
    return rng.normal(size=(n, nv)), rng.normal(size=(n, nv)), rng.normal(size=(n, nv)) * 10


JOINTS = [f"arm_joint_{i}" for i in range(1, 7)]
GRIPPER = "gripper_finger_joint"
PERIOD_NS = 2_000_000  # 500 Hz


def arm_states(n: int, *, stamps=None, order=None, seed: int = 0, log_offset_ns: int = 0):
    """JointState messages of the 6 joints plus a gripper, names in ``order``."""
    q, v, tau = arm_trajectory(n, len(JOINTS), seed)
    stamps = STAMP0 + PERIOD_NS * np.arange(n) if stamps is None else stamps
    order = order if order is not None else [GRIPPER, *JOINTS[::-1]]
    msgs = []
    for k in range(n):
        vals = {j: (q[k, i], v[k, i], tau[k, i]) for i, j in enumerate(JOINTS)}
        vals[GRIPPER] = (0.04, 0.0, 1.0)
        rows = [vals[j] for j in order]
        msg = joint_state(int(stamps[k]), order, *zip(*rows, strict=True))
        msgs.append((int(stamps[k]) + log_offset_ns, msg))
    return msgs, q, v, tau
