"""Isolation: which joint and which fault class, from a residual window around a detection.

The window holds the samples from a little before a detection (the healthy
reference, ``split`` samples) to some time after it. Scores per class, each in
[0, 1] and summing to 1 (see :mod:`fdi.isolate.signatures` for the features)::

    s_sens = squash(z_inc / z_sensor)            (1 with non-finite samples)
    s_torq = squash(z_r / z_torque)              z_r: largest residual RMS / its noise
    u      = 1 - squash(z_off / z_torque)        z_off: largest RMS / noise on the other joints
    one joint (mass u):  actuator  R²(r_j ~ tau_j) ; model change  R²(r_j ~ v_j) ;
                         external  the variation not explained (impulse, sine) ;
                         the constant rest split equally between actuator and external
    several (mass 1-u):  model change  payload-fit quality ; external  the rest
    scores = (1 - s_sens) s_torq (torque split) + s_sens (sensor) + the unexplained
             rest spread evenly

with ``squash(x) = x² / (1 + x²)``. The class is the best score (ties between
actuator and external go to :attr:`IsolatorConfig.constant_torque_class`); the
confidence is that score. The joint (from 1) is the one with the largest
inconsistency for a sensor fault, the one carrying the residual for a one-joint
torque, the outermost joint with a significant residual for a collision (the
contact link's parent joint), and 0 for a payload or no finding.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np

from fdi.errors import ConfigError
from fdi.faults.spec import FaultClass
from fdi.isolate.signatures import force_fit, inconsistency, line_fit, payload_fit
from fdi.observers.sensor_model import SensorNoise
from fdi.robot import Robot

__all__ = ["Isolation", "Isolator", "IsolatorConfig", "ResidualWindow"]

_CLASSES = tuple(FaultClass)


@dataclass(frozen=True)
class IsolatorConfig:
    """Isolation thresholds.

    Attributes:
        z_sensor: Inconsistency (in standard deviations) at which the sensor score is 0.5.
        z_torque: Residual RMS (in noise standard deviations) at which a torque finding
            is 0.5 sure.
        residual_floor: Floor of the residual noise per joint, as a fraction of the
            joint's effort limit (guards a noiseless or short reference).
        payload_angle: Largest angle between a fitted tool force and gravity for a payload,
            rad.
        fit_tolerance: Relative fit residual at which a fit's quality reaches 0.
        constant_torque_class: The class a constant one-joint torque (actuator bias or
            external step, indistinguishable) is given.
    """

    z_sensor: float = 8.0
    z_torque: float = 8.0
    residual_floor: float = 1e-3
    payload_angle: float = math.radians(15.0)
    fit_tolerance: float = 0.3
    constant_torque_class: FaultClass = FaultClass.ACTUATOR

    def __post_init__(self) -> None:
        for key in ("z_sensor", "z_torque", "residual_floor", "payload_angle", "fit_tolerance"):
            value = getattr(self, key)
            if not (math.isfinite(value) and value > 0.0):
                raise ConfigError(f"must be a finite number > 0, got {value}", key=key)
        if self.constant_torque_class not in (FaultClass.ACTUATOR, FaultClass.EXTERNAL):
            raise ConfigError(
                f"must be actuator or external, got {self.constant_torque_class.value}",
                key="constant_torque_class",
            )


@dataclass(frozen=True)
class ResidualWindow:
    """The series of one run around a detection, each ``(n, nv)`` unless stated.

    Attributes:
        residual: Momentum-observer residual, N m.
        q: Measured positions, rad.
        v: Measured velocities, rad/s.
        tau: Commanded torques, N m.
        split: Samples before the detection (the healthy reference), ``0 <= split < n``.
        nis: Kalman NIS ``(n,)`` (optional; reported only).
    """

    residual: np.ndarray
    q: np.ndarray
    v: np.ndarray
    tau: np.ndarray
    split: int = 0
    nis: np.ndarray | None = None

    def __post_init__(self) -> None:
        shape = np.shape(self.residual)
        for name in ("residual", "q", "v", "tau"):
            arr = np.asarray(getattr(self, name), dtype=np.float64)
            if arr.ndim != 2 or arr.shape != shape:
                raise ValueError(f"{name} must be (n, nv) like residual {shape}, got {arr.shape}")
            object.__setattr__(self, name, arr)
        if not 0 <= self.split < shape[0] - 1:
            raise ValueError(f"split must be in [0, {shape[0] - 1}) samples, got {self.split}")
        if self.nis is not None:
            object.__setattr__(self, "nis", np.asarray(self.nis, dtype=np.float64))


@dataclass(frozen=True)
class Isolation:
    """The isolated fault of one run.

    Attributes:
        joint: Joint index from 1, 0 when not attributable to one joint.
        fault_class: The class, ``None`` when nothing in the window stands out.
        confidence: Score of that class, in [0, 1].
        scores: Score per class, summing to 1.
        explanation: The features that decided, in words.
        features: The numbers behind them.
    """

    joint: int
    fault_class: FaultClass | None
    confidence: float
    scores: dict[FaultClass, float]
    explanation: str
    features: dict[str, float] = field(default_factory=dict)


def _squash(x: float) -> float:
    return x * x / (1.0 + x * x)


class Isolator:
    """Isolates faults on a robot from residual windows (see the module docstring).

    Args:
        robot: The nominal model (tool point Jacobians, effort limits, gravity).
        dt: Control period, s.
        noise: Sensor noise model (the inconsistency's variance).
        config: Thresholds.
    """

    def __init__(
        self,
        robot: Robot,
        dt: float,
        noise: SensorNoise,
        config: IsolatorConfig | None = None,
    ) -> None:
        if not (math.isfinite(dt) and dt > 0.0):
            raise ConfigError(f"must be a finite period > 0 s, got {dt}", key="dt")
        self.robot = robot
        self.dt = float(dt)
        self.config = config if config is not None else IsolatorConfig()
        self._var_q = noise.position_variance(robot.nv)
        self._var_v = noise.velocity_variance(robot.nv)
        self._floor = self.config.residual_floor * np.asarray(robot.effort_max, dtype=np.float64)
        self._g0 = np.array(robot.model.gravity.linear, dtype=np.float64)

    def isolate_many(self, windows: Sequence[ResidualWindow]) -> list[Isolation]:
        """Isolate each run of a batch (one window per run)."""
        return [self.isolate(w) for w in windows]

    def isolate(self, window: ResidualWindow) -> Isolation:
        """Isolate the fault of one window."""
        cfg = self.config
        w = window
        feats: dict[str, float] = {}
        if w.nis is not None and np.isfinite(w.nis[w.split :]).any():
            feats["nis_mean_over_nv"] = float(np.nanmean(w.nis[w.split :]) / self.robot.nv)
        bad = ~(np.isfinite(w.q) & np.isfinite(w.v))
        if bad.any():
            j = int(np.argmax(bad.sum(axis=0)))
            feats["nonfinite_fraction"] = float(bad.mean())
            scores = {c: 0.0 for c in _CLASSES}
            scores[FaultClass.SENSOR] = 1.0
            return Isolation(
                j + 1, FaultClass.SENSOR, 1.0, scores, "non-finite measurements", feats
            )

        # -- sensor: position/velocity inconsistency, post against pre ---------------------
        c, c_std = inconsistency(w.q, w.v, self.dt, self._var_q, self._var_v)
        ref = np.median(c[: w.split + 1], axis=0)
        z_inc_j = np.max(np.abs(c[w.split :] - ref) / c_std[w.split :], axis=0)
        j_inc = int(np.argmax(z_inc_j))
        z_inc = float(z_inc_j[j_inc])
        s_sens = _squash(z_inc / cfg.z_sensor)
        feats["z_inconsistency"] = z_inc

        # -- torque: residual on the post window against the reference ---------------------
        pre = w.residual[: w.split] if w.split >= 2 else w.residual[:1]
        base = pre.mean(axis=0)
        sigma = np.maximum(pre.std(axis=0), self._floor)
        dr = w.residual[w.split :] - base
        z_j = np.sqrt(np.mean(dr * dr, axis=0)) / sigma
        j_r = int(np.argmax(z_j))
        z_r = float(z_j[j_r])
        s_torq = _squash(z_r / cfg.z_torque)
        # u: the other joints stay within noise
        off = float(np.max(np.delete(z_j, j_r))) if self.robot.nv > 1 else 0.0
        u = 1.0 - _squash(off / cfg.z_torque)
        feats.update(z_residual=z_r, single_joint_share=u)

        q_post, tau_post, v_post = w.q[w.split :], w.tau[w.split :], w.v[w.split :]
        # one joint: command and velocity correlation
        _, b_tau, r2_tau = line_fit(tau_post[:, j_r], dr[:, j_r])
        r2_tau = r2_tau if -1.1 <= b_tau < 0.0 else 0.0
        _, b_v, r2_v = line_fit(v_post[:, j_r], dr[:, j_r])
        r2_v = r2_v if b_v < 0.0 else 0.0
        rj = dr[:, j_r]
        mean_sq = float(np.mean(rj * rj))
        varying = float(np.var(rj) / mean_sq) if mean_sq > 0 else 0.0
        s_act = r2_tau
        s_fric = min(r2_v, 1.0 - s_act)
        s_ext = max(0.0, varying - s_act - s_fric)
        rest = max(0.0, 1.0 - s_act - s_fric - s_ext)
        feats.update(r2_command=r2_tau, slope_command=b_tau, r2_velocity=r2_v, varying=varying)

        # several joints: tool force and payload fits
        jac_p = self.robot.jacobian(q_post)[:, :3, :]
        force, rho_f = force_fit(jac_p, dr)
        dm, rho_m = payload_fit(jac_p, self._g0, dr)
        fnorm = float(np.linalg.norm(force))
        angle = (
            math.acos(min(1.0, float(force @ self._g0) / (fnorm * float(np.linalg.norm(self._g0)))))
            if fnorm > 0
            else math.pi
        )
        q_pay = max(0.0, 1.0 - rho_m / cfg.fit_tolerance) if dm > 0 else 0.0
        if angle > cfg.payload_angle:
            q_pay = 0.0
        q_force = max(0.0, 1.0 - rho_f / cfg.fit_tolerance)
        feats.update(
            force_fit_residual=rho_f,
            payload_fit_residual=rho_m,
            payload_kg=dm,
            force_angle_to_gravity=angle,
        )

        # -- scores ----------------------------------------------------------------------
        torque = {
            FaultClass.ACTUATOR: u * (s_act + 0.5 * rest),
            FaultClass.EXTERNAL: u * (s_ext + 0.5 * rest) + (1.0 - u) * (1.0 - q_pay),
            FaultClass.MODEL_CHANGE: u * s_fric + (1.0 - u) * q_pay,
            FaultClass.SENSOR: 0.0,
        }
        found = 1.0 - (1.0 - s_sens) * (1.0 - s_torq)  # something stands out
        scores = {
            k: (1.0 - s_sens) * s_torq * torque[k] + (s_sens if k is FaultClass.SENSOR else 0.0)
            for k in _CLASSES
        }
        spread = (1.0 - sum(scores.values())) / len(_CLASSES)
        scores = {k: s + spread for k, s in scores.items()}

        best = max(scores.values())
        tied = [k for k in _CLASSES if scores[k] >= best - 1e-12]
        cls = cfg.constant_torque_class if cfg.constant_torque_class in tied else tied[0]
        if found < 0.5:
            return Isolation(0, None, best, scores, "no residual feature stands out", feats)
        if cls is FaultClass.SENSOR:
            joint, why = j_inc + 1, f"position/velocity inconsistency {z_inc:.1f} sigma"
        elif u >= 0.5 and not (cls is FaultClass.MODEL_CHANGE and q_pay > s_fric):
            joint = j_r + 1
            why = (
                f"residual on joint {joint} only (u = {u:.2f}); command R² {r2_tau:.2f}, "
                f"velocity R² {r2_v:.2f}, varying {varying:.2f}"
            )
        elif cls is FaultClass.MODEL_CHANGE:
            joint, why = 0, f"residual fits a tool mass of {dm:.2f} kg (fit residual {rho_m:.2f})"
        else:
            significant = np.nonzero(z_j >= cfg.z_torque)[0]
            joint = int(significant[-1]) + 1 if significant.size else j_r + 1
            why = (
                f"residual fits a tool force {np.round(force, 2).tolist()} N "
                f"(fit residual {rho_f:.2f}, quality {q_force:.2f})"
            )
        return Isolation(joint, cls, best, scores, why, feats)
