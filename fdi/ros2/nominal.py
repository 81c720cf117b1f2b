"""What the nominal (fault-free) data of a recorded arm gives the diagnosis.

- the torque input of a recording (:func:`torque_input`);
- the sensor noise the observers assume (:func:`estimate_noise`);
- the runs the arm is identified on (:func:`identification_runs`);
- the detectors' calibration on the observers' outputs (:func:`calibrate_nominal`);
- a recording as a :class:`~fdi.records.Run` (:func:`recording_run`), what
  identification and the run log read. A recording has no reference and no
  true state: the run's ``q_meas`` and ``v_meas`` are the recorded samples (NaN
  where a grid point is lost), its ``q`` and ``v`` the same held over lost
  points (what the 3D scene draws), its reference the recorded motion itself
  (``q_ref = q``, ``v_ref = v``, ``a_ref = 0``: no tracking error is claimed),
  its ``tau_cmd`` and ``tau_applied`` the torque input, and its gains zero.
"""

from __future__ import annotations

import dataclasses
import hashlib
from collections.abc import Mapping

import numpy as np

from fdi._version import __version__
from fdi.detect.calibration_set import CalibrationSet
from fdi.errors import ConfigError, RecordingError
from fdi.monitor.spec import DiagnosisSpec
from fdi.monitor.wiring import calibrate_series
from fdi.observers.sensor_model import SensorNoise
from fdi.records import Run
from fdi.robot import Robot
from fdi.ros2.observe import hold_finite
from fdi.ros2.recording import Recording

__all__ = [
    "IDENTIFY_BLOCK",
    "IDENTIFY_SECONDS",
    "NOISE_FLOOR",
    "calibrate_nominal",
    "estimate_noise",
    "identification_runs",
    "recording_rows",
    "recording_run",
    "torque_input",
]

#: Identification reads at most this much of the nominal data, s, in blocks of
#: :data:`IDENTIFY_BLOCK` s spread evenly over it (its fit costs time in proportion
#: to the samples; ten seconds of a 7-joint arm are 35k equations for 84 parameters).
IDENTIFY_SECONDS = 10.0
IDENTIFY_BLOCK = 2.0
#: Floors of the estimated noise (the Kalman observer needs a velocity noise > 0).
NOISE_FLOOR = (1e-8, 1e-6)  # rad, rad/s


def torque_input(rec: Recording) -> np.ndarray:
    """The torque the observers see: the commanded effort if read, else the measured one.

    Raises:
        RecordingError: The chosen effort was never recorded.
    """
    if rec.effort_cmd is not None:
        if not np.isfinite(rec.effort_cmd).any():
            raise RecordingError(f"commanded-effort topic {rec.effort_topic!r}: no finite effort")
        return rec.effort_cmd
    if rec.effort_missing or not np.isfinite(rec.effort).any():
        raise RecordingError(
            f"topic {rec.topic!r} carries no effort; give a commanded-effort topic "
            "(--effort-topic) to diagnose on the command"
        )
    return rec.effort


def estimate_noise(rec: Recording) -> SensorNoise:
    """Per-joint position and velocity noise from the third differences of a recording.

    For white noise of standard deviation ``s``, ``Δ³x`` has variance ``20 s²``,
    while a smooth motion adds only ``x''' dt³``; the robust scale
    ``1.4826 MAD(Δ³x)`` is used so that a few steps do not count. Quantisation
    counts as noise (its ``h² / 12`` is in the estimate).
    """

    def sigma(x: np.ndarray, floor: float) -> tuple[float, ...]:
        d3 = np.diff(x, n=3, axis=0)
        out = []
        for j in range(x.shape[1]):
            col = d3[:, j][np.isfinite(d3[:, j])]
            s = 1.4826 * float(np.median(np.abs(col - np.median(col)))) if len(col) else 0.0
            out.append(max(s / np.sqrt(20.0), floor))
        return tuple(out)

    return SensorNoise(
        position_std=sigma(rec.q, NOISE_FLOOR[0]), velocity_std=sigma(rec.v, NOISE_FLOOR[1])
    )


def identification_runs(rec: Recording, robot: Robot, tau: np.ndarray) -> list[Run]:
    """The nominal data as runs for :func:`fdi.identify.identify`.

    At most :data:`IDENTIFY_SECONDS` of it, in blocks of :data:`IDENTIFY_BLOCK` s
    spread evenly over it; each block is filtered on its own and its ends are
    dropped (:mod:`fdi.identify.samples`).
    """
    block = max(1, int(round(IDENTIFY_BLOCK / rec.dt)))
    n_blocks = max(1, int(IDENTIFY_SECONDS / IDENTIFY_BLOCK))
    if rec.n <= block * n_blocks:
        return [recording_run(rec, robot, tau, name="nominal")]
    starts = np.linspace(0, rec.n - block, n_blocks).astype(int)
    runs = []
    for i, s0 in enumerate(starts.tolist()):
        part = recording_rows(rec, slice(s0, s0 + block))
        runs.append(recording_run(part, robot, tau[s0 : s0 + block], name=f"nominal-{i}"))
    return runs


def recording_rows(rec: Recording, rows: slice) -> Recording:
    """Grid points ``rows`` of a recording (for identification and noise)."""
    cmd = None if rec.effort_cmd is None else rec.effort_cmd[rows]
    return dataclasses.replace(
        rec,
        t=rec.t[rows],
        q=rec.q[rows],
        v=rec.v[rows],
        effort=rec.effort[rows],
        effort_cmd=cmd,
        lost=rec.lost[rows],
    )


def calibrate_nominal(
    series: Mapping[str, np.ndarray],
    stop: int,
    spec: DiagnosisSpec,
    *,
    robot: Robot,
    dt: float,
    source: str,
) -> CalibrationSet:
    """Every detector of ``spec`` fitted on the first ``stop`` points of the nominal ``series``.

    Raises:
        ConfigError: Too little nominal data to fit on (named with its length).
    """
    batched = {k: np.asarray(v)[:stop, None] for k, v in series.items()}
    digest = hashlib.sha256(source.encode()).hexdigest()[:16]
    try:
        return calibrate_series(
            spec,
            batched,
            dt=dt,
            robot=robot.name,
            joint_names=robot.joint_names,
            fingerprint=digest,
            source=source,
        )
    except ConfigError as e:
        raise ConfigError(
            f"the nominal data ({source}, {stop * dt:g} s) does not calibrate the detectors: "
            f"{e}; give a longer fault-free recording",
            key="nominal",
        ) from e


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
