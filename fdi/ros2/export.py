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
- ``/diagnostics`` (``diagnostic_msgs/msg/DiagnosticArray``): the diagnosis'
  state as ``diagnostic_updater`` publishes it, at ``diagnostics_rate_hz`` for
  the whole run, each message at the worst level of its period: a status
  ``fdi/diagnosis`` (OK when the primary detector was quiet, WARN when it
  alarmed and nothing is isolated, ERROR when it alarmed with an isolation,
  whose class, joint and confidence are its message) and one ``fdi/joint/<name>``
  per joint (ERROR on the isolated joint then, OK otherwise); plus one status
  per diagnosis event at its time (detections WARN, isolations ERROR, the rest
  OK) with its joint, value and text as key-values
  (:mod:`fdi.ros2.export_diagnostics`);
- ``/fdi/ground_truth`` (``diagnostic_msgs/msg/DiagnosticArray``): the injected
  faults, which a real arm's bag does not have: one status per joint at the start
  and at every change of the ground-truth fault label (level ERROR while a fault
  is active, its type as the message), and the fault onset and end events.

The bag's format and message definitions follow the ROS 2 distribution that is
to read it (:data:`fdi.ros2.DISTROS`: version 8 for Humble, 9 for Jazzy), and the
metadata's ``ros_distro`` names it.
"""

from __future__ import annotations

from collections.abc import Iterator
from pathlib import Path
from typing import Any, Literal

import numpy as np

from fdi._output import check_free, move_into_place, output_error, scratch_beside
from fdi.errors import ExportError
from fdi.io.encode import EPOCH_NS
from fdi.kinematics.frames import edge_transforms, frame_edges
from fdi.records import Run
from fdi.robot import Robot
from fdi.robot_of_run import run_robot
from fdi.ros2 import DEFAULT_DISTRO, DISTROS
from fdi.ros2.export_diagnostics import diagnosis_messages, ros_header

__all__ = ["DEFAULT_DISTRO", "DISTROS", "TOPICS", "export_run"]

#: Topic -> message type of an exported bag.
TOPICS: dict[str, str] = {
    "/joint_states": "sensor_msgs/msg/JointState",
    "/joint_commands": "sensor_msgs/msg/JointState",
    "/tf": "tf2_msgs/msg/TFMessage",
    "/tf_static": "tf2_msgs/msg/TFMessage",
    "/robot_description": "std_msgs/msg/String",
    "/diagnostics": "diagnostic_msgs/msg/DiagnosticArray",
    "/fdi/ground_truth": "diagnostic_msgs/msg/DiagnosticArray",
}

_LATCHED = ("/tf_static", "/robot_description")


def export_run(
    run: Run | str | Path,
    out: str | Path,
    *,
    robot: Robot | None = None,
    tf_rate_hz: float = 100.0,
    distro: str = DEFAULT_DISTRO,
    diagnostics_rate_hz: float = 1.0,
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
        distro: ROS 2 distribution to read the bag, a key of :data:`DISTROS`.
        diagnostics_rate_hz: Rate of the ``/diagnostics`` state, Hz (every k-th
            step as for ``/tf``; published at once when the state changes too).

    Returns:
        The path written (``out``).

    Raises:
        ExportError: ``out`` exists, a rate is not positive, the distribution is
            unknown, or the robot's joints differ from the run's.
        OutputError: ``out``'s folder takes no files (checked first), or the bag
            cannot be written (nothing is left at ``out``).
        LogFormatError: ``run`` is a path that is no run log.
    """
    from rosbags.rosbag2 import CompressionFormat, CompressionMode
    from rosbags.typesys import Stores, get_typestore

    target = Path(out)
    if target.exists():
        raise ExportError(f"{target}: exists already; give a new folder or .mcap file name")
    check_free(target)  # its folder takes files
    if not tf_rate_hz > 0:
        raise ExportError(f"tf_rate_hz must be > 0 Hz, got {tf_rate_hz}")
    if not diagnostics_rate_hz > 0:
        raise ExportError(f"diagnostics_rate_hz must be > 0 Hz, got {diagnostics_rate_hz}")
    if distro not in DISTROS:
        raise ExportError(f"distro {distro!r} is not one of {sorted(DISTROS)}")
    version, store_name = DISTROS[distro]
    if not isinstance(run, Run):
        from fdi.io.runlog import load_run

        run = load_run(run)
    robot = _robot_of(run) if robot is None else robot
    names = _joint_names(run, robot)
    store = get_typestore(Stores[store_name])
    single = target.suffix == ".mcap"
    # the bag is written beside the target (its file system) and renamed into place whole:
    # a bag folder with its metadata.yaml, or the single storage file
    with scratch_beside(target) as work:
        folder = work / (target.stem if single else target.name)
        try:
            writer = _writer(folder, version, distro)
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
                messages = _messages(run, robot, names, store, tf_rate_hz, diagnostics_rate_hz)
                for topic, stamp, msg in messages:
                    writer.write(conns[topic], stamp, store.serialize_cdr(msg, TOPICS[topic]))
        except OSError as e:
            raise output_error(e, target) from e
        move_into_place(folder / f"{folder.name}.mcap" if single else folder, target)
    return target


def _writer(folder: Path, version: Literal[8, 9], distro: str) -> Any:
    """A rosbag2 MCAP writer whose metadata (``metadata.yaml`` and the MCAP's own) name ``distro``.

    The ``rosbags`` writer names itself as ``ros_distro``; the bag says which
    distribution it was written for instead, as ``ros2 bag record`` does.
    """
    from rosbags.rosbag2 import StoragePlugin, Writer

    mine = f"ros_distro: {distro}"

    class DistroWriter(Writer):
        def close(self) -> None:
            storage = self.storage
            if storage is not None:
                close = storage.close

                def named(version: int, metadata: str) -> None:
                    close(version, metadata.replace(_WRITER_DISTRO, mine))

                storage.close = named  # type: ignore[method-assign]
            super().close()
            text = self.metapath.read_text("utf8")
            self.metapath.write_text(text.replace(_WRITER_DISTRO, mine), "utf8")

    return DistroWriter(folder, version=version, storage_plugin=StoragePlugin.MCAP)


#: The ``ros_distro`` line the ``rosbags`` writer puts in the metadata it writes.
_WRITER_DISTRO = "ros_distro: rosbags"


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
    run: Run,
    robot: Robot,
    names: tuple[str, ...],
    store: Any,
    tf_rate_hz: float,
    diagnostics_rate_hz: float,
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
    diag = diagnosis_messages(run, names, stamps, max(1, round(1.0 / (dt * diagnostics_rate_hz))))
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
        header = ros_header(T, stamp)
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
        for topic, build in diag.get(i, ()):
            yield topic, stamp, build(T)


def _tf(T: Any, stamp: int, edges: tuple[Any, ...], trans: np.ndarray, quat: np.ndarray) -> Any:
    vec, rot = T["geometry_msgs/msg/Vector3"], T["geometry_msgs/msg/Quaternion"]
    tr, ts = T["geometry_msgs/msg/Transform"], T["geometry_msgs/msg/TransformStamped"]
    out = [
        ts(
            header=ros_header(T, stamp, e.parent),
            child_frame_id=e.child,
            transform=tr(
                translation=vec(x=float(p[0]), y=float(p[1]), z=float(p[2])),
                rotation=rot(x=float(r[0]), y=float(r[1]), z=float(r[2]), w=float(r[3])),
            ),
        )
        for e, p, r in zip(edges, trans, quat, strict=True)
    ]
    return T["tf2_msgs/msg/TFMessage"](transforms=out)
