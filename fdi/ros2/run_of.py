"""A recording as a :class:`~fdi.records.Run`: what identification and the run log read.

A recording has no reference and no true state: the run's ``q_meas`` and
``v_meas`` are the recorded samples (NaN where a grid point is lost), its
``q`` and ``v`` the same held over lost points (what the 3D scene draws),
its reference the recorded motion itself (``q_ref = q``, ``v_ref = v``,
``a_ref = 0``: no tracking error is claimed), its ``tau_cmd`` and
``tau_applied`` the torque input, and its gains zero.
"""

from __future__ import annotations

import numpy as np

from fdi._version import __version__
from fdi.records import Run
from fdi.robot import Robot
from fdi.ros2.observe import hold_finite
from fdi.ros2.recording import Recording

__all__ = ["recording_run"]


def recording_run(
    rec: Recording,
    robot: Robot,
    tau: np.ndarray,
    *,
    name: str,
    ee_pos: np.ndarray | None = None,
) -> Run:
    """The recording as a run of ``robot`` with the torque input ``tau (n, nv)``.

    Args:
        rec: The recording.
        robot: Its arm.
        tau: The torque input, N·m.
        name: The run's name.
        ee_pos: Tool positions ``(n, 3)``, m (default zeros).
    """
    n, nv = rec.q.shape
    q, v = hold_finite(rec.q), hold_finite(rec.v)
    ee = np.zeros((n, 3)) if ee_pos is None else ee_pos
    return Run(
        name=name,
        t=np.asarray(rec.t, dtype=float),
        q=q,
        v=v,
        q_meas=np.asarray(rec.q, dtype=float),
        v_meas=np.asarray(rec.v, dtype=float),
        q_ref=q,
        v_ref=v,
        a_ref=np.zeros((n, nv)),
        tau_cmd=np.asarray(tau, dtype=float),
        tau_applied=np.asarray(tau, dtype=float),
        gains=np.zeros((n, nv, 3)),
        ee_pos=ee,
        ee_ref=ee,
        metadata={
            "robot": robot.name,
            "joint_names": list(robot.joint_names),
            "dt": rec.dt,
            "package_version": __version__,
            "recording": {
                "source": rec.source,
                "topic": rec.topic,
                "effort_topic": rec.effort_topic,
                "rate_hz": rec.rate_hz,
                "stamp0_ns": int(rec.stamp0_ns),
                "torque_constants": None
                if rec.torque_constants is None
                else list(rec.torque_constants),
                "counts": rec.counts.as_dict(),
            },
        },
    )
