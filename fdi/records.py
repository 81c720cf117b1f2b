"""The record layer: a run's time series, events, metadata and metrics (imports nothing of fdi)."""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

__all__ = ["DIAGNOSIS_SERIES", "Event", "Run", "SERIES"]

#: Names of the per-step arrays a :class:`Run` carries, with their shape after
#: the leading time axis (``"nv"`` stands for the number of joints).
SERIES: dict[str, tuple[int | str, ...]] = {
    "q": ("nv",),
    "v": ("nv",),
    "q_meas": ("nv",),
    "v_meas": ("nv",),
    "q_ref": ("nv",),
    "v_ref": ("nv",),
    "a_ref": ("nv",),
    "tau_cmd": ("nv",),
    "tau_applied": ("nv",),
    "gains": ("nv", 3),
    "ee_pos": (3,),
    "ee_ref": (3,),
}

#: Per-step arrays of the diagnosis, present when the run had it (else ``None``):
#: ``labels`` ground-truth fault codes per joint (0 healthy, see
#: :class:`fdi.faults.FaultType`); ``residual`` the momentum-observer residual
#: (N·m); ``d_hat`` and ``d_std`` the Kalman observer's disturbance estimate and
#: its standard deviation (N·m); ``nis`` its normalised innovation squared (``()``:
#: one value per step).
DIAGNOSIS_SERIES: dict[str, tuple[int | str, ...]] = {
    "labels": ("nv",),
    "residual": ("nv",),
    "d_hat": ("nv",),
    "d_std": ("nv",),
    "nis": (),
}


@dataclass(frozen=True)
class Event:
    """Something that happened at one instant of a run.

    Attributes:
        time: Seconds from the start of the run.
        kind: Short machine-readable kind, e.g. ``"disturbance_onset"``,
            ``"disturbance_end"``, ``"limit_violation"``.
        joint: Joint index from 1, or 0 when the event concerns no single joint.
        value: The event's magnitude in its natural unit (0 when none).
        message: Human-readable description.
    """

    time: float
    kind: str
    joint: int = 0
    value: float = 0.0
    message: str = ""


@dataclass
class Run:
    """Arrays of one closed-loop run, sampled at every control step.

    Shapes: ``t`` is ``(n,)``; joint-space series are ``(n, nv)``; ``gains`` is
    ``(n, nv, 3)`` holding ``Kp, Ki, Kd`` per joint; ``ee_pos`` and ``ee_ref``
    are ``(n, 3)`` in metres in the world frame. Angles in rad, velocities in
    rad/s, torques in N·m.

    Attributes:
        name: Run name (scenario name plus a suffix for the controller).
        t: Time since the start of the run, s.
        q: True joint positions.
        v: True joint velocities.
        q_meas: Measured joint positions (noise, quantisation, sensor faults).
        v_meas: Measured joint velocities.
        q_ref: Reference joint positions (with any reference disturbance).
        v_ref: Reference joint velocities.
        a_ref: Reference joint accelerations.
        tau_cmd: Controller output.
        tau_applied: Torque acting on the plant (after actuator faults and
            saturation).
        gains: Controller gains ``Kp, Ki, Kd`` per joint and step.
        ee_pos: True end-effector position.
        ee_ref: Nominal end-effector reference (without reference disturbance).
        events: Events in time order.
        metadata: Scenario, seed, versions, and run notes (JSON-compatible).
        metrics: Scalar summaries (JSON-compatible).
        status: ``"ok"`` or ``"diverged"``.
        path: The run's log file, when it was written.
        labels: Ground-truth fault code per step and joint (0 healthy), or ``None``.
        residual: Momentum-observer residual, N·m, or ``None``.
        d_hat: Kalman disturbance-torque estimate, N·m, or ``None``.
        d_std: Its standard deviation, N·m, or ``None``.
        nis: Kalman normalised innovation squared ``(n,)``, or ``None``.
    """

    name: str
    t: np.ndarray
    q: np.ndarray
    v: np.ndarray
    q_meas: np.ndarray
    v_meas: np.ndarray
    q_ref: np.ndarray
    v_ref: np.ndarray
    a_ref: np.ndarray
    tau_cmd: np.ndarray
    tau_applied: np.ndarray
    gains: np.ndarray
    ee_pos: np.ndarray
    ee_ref: np.ndarray
    events: list[Event] = field(default_factory=list)
    metadata: dict[str, Any] = field(default_factory=dict)
    metrics: dict[str, Any] = field(default_factory=dict)
    status: str = "ok"
    path: Path | None = None
    labels: np.ndarray | None = None
    residual: np.ndarray | None = None
    d_hat: np.ndarray | None = None
    d_std: np.ndarray | None = None
    nis: np.ndarray | None = None

    @property
    def n_steps(self) -> int:
        """Number of control steps."""
        return int(self.t.shape[0])

    @property
    def nv(self) -> int:
        """Number of joints."""
        return int(self.q.shape[1])

    @property
    def error(self) -> np.ndarray:
        """Joint tracking error ``q_ref - q`` (true state), rad, ``(n, nv)``."""
        return self.q_ref - self.q

    @property
    def ee_error(self) -> np.ndarray:
        """End-effector tracking error ``ee_ref - ee_pos``, m, ``(n, 3)``."""
        return self.ee_ref - self.ee_pos
