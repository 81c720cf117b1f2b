"""Kalman-filter disturbance observer: momentum plus a random-walk disturbance torque per joint.

State per row ``x = [p; d]`` (2 nv): the generalised momentum ``p = M(q) v`` (N m s)
and the disturbance torque ``d`` (N m), with ``dp/dt = tau + C^T v - g + d``. Like
the commanded torque, the disturbance is held over each control step, and it
walks between steps with intensity ``q_d`` per joint ((N m)²/s):
``d_k = d_{k-1} + w_k``, ``var(w_k) = q_d dt``. Over one step, exactly::

    x_k = F x_{k-1} + B u_{k-1} + w,   F = [[I, dt I], [0, I]],   B = [[dt I], [0]]
    Q   = [[Q_q, 0], [0, diag(q_d) dt]]
    z_k = H x_k + e,                   H = [I, 0],   z_k = M(q_k) v_meas,k
    R_k = M(q_k) diag(s_v²) M(q_k)

The input ``u_{k-1}`` is the mean of ``tau + C^T v - g`` over the step, in the exact
step form of :mod:`fdi.observers.terms`: ``dt u_{k-1} = (M_k - M_{k-1}) v_k + dt
(tau_{k-1} - C v - g)``. The noise covariances come from the sensor model
(:class:`fdi.observers.SensorNoise`): ``R_k`` from the velocity noise; ``Q_q = dt²
G diag(s_q² + h²/12) G^T``, with ``G = dg/dq`` at each row's first measured
configuration, from the position noise and the encoder step, which enter the
input through ``g(q)``. On ``arm2dof`` with the shipped sensors ``Q_q`` is about
1e-12 (N m s)² against ``R`` at 3e-6 and 3e-8 (N m s)²; the position noise's
share in ``M(q)`` is smaller still and left out.

The filter (:class:`fdi.observers.BatchKalmanFilter`, equal to filterpy's
``KalmanFilter`` on these matrices) starts at ``x_0 = [z_0; 0]``, ``P_0 =
blockdiag(R_0, diag(s_d0²))``, with no innovation at step 0. From step 1 it
predicts with ``u_{k-1}`` and corrects with ``z_k``, giving ``d_hat``, its
covariance, the innovation ``y = z - H x_prior`` and ``nis = y^T S^-1 y``, which
is chi-squared with nv degrees of freedom when the model holds. Rows with a
non-finite measurement skip the correction (``y`` and ``nis`` are NaN).

Choosing ``q_d``: in steady state the disturbance estimate follows a step with
a second-order response of natural frequency about ``(q_d / (R_ii dt))^(1/4)``
rad/s, so ``q_d`` trades noise on ``d_hat`` for speed; and since a fault-free
arm has a constant (zero) disturbance, the model's walk is not realised and the
mean NIS falls below nv as ``q_d`` grows. On ``arm2dof`` with the shipped
sensors (``R`` about 2.5e-6 and 1.1e-8 (N m s)²), ``q_d`` = 1e-3 (the default)
gives a fault-free mean NIS about 3 % below nv and a 90 % rise of ``d_hat`` on
joint 1 in about 0.1 s; 1e-2 gives 6 % and 60 ms; 1e-1 gives 10 % and 33 ms.
An abrupt fault shows at once in the innovations (NIS), before ``d_hat`` follows.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import pinocchio as pin

from fdi.errors import ConfigError
from fdi.observers.base import Observer
from fdi.observers.batch_kf import BatchKalmanFilter
from fdi.observers.sensor_model import SensorNoise, per_joint
from fdi.observers.terms import DynamicsTerms
from fdi.robot import Robot

__all__ = ["KalmanConfig", "KalmanObserver"]


def _check_positive(value: float | tuple[float, ...] | None, key: str) -> None:
    if value is None:
        return
    values = value if isinstance(value, tuple) else (value,)
    for i, x in enumerate(values):
        if not (math.isfinite(x) and x > 0.0):
            where = f"{key}[{i}]" if isinstance(value, tuple) else key
            raise ConfigError(f"must be a finite number > 0, got {x}", key=where)


@dataclass(frozen=True)
class KalmanConfig:
    """Disturbance model of the Kalman observer.

    Attributes:
        disturbance_intensity: ``q_d``, spectral density of the white noise driving the
            disturbance random walk, (N m)²/s, one value or one per joint: after 1 s the
            disturbance has drifted by ``sqrt(q_d)`` N m (1 sigma). See the module
            docstring for the trade-off.
        disturbance_prior_std: ``s_d0``, prior standard deviation of the disturbance at
            step 0, N m, one value or one per joint; ``None`` takes each joint's effort limit.
    """

    disturbance_intensity: float | tuple[float, ...] = 1.0e-3
    disturbance_prior_std: float | tuple[float, ...] | None = None

    def __post_init__(self) -> None:
        _check_positive(self.disturbance_intensity, "disturbance_intensity")
        _check_positive(self.disturbance_prior_std, "disturbance_prior_std")


class KalmanObserver(Observer):
    """Kalman-filter estimate of the disturbance torque (see the module docstring).

    Args:
        robot: The nominal model.
        dt: Control period, s.
        noise: Sensor noise; its velocity noise must be > 0 on every joint.
        config: Disturbance model.

    Raises:
        ConfigError: No velocity noise, a per-joint value of the wrong length, or no
            finite effort limit for the default prior.

    Attributes:
        kf: The batch filter; ``kf.F``, ``kf.B``, ``kf.H``, ``kf.Q`` are its matrices.
        z: The last measurement ``M(q) v_meas``, (B, nv), N m s.
        u: The last input, mean ``tau + C^T v - g`` over the step, (B, nv), N m.
        R: The last measurement covariance, (B, nv, nv), (N m s)².
    """

    needs_mass = True

    def __init__(
        self,
        robot: Robot,
        dt: float,
        noise: SensorNoise,
        config: KalmanConfig | None = None,
    ) -> None:
        super().__init__(robot, dt)
        nv = robot.nv
        self.noise = noise
        self.config = config if config is not None else KalmanConfig()
        self._var_v = noise.velocity_variance(nv)
        self._var_q = noise.position_variance(nv)
        if not np.all(self._var_v > 0.0):
            raise ConfigError(
                "the Kalman observer needs velocity noise > 0 on every joint (its measurement "
                f"covariance M diag(s_v^2) M must be positive definite), got {noise.velocity_std}",
                key="velocity_std",
            )
        q_d = per_joint(self.config.disturbance_intensity, nv, "disturbance_intensity")
        if self.config.disturbance_prior_std is None:
            if not np.all(np.isfinite(robot.effort_max) & (robot.effort_max > 0.0)):
                raise ConfigError(
                    f"robot {robot.name!r} has no finite effort limit on every joint "
                    f"({robot.effort_max.tolist()}); give disturbance_prior_std in N m",
                    key="disturbance_prior_std",
                )
            s_d0 = np.array(robot.effort_max, dtype=np.float64)
        else:
            s_d0 = per_joint(self.config.disturbance_prior_std, nv, "disturbance_prior_std")
        self._prior_var_d = s_d0**2
        eye, zero = np.eye(nv), np.zeros((nv, nv))
        F = np.block([[eye, self.dt * eye], [zero, eye]])
        B = np.vstack([self.dt * eye, zero])
        H = np.hstack([eye, zero])
        # Q = [[Q_q, 0], [0, diag(q_d) dt]]: d held over the step, var(d_k - d_{k-1}) = q_d dt
        self._q_walk = np.zeros((2 * nv, 2 * nv))
        self._q_walk[nv:, nv:] = np.diag(q_d * self.dt)
        self.kf = BatchKalmanFilter(F, H, B, self._q_walk)
        self._reset(1)

    def _reset(self, batch: int) -> None:
        nv = self.robot.nv
        self.kf.reset(np.zeros((batch, 2 * nv)), np.eye(2 * nv))
        self.kf.Q = np.array(np.broadcast_to(self._q_walk, (batch, 2 * nv, 2 * nv)))
        self.z = np.zeros((batch, nv))
        self.u = np.zeros((batch, nv))
        self.R = np.zeros((batch, nv, nv))

    @property
    def d_hat(self) -> np.ndarray:
        """Disturbance estimate, (B, nv), N m (the residual)."""
        return self._residual

    @property
    def d_cov(self) -> np.ndarray:
        """Covariance of the disturbance estimate, (B, nv, nv), (N m)²."""
        nv = self.robot.nv
        return self.kf.P[:, nv:, nv:]

    @property
    def d_std(self) -> np.ndarray:
        """Standard deviation of the disturbance estimate per joint, (B, nv), N m."""
        return np.sqrt(np.diagonal(self.d_cov, axis1=1, axis2=2))

    @property
    def innovation(self) -> np.ndarray:
        """Innovation ``z - H x_prior`` of the last step, (B, nv), N m s (NaN: no update)."""
        return self.kf.y

    @property
    def innovation_cov(self) -> np.ndarray:
        """Innovation covariance ``S``, (B, nv, nv), (N m s)²."""
        return self.kf.S

    @property
    def nis(self) -> np.ndarray:
        """Normalised innovation squared ``y^T S^-1 y``, (B,) (NaN: no update)."""
        return self.kf.nis

    def step(self, terms: DynamicsTerms) -> np.ndarray:
        """Predict and correct with the terms of this step; return ``d_hat`` (B, nv)."""
        nv = self.robot.nv
        mass = terms.mass
        # R_k = M_k diag(s_v^2) M_k^T
        R = np.einsum("bik,k,bjk->bij", mass, self._var_v, mass, out=self.R)
        np.copyto(self.z, terms.momentum)
        if terms.step == 0:
            self._start(terms)
        else:
            # u_{k-1} = du_k / dt, the mean of tau + C^T v - g over the step
            np.multiply(terms.input_increment, 1.0 / self.dt, out=self.u)
            self.kf.predict(self.u)
            self.kf.update(self.z, R, terms.measured)
        self._residual[...] = self.kf.x[:, nv:]
        return self._residual

    def _start(self, terms: DynamicsTerms) -> None:
        """x_0 = [z_0; 0], P_0 = blockdiag(R_0, diag(s_d0^2)); Q_q from dg/dq at q_0."""
        nv, b = self.robot.nv, terms.batch
        x0 = np.zeros((b, 2 * nv))
        x0[:, :nv] = self.z
        p0 = np.zeros((b, 2 * nv, 2 * nv))
        p0[:, :nv, :nv] = self.R
        p0[:, nv:, nv:] = np.diag(self._prior_var_d)
        self.kf.reset(x0, p0)
        self.kf.Q = np.array(np.broadcast_to(self._q_walk, (b, 2 * nv, 2 * nv)))
        for i in range(b):
            # Q_q = dt^2 G diag(s_q^2 + h^2/12) G^T, G = dg/dq
            grad = pin.computeGeneralizedGravityDerivatives(
                self.robot.model, self.robot.data, terms.q[i]
            )
            self.kf.Q[i, :nv, :nv] += self.dt**2 * (grad * self._var_q) @ grad.T
