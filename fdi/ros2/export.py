"""Export a run as a ROS 2 bag: what the arm's ROS 2 drivers would have recorded.

A rosbag2 bag (storage MCAP, profile ``ros2``, messages CDR, schemas
``ros2msg``) written with the ``rosbags`` library, which also writes the bag
folder's ``metadata.yaml``. The topics, all stamped ``EPOCH_NS + t`` as in the
run log (header stamps equal to the log times):

- ``/joint_states`` (``sensor_msgs/msg/JointState``), every control step: the
  URDF's joint names, the *measured* position and velocity, and the effort
  applied to the arm (after actuator faults and saturation), as the drivers'
  ``joint_state_broadcaster`` publishes them;
- ``/joint_commands`` (``sensor_msgs/msg/JointState``, ``effort`` only): the
  controller's output, a commanded-effort source for ``fdi.ros2.read_recording``;
- ``/tf`` (``tf2_msgs/msg/TFMessage``): the moving joints' link transforms from
  the measured position, at ``tf_rate_hz``; ``/tf_static``: the fixed joints',
  once, latched (transient-local), as ``robot_state_publisher`` does;
- ``/robot_description`` (``std_msgs/msg/String``): the URDF text, once, latched;
- ``/diagnostics`` (``diagnostic_msgs/msg/DiagnosticArray``): one status per
  joint at the start and at every change of the ground-truth fault label
  (level ERROR while a fault is active, its type as the message), and one
  status per run event (detections WARN, the rest OK) with its joint, value
  and text as key-values.
"""

from __future__ import annotations

from collections.abc import Iterator
from pathlib import Path
from typing import Any

import numpy as np

from fdi._output import check_free, move_into_place, output_error, scratch_beside
from fdi.errors import ExportError
from fdi.io.encode import EPOCH_NS
from fdi.kinematics.frames import edge_transforms, frame_edges
from fdi.records import NO_JOINT, Event, Run
from fdi.robot import Robot
from fdi.robot_of_run import run_robot

__all__ = ["TOPICS", "export_run"]

#: Topic -> message type of an exported bag.
TOPICS: dict[str, str] = {
    "/joint_states": "sensor_msgs/msg/JointState",
    "/joint_commands": "sensor_msgs/msg/JointState",
    "/tf": "tf2_msgs/msg/TFMessage",
    "/tf_static": "tf2_msgs/msg/TFMessage",
    "/robot_description": "std_msgs/msg/String",
    "/diagnostics": "diagnostic_msgs/msg/DiagnosticArray",
}

_LATCHED = ("/tf_static", "/robot_description")
_OK, _WARN, _ERROR = 0, 1, 2


def export_run(
    run: Run | str | Path,
    out: str | Path,
    *,
    robot: Robot | None = None,
    tf_rate_hz: float = 100.0,
) -> Path:
    """Write a run as a ROS 2 bag (see the module docstring for the topics).

    Args:
        run: The run, or the path of its log (``.mcap``).
        out: A bag folder to create (``metadata.yaml`` + ``<name>.mcap``), or a
            ``.mcap`` file to create (the bag's single storage file, no metadata).
        robot: The run's robot; default as its scenario built it
            (:func:`fdi.robot_of_run.run_robot`).
        tf_rate_hz: Rate of ``/tf``, Hz; every k-th control step with
            ``k = round(1 / (dt · rate))``, at least 1.

    Returns:
        The path written (``out``).

    Raises:
        ExportError: ``out`` exists, the rate is not positive, or the robot's
            joints differ from the run's.
        OutputError: ``out``'s folder takes no files (checked first), or the bag
            cannot be written (nothing is left at ``out``).
        LogFormatError: ``run`` is a path that is no run log.
    """
    from rosbags.rosbag2 import CompressionFormat, CompressionMode, StoragePlugin, Writer
    from rosbags.typesys import Stores, get_typestore

    target = Path(out)
    if target.exists():
        raise ExportError(f"{target}: exists already; give a new folder or .mcap file name")
    check_free(target)  # its folder takes files
    if not tf_rate_hz > 0:
        raise ExportError(f"tf_rate_hz must be > 0 Hz, got {tf_rate_hz}")
    if not isinstance(run, Run):
        from fdi.io.runlog import load_run

        run = load_run(run)
    robot = _robot_of(run) if robot is None else robot
    names = _joint_names(run, robot)
    store = get_typestore(Stores.ROS2_JAZZY)
    single = target.suffix == ".mcap"
    # the bag is written beside the target (its file system) and renamed into place whole:
    # a bag folder with its metadata.yaml, or the single storage file
    with scratch_beside(target) as work:
        folder = work / (target.stem if single else target.name)
        try:
            writer = Writer(folder, version=9, storage_plugin=StoragePlugin.MCAP)
            writer.set_compression(CompressionMode.STORAGE, CompressionFormat.ZSTD)
            with writer:
                conns = {
                    topic: writer.add_connection(
                        topic,
                        msgtype,
                        typestore=store,
                        offered_qos_profiles=[_latched_qos()] if topic in _LATCHED else [],
                    )
                    for topic, msgtype in TOPICS.items()
                }
                for topic, stamp, msg in _messages(run, robot, names, store, tf_rate_hz):
                    writer.write(conns[topic], stamp, store.serialize_cdr(msg, TOPICS[topic]))
        except OSError as e:
            raise output_error(e, target) from e
        move_into_place(folder / f"{folder.name}.mcap" if single else folder, target)
    return target


def _robot_of(run: Run) -> Robot:
    if not (run.metadata.get("robot") or run.metadata.get("scenario")):
        raise ExportError(f"run {run.name!r} names no robot in its metadata; pass robot=")
    return run_robot(run)


def _joint_names(run: Run, robot: Robot) -> tuple[str, ...]:
    names = tuple(robot.joint_names)
    logged = run.metadata.get("joint_names")
    if logged is not None and tuple(logged) != names:
        raise ExportError(
            f"run {run.name!r} has joints {list(logged)}, robot {robot.name!r} has {list(names)}"
        )
    if run.q_meas.shape[1] != len(names):
        raise ExportError(
            f"run {run.name!r} has {run.q_meas.shape[1]} joints, robot {robot.name!r} "
            f"has {len(names)}"
        )
    return names


def _latched_qos() -> Any:
    from rosbags.interfaces import (
        Qos,
        QosDurability,
        QosHistory,
        QosLiveliness,
        QosReliability,
        QosTime,
    )

    zero = QosTime(0, 0)
    return Qos(
        QosHistory.KEEP_LAST,
        1,
        QosReliability.RELIABLE,
        QosDurability.TRANSIENT_LOCAL,
        zero,
        zero,
        QosLiveliness.AUTOMATIC,
        zero,
        False,
    )


def _messages(
    run: Run, robot: Robot, names: tuple[str, ...], store: Any, tf_rate_hz: float
) -> Iterator[tuple[str, int, Any]]:
    """``(topic, log time ns, message)`` in time order (ties: the order of :data:`TOPICS`)."""
    t = np.asarray(run.t, dtype=np.float64)
    stamps = EPOCH_NS + np.round(t * 1e9).astype(np.int64)
    dt = float(t[1] - t[0]) if len(t) > 1 else float(run.metadata.get("dt", 1e-3))
    every = max(1, round(1.0 / (dt * tf_rate_hz)))
    edges = frame_edges(robot)
    moving = tuple(e for e in edges if e.moving)
    fixed = tuple(e for e in edges if not e.moving)
    tf_rows = np.arange(0, len(t), every)
    trans, quat = edge_transforms(robot, np.asarray(run.q_meas)[tf_rows], moving)
    fixed_trans, fixed_quat = edge_transforms(robot, np.asarray(run.q_meas)[:1], fixed)
    diag = dict(_diagnostics(run, names, stamps))
    T = store.types
    string = T["std_msgs/msg/String"]
    urdf = robot.urdf_path.read_text() if robot.urdf_path is not None else ""
    yield "/robot_description", int(stamps[0]), string(data=urdf)
    yield (
        "/tf_static",
        int(stamps[0]),
        _tf(T, int(stamps[0]), fixed, fixed_trans[0], fixed_quat[0]),
    )
    js = T["sensor_msgs/msg/JointState"]
    q, v, eff, cmd = (
        np.ascontiguousarray(a, dtype=np.float64)
        for a in (run.q_meas, run.v_meas, run.tau_applied, run.tau_cmd)
    )
    empty = np.empty(0, dtype=np.float64)
    tf_at = {int(r): k for k, r in enumerate(tf_rows)}
    for i, stamp in enumerate(stamps.tolist()):
        header = _header(T, stamp)
        yield (
            "/joint_states",
            stamp,
            js(header=header, name=list(names), position=q[i], velocity=v[i], effort=eff[i]),
        )
        yield (
            "/joint_commands",
            stamp,
            js(header=header, name=list(names), position=empty, velocity=empty, effort=cmd[i]),
        )
        k = tf_at.get(i)
        if k is not None:
            yield "/tf", stamp, _tf(T, stamp, moving, trans[k], quat[k])
        for msg in diag.get(i, ()):
            yield "/diagnostics", stamp, msg(T)


def _header(T: Any, stamp_ns: int, frame: str = "") -> Any:
    sec, nsec = divmod(int(stamp_ns), 1_000_000_000)
    return T["std_msgs/msg/Header"](
        stamp=T["builtin_interfaces/msg/Time"](sec=sec, nanosec=nsec), frame_id=frame
    )


def _tf(T: Any, stamp: int, edges: tuple[Any, ...], trans: np.ndarray, quat: np.ndarray) -> Any:
    vec, rot = T["geometry_msgs/msg/Vector3"], T["geometry_msgs/msg/Quaternion"]
    tr, ts = T["geometry_msgs/msg/Transform"], T["geometry_msgs/msg/TransformStamped"]
    out = [
        ts(
            header=_header(T, stamp, e.parent),
            child_frame_id=e.child,
            transform=tr(
                translation=vec(x=float(p[0]), y=float(p[1]), z=float(p[2])),
                rotation=rot(x=float(r[0]), y=float(r[1]), z=float(r[2]), w=float(r[3])),
            ),
        )
        for e, p, r in zip(edges, trans, quat, strict=True)
    ]
    return T["tf2_msgs/msg/TFMessage"](transforms=out)


def _diagnostics(
    run: Run, names: tuple[str, ...], stamps: np.ndarray
) -> Iterator[tuple[int, list]]:
    """Per step index, builders of the ``/diagnostics`` messages published there."""
    out: dict[int, list] = {}
    hw = str(run.metadata.get("robot", ""))
    if run.labels is not None:
        from fdi.faults.registry import decode_labels

        labels = np.asarray(run.labels)
        kinds = decode_labels(labels, run.metadata.get("fault_codes"))
        change = np.ones(len(labels), dtype=bool)
        change[1:] = np.any(labels[1:] != labels[:-1], axis=1)
        for i in np.flatnonzero(change).tolist():
            row = [(names[j], int(labels[i, j]), str(kinds[i, j])) for j in range(len(names))]
            out.setdefault(i, []).append(_label_array(int(stamps[i]), row, hw))
    t = np.asarray(run.t)
    for event in run.events:
        i = min(int(np.searchsorted(t, event.time - 1e-12)), len(t) - 1)
        out.setdefault(i, []).append(_event_array(int(stamps[i]), event, names, hw))
    yield from sorted(out.items())


def _label_array(stamp: int, row: list[tuple[str, int, str]], hw: str) -> Any:
    def build(T: Any) -> Any:
        status, kv = T["diagnostic_msgs/msg/DiagnosticStatus"], T["diagnostic_msgs/msg/KeyValue"]
        return T["diagnostic_msgs/msg/DiagnosticArray"](
            header=_header(T, stamp),
            status=[
                status(
                    level=_ERROR if code else _OK,
                    name=f"fdi/fault/{joint}",
                    message=kind,
                    hardware_id=hw,
                    values=[kv(key="code", value=str(code))],
                )
                for joint, code, kind in row
            ],
        )

    return build


def _event_array(stamp: int, event: Event, names: tuple[str, ...], hw: str) -> Any:
    joint = event.joint or NO_JOINT

    def build(T: Any) -> Any:
        status, kv = T["diagnostic_msgs/msg/DiagnosticStatus"], T["diagnostic_msgs/msg/KeyValue"]
        level = _WARN if event.kind == "detection" else _OK
        return T["diagnostic_msgs/msg/DiagnosticArray"](
            header=_header(T, stamp),
            status=[
                status(
                    level=level,
                    name=f"fdi/event/{event.kind}",
                    message=event.message,
                    hardware_id=hw,
                    values=[
                        kv(key="time", value=repr(float(event.time))),
                        kv(key="joint", value=joint),
                        kv(key="value", value=repr(float(event.value))),
                    ],
                )
            ],
        )

    return build
