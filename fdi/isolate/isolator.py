"""Isolation: which joint and which fault class, from a residual window around a detection.

The window holds the samples from a little before a detection (the healthy
reference, ``split`` samples) to some time after it. Scores per class, each in
[0, 1] and summing to 1 (see :mod:`fdi.isolate.signatures` for the features)::

    s_sens = squash4(z_inc / z_sensor)           (1 with non-finite samples)
    s_torq = squash(z_r / z_torque)              z_r: largest residual RMS / its noise
    u      = 1 - squash(z_off / z_quiet)         z_off: largest RMS / noise on the other joints
    one joint (mass u):  r_j fitted by a constant torque (relative residual rho_c), plus
                         the filtered command (rho_t) or velocity (rho_v), slopes in range:
                         z_t = sqrt(rho_c² - rho_t²) rms / sigma sqrt(n K dt / 2), z_v alike
                         e_x = rho_x rms / sigma: what model x leaves, per sample
                         actuator  p_t = squash(z_t / z_variation) (1 - squash(e_t / z_variation))
                         model change  p_v alike ; only the larger of p_t, p_v is kept
                         external  (1 - p_t - p_v) p_e, p_e = squash(min e / z_variation)
                         (an impulse, a sine) ; the constant rest split
                         equally between actuator and external
    several (mass 1-u):  model change  payload-fit quality max(0, 1 - rho_m / tol), when
                         dm > 0 and the fitted tool force is within payload_angle of
                         gravity or fits worse than the payload ; external  the rest
    scores = (1 - s_sens) s_torq (torque split) + s_sens (sensor) + the unexplained
             rest spread evenly

The fit penalty ``1 - squash(e_t / z_variation)`` keeps the feedback loop's
answer to an external torque (the command follows ``-d`` with a lag, so a
zero-lag command fit leaves several noise sigmas per sample) from passing for an
actuator map of the command, which fits to the noise.

with ``squash(x) = x² / (1 + x²)`` and the sharper ``squash4(x) = x⁴ / (1 + x⁴)`` for
the inconsistency, a maximum over the window (about 3 sigma on a healthy one). The
class is the best score (actuator and external within ``tie_margin`` of each other
go to :attr:`IsolatorConfig.constant_torque_class`); the confidence is its score
and the margin its lead over its nearest rival class (actuator and external are
not rivals: :mod:`fdi.isolate.confidence`); below :attr:`IsolatorConfig.min_margin`
the isolation is low confidence.
The joint (from 1) is the one with the largest inconsistency for a sensor fault,
the one carrying the residual for a one-joint torque, the outermost joint with a
significant residual for a collision (the contact link's parent joint), and 0 for
a payload or no finding.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Generator
from dataclasses import dataclass, field
from typing import TypeVar, cast

import numpy as np

from fdi._fields import validated
from fdi.errors import ConfigError
from fdi.faults.spec import FaultClass
from fdi.isolate.confidence import MIN_MARGIN, margin
from fdi.isolate.signatures import (
    force_fit,
    inconsistency,
    observer_filter,
    payload_fit,
    regress,
)
from fdi.observers.sensor_model import SensorNoise
from fdi.robot import Robot

__all__ = ["STAGES", "Isolation", "Isolator", "IsolatorConfig", "ResidualWindow", "run_out"]

#: Parts of :meth:`Isolator.stages` (a window with non-finite samples: one).
STAGES = 6

_CLASSES = tuple(FaultClass)

T = TypeVar("T")


@validated
@dataclass(frozen=True)
class IsolatorConfig:
    """Isolation thresholds.

    Attributes:
        z_sensor: Inconsistency (in standard deviations) at which the sensor score is 0.5.
        z_torque: Residual RMS (in noise standard deviations) at which a torque finding
            is 0.5 sure.
        residual_floor: Floor of the residual noise per joint, as a fraction of the
            joint's effort limit (guards a noiseless or short reference).
        payload_angle: Largest angle between a fitted constant tool force and gravity for a
            payload, rad (unless the payload fit, with the tool's inertia, fits better).
        fit_tolerance: Relative fit residual at which a fit's quality reaches 0.
        observer_gain: The momentum observer's gain ``K``, 1/s (one value), to filter the
            command and velocity like the residual.
        z_variation: Size (in noise standard deviations) at which a one-joint residual's
            variation, explained by the command or velocity or unexplained, is 0.5 sure.
        z_quiet: RMS (noise standard deviations) at which another joint's residual is 0.5
            sure to be significant (the one-joint test).
        tie_margin: Scores within this of the best count as tied.
        constant_torque_class: The class a constant one-joint torque (actuator bias or
            external step, indistinguishable) is given.
        min_margin: Margin of the best class over its nearest rival
            (:func:`fdi.isolate.confidence.margin`) below which the isolation is
            reported as low confidence, in [0, 1].
        persistence_time: Time after a detection at which a payload isolation (a mass
            added at the tool) is confirmed, s: its torque must still be in the residual
            then (:mod:`fdi.isolate.persistence`), else the tool force has ended and
            was a collision. 0 confirms at the isolation itself.
    """

    z_sensor: float = 8.0
    z_torque: float = 2.0
    residual_floor: float = 1e-3
    payload_angle: float = math.radians(15.0)
    fit_tolerance: float = 0.3
    observer_gain: float = 100.0
    z_variation: float = 3.0
    z_quiet: float = 3.0
    tie_margin: float = 0.05
    constant_torque_class: FaultClass = FaultClass.ACTUATOR
    min_margin: float = MIN_MARGIN
    persistence_time: float = 0.2

    def __post_init__(self) -> None:
        for key in (
            "z_sensor",
            "z_torque",
            "residual_floor",
            "payload_angle",
            "fit_tolerance",
            "observer_gain",
        ):
            value = getattr(self, key)
            if not (math.isfinite(value) and value > 0.0):
                raise ConfigError(f"must be a finite number > 0, got {value}", key=key)
        if not (math.isfinite(self.persistence_time) and self.persistence_time >= 0.0):
            raise ConfigError(
                f"must be a finite number of seconds >= 0, got {self.persistence_time}",
                key="persistence_time",
            )
        if not (math.isfinite(self.min_margin) and 0.0 <= self.min_margin <= 1.0):
            raise ConfigError(f"must be in [0, 1], got {self.min_margin}", key="min_margin")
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
        margin: Score of the class less that of its nearest rival
            (:func:`fdi.isolate.confidence.margin`; 0 without a class).
        low_confidence: The margin is below :attr:`IsolatorConfig.min_margin`: the
            class is the best one, not a sure one.
    """

    joint: int
    fault_class: FaultClass | None
    confidence: float
    scores: dict[FaultClass, float]
    explanation: str
    features: dict[str, float] = field(default_factory=dict)
    margin: float = 0.0
    low_confidence: bool = False


def _squash(x: float, power: int = 2) -> float:
    """``x^p / (1 + x^p)``: 0 at 0, 0.5 at 1, towards 1 above."""
    xp = x**power
    return xp / (1.0 + xp)


class Isolator:
    """Isolates faults on a robot from residual windows (see the module docstring).

    Args:
        robot: The nominal model (tool point Jacobians, effort limits, gravity).
        dt: Control period, s.
        noise: Sensor noise model (the inconsistency's variance).
        config: Thresholds.
        velocity_weight: ``w`` of the position/velocity inconsistency (1: the toolkit's
            semi-implicit Euler plant; 1/2: a continuous plant, as in a recording),
            that of the consistency residual (:mod:`fdi.monitor.pipeline`).
    """

    def __init__(
        self,
        robot: Robot,
        dt: float,
        noise: SensorNoise,
        config: IsolatorConfig | None = None,
        velocity_weight: float = 1.0,
    ) -> None:
        if not (math.isfinite(dt) and dt > 0.0):
            raise ConfigError(f"must be a finite period > 0 s, got {dt}", key="dt")
        if not (math.isfinite(velocity_weight) and 0.0 <= velocity_weight <= 1.0):
            raise ConfigError(f"must be in [0, 1], got {velocity_weight}", key="velocity_weight")
        self.velocity_weight = float(velocity_weight)
        self.robot = robot
        self.dt = float(dt)
        self.config = config if config is not None else IsolatorConfig()
        self._var_q = noise.position_variance(robot.nv)
        self._var_v = noise.velocity_variance(robot.nv)
        self._floor = self.config.residual_floor * np.asarray(robot.effort_max, dtype=np.float64)
        self._kdt = self.config.observer_gain * self.dt
        if self._kdt > 1.0:
            raise ConfigError(
                f"K dt must be <= 1, got K = {self.config.observer_gain} 1/s at dt = {dt} s",
                key="observer_gain",
            )
        self._g0 = np.array(robot.model.gravity.linear, dtype=np.float64)
        #: Where the tool Jacobians of a window come from: ``robot.jacobian``, or a cache
        #: of the same values (:class:`fdi.monitor.jacobians.JacobianCache`).
        self.jacobian: Callable[[np.ndarray], np.ndarray] = robot.jacobian

    def isolate(self, window: ResidualWindow, averaged: bool = False) -> Isolation:
        """Isolate the fault of one window (``averaged``: see :meth:`stages`)."""
        return run_out(self.stages(window, averaged))

    def stages(
        self, window: ResidualWindow, averaged: bool = False
    ) -> Generator[None, None, Isolation]:
        """:meth:`isolate` in parts: each ``next`` runs one, the last returns the result.

        The features of :meth:`isolate` in their order, in :data:`STAGES` parts (the
        sensor test; the torque test; the one-joint fits of a constant and of the
        command; that of the velocity; the tool force fit; the payload fit and the
        scores; a window with non-finite samples ends at the first), for
        a caller that spreads one isolation over several control steps
        (:class:`fdi.monitor.BatchDiagnosis`). The result is :meth:`isolate`'s, the
        same operations in the same order.

        ``averaged`` (the second attempt of :mod:`fdi.isolate.retry`): the torque test
        takes per joint the larger of the residual's RMS and its mean shift over the
        post window against the noise averaged over ``n_eff = n K dt / 2`` samples,
        ``z_j = max(rms_j, |mean_j| sqrt(n_eff)) / sigma_j``: a constant torque that
        a longer window averages stands out by its mean where its RMS does not.
        """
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
                j + 1, FaultClass.SENSOR, 1.0, scores, "non-finite measurements", feats, margin=1.0
            )

        # -- sensor: position/velocity inconsistency, post against pre ---------------------
        c, c_std = inconsistency(w.q, w.v, self.dt, self._var_q, self._var_v, self.velocity_weight)
        ref = np.median(c[: w.split + 1], axis=0)
        z_inc_j = np.max(np.abs(c[w.split :] - ref) / c_std[w.split :], axis=0)
        j_inc = int(np.argmax(z_inc_j))
        z_inc = float(z_inc_j[j_inc])
        s_sens = _squash(z_inc / cfg.z_sensor, 4)  # a maximum over the window: sharper
        feats["z_inconsistency"] = z_inc

        yield
        # -- torque: residual on the post window against the reference ---------------------
        # robust reference: the detection may come some samples after the onset
        pre = w.residual[: w.split] if w.split >= 2 else w.residual[:1]
        base = np.median(pre, axis=0)
        sigma = np.maximum(1.4826 * np.median(np.abs(pre - base), axis=0), self._floor)
        dr = w.residual[w.split :] - base
        z_j = np.sqrt(np.mean(dr * dr, axis=0)) / sigma
        if averaged:
            # z_j = max(rms_j, |mean_j| sqrt(n_eff)) / sigma_j, n_eff = n K dt / 2
            n_eff = max(1.0, dr.shape[0] * self._kdt / 2.0)
            z_mean = np.abs(np.mean(dr, axis=0)) * math.sqrt(n_eff) / sigma
            feats["z_mean_shift"] = float(np.max(z_mean))
            z_j = np.maximum(z_j, z_mean)
        j_r = int(np.argmax(z_j))
        z_r = float(z_j[j_r])
        s_torq = _squash(z_r / cfg.z_torque)
        # u: the other joints stay within noise
        off = float(np.max(np.delete(z_j, j_r))) if self.robot.nv > 1 else 0.0
        u = 1.0 - _squash(off / cfg.z_quiet)
        feats.update(z_residual=z_r, single_joint_share=u)

        yield
        q_post, tau_post, v_post = w.q[w.split :], w.tau[w.split :], w.v[w.split :]
        # one joint: r_j ~ a + c f + b F[x] for x = tau_j (actuator) or v_j (friction)
        rj = dr[:, j_r]
        ones = np.ones(rj.shape[0])
        f1 = observer_filter(ones, self._kdt)
        _, rho_c = regress([ones, f1], rj)  # constant torque from the detection
        coef_t, rho_t = regress([ones, f1, observer_filter(tau_post[:, j_r], self._kdt)], rj)
        yield
        coef_v, rho_v = regress([ones, f1, observer_filter(v_post[:, j_r], self._kdt)], rj)
        # explained by the command or the velocity: RMS of the explained part against the
        # noise averaged over n_eff ~ n K dt / 2 independent samples of the filtered residual
        rms, sig = float(np.sqrt(np.mean(rj * rj))), float(sigma[j_r])
        root_n = math.sqrt(max(1.0, rj.shape[0] * self._kdt / 2.0))
        ok_t = -1.05 <= coef_t[2] < 0.0 and rho_t < cfg.fit_tolerance
        ok_v = coef_v[2] < 0.0 and rho_v < cfg.fit_tolerance
        z_t = math.sqrt(max(rho_c**2 - rho_t**2, 0.0)) * rms / sig * root_n if ok_t else 0.0
        z_v = math.sqrt(max(rho_c**2 - rho_v**2, 0.0)) * rms / sig * root_n if ok_v else 0.0
        # what a model leaves unexplained, per sample, in noise standard deviations: an
        # actuator map of the command (or a viscous term) fits to the noise; the feedback
        # loop's lagged answer to an external torque does not
        e_c, e_t, e_v = (rho * rms / sig for rho in (rho_c, rho_t, rho_v))
        fit_t = 1.0 - _squash(e_t / cfg.z_variation)
        fit_v = 1.0 - _squash(e_v / cfg.z_variation)
        p_t = _squash(z_t / cfg.z_variation) * fit_t
        p_v = _squash(z_v / cfg.z_variation) * fit_v
        p_t, p_v = (p_t, 0.0) if p_t >= p_v else (0.0, p_v)  # the better-founded of the two
        # variation nothing explains, per sample (an impulse, a sine): external
        z_e = min(e_c, e_t if ok_t else e_c, e_v if ok_v else e_c)
        p_e = _squash(z_e / cfg.z_variation)
        s_act, s_fric = p_t, p_v
        s_ext = (1.0 - p_t - p_v) * p_e
        rest = (1.0 - p_t - p_v) * (1.0 - p_e)  # a constant torque: actuator or external
        feats.update(z_command=z_t, z_velocity=z_v, z_unexplained=z_e)
        feats.update(command_unexplained=e_t, velocity_unexplained=e_v)
        feats.update(
            const_fit_residual=rho_c,
            command_fit_residual=rho_t,
            command_slope=float(coef_t[2]),
            velocity_fit_residual=rho_v,
            velocity_slope=float(coef_v[2]),
        )

        yield
        # several joints: tool force and payload fits
        jac_p = self.jacobian(q_post)[:, :3, :]
        force, rho_f = force_fit(jac_p, dr, self._kdt)
        yield
        # tool acceleration a_k = J_p,k (v_{k+1} - v_k) / dt (the last sample repeated)
        acc = np.diff(v_post, axis=0, append=v_post[-1:]) / self.dt
        acc[-1] = acc[-2] if acc.shape[0] > 1 else 0.0
        tool_acc = np.einsum("kij,kj->ki", jac_p, acc)
        dm, rho_m = payload_fit(jac_p, self._g0, dr, self._kdt, tool_acc)
        fnorm = float(np.linalg.norm(force))
        angle = (
            math.acos(min(1.0, float(force @ self._g0) / (fnorm * float(np.linalg.norm(self._g0)))))
            if fnorm > 0
            else math.pi
        )
        q_pay = max(0.0, 1.0 - rho_m / cfg.fit_tolerance) if dm > 0 else 0.0
        if angle > cfg.payload_angle and rho_m > rho_f:
            q_pay = 0.0  # neither along gravity nor better fitted with the tool's inertia
        q_force = max(0.0, 1.0 - rho_f / cfg.fit_tolerance)
        feats.update(
            force_fit_residual=rho_f,
            force_x=float(force[0]),
            force_y=float(force[1]),
            force_z=float(force[2]),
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

        cls = max(_CLASSES, key=lambda k: scores[k])
        pair = {FaultClass.ACTUATOR, FaultClass.EXTERNAL}
        if cls in pair and all(scores[k] >= scores[cls] - cfg.tie_margin for k in pair):
            cls = cfg.constant_torque_class  # the indistinguishable pair: the configured class
        best = scores[cls]
        gap = margin(scores, cls)  # margin = s_best - max over its rivals
        low = gap < cfg.min_margin
        feats["margin"] = gap
        # a tool collision's joint: the outermost with a significant residual (its link's parent)
        significant = np.nonzero(z_j >= cfg.z_quiet)[0]
        collision_joint = int(significant[-1]) + 1 if significant.size else j_r + 1
        feats["collision_joint"] = float(collision_joint)
        if found < 0.5:
            return Isolation(0, None, best, scores, "no residual feature stands out", feats)
        if cls is FaultClass.SENSOR:
            joint, why = j_inc + 1, f"position/velocity inconsistency {z_inc:.1f} sigma"
        elif u >= 0.5 and not (cls is FaultClass.MODEL_CHANGE and q_pay > s_fric):
            joint = j_r + 1
            why = (
                f"residual on joint {self.robot.joint_names[j_r]} only (u = {u:.2f}); "
                f"fit residual constant {rho_c:.2f}, with the command {rho_t:.2f} "
                f"(slope {coef_t[2]:.2f}), with the velocity {rho_v:.2f}"
            )
        elif cls is FaultClass.MODEL_CHANGE:
            joint, why = 0, f"residual fits a tool mass of {dm:.2f} kg (fit residual {rho_m:.2f})"
        else:
            joint = collision_joint
            why = (
                f"residual fits a tool force {np.round(force, 2).tolist()} N "
                f"(fit residual {rho_f:.2f}, quality {q_force:.2f})"
            )
        if low:
            why = f"low confidence (margin {gap:.2f} < {cfg.min_margin:g}): {why}"
        return Isolation(joint, cls, best, scores, why, feats, margin=gap, low_confidence=low)


def run_out(stages: Generator[None, None, T]) -> T:
    """The result of a computation's remaining stages (:meth:`Isolator.stages`), run at once."""
    while True:
        try:
            next(stages)
        except StopIteration as done:
            return cast(T, done.value)
