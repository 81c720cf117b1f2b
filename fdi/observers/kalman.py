"""Kalman-filter disturbance observer: momentum plus a random-walk disturbance torque per joint.

State per row ``x = [p; d]`` (2 nv): the generalised momentum ``p = M(q) v`` (N m s)
and the disturbance torque ``d`` (N m), with ``dp/dt = tau + C^T v - g + d``. Like
the commanded torque, the disturbance is held over each control step, and it
walks between steps with intensity ``q_d`` per joint ((N m)²/s):
``d_k = d_{k-1} + w_k``, ``var(w_k) = q_d dt``. Over one step, exactly::

    x_k = F x_{k-1} + B u_{k-1} + w,   F = [[I, dt I], [0, I]],   B = [[dt I], [0]]
    Q   = [[Q_q, 0], [0, diag(q_d) dt]] + B diag(s_tau²) B^T
    z_k = H x_k + e,                   H = [I, 0],   z_k = M(q_k) v_meas,k
    R   = M(q) diag(s_v²) M(q)

The input ``u_{k-1}`` is the mean of ``tau + C^T v - g`` over the step, in the exact
step form of :mod:`fdi.observers.terms`: ``dt u_{k-1} = (M_k - M_{k-1}) v_k + dt
(tau_{k-1} - C v - g)``. The noise covariances come from the sensor model
(:class:`fdi.observers.SensorNoise`): ``R`` from the velocity noise, with ``M(q)``
evaluated every ``mass_every`` steps (in 10 ms at its speed limit of 0.52 rad/s,
the mass matrix of ``arm2dof`` changes by under 0.1 % in norm); and
``Q_q = dt² G diag(s_q² + h²/12) G^T``, with ``G = dg/dq`` at each row's first
measured configuration, from the position noise and the encoder step, which
enter the input through ``g(q)``. The measured torque is an input with noise
too: ``tau_{k-1}`` in ``u_{k-1}`` carries the torque measurement's white noise
(``[sensors.torque] noise_std``, the σ ``s_tau`` the plant draws it with:
:class:`fdi.observers.SensorNoise`), which enters the momentum through the input
matrix as ``B diag(s_tau²) B^T = blockdiag(dt² diag(s_tau²), 0)``
(``KalmanSpec.input_noise``; ``s_tau = 0`` when the observers read the command).
On ``arm2dof`` with the shipped sensors ``Q_q`` is about 1e-12 (N m s)² and the
torque term ``dt² s_tau²`` 7.4e-7 and 7.3e-8 (N m s)² (motor current, s_tau =
0.86 and 0.27 N m), against ``R`` at 2.5e-6 and 1.1e-8 (N m s)²; the position
noise's share in ``M(q)`` is smaller still and left out.

Computation. The filter starts at ``x_0 = [z_0; 0]``, ``P_0 = blockdiag(R_0,
diag(s_d0²))``, with no innovation at step 0 (``y = 0``, ``nis = 0``). Since
``z_k - z_{k-1} - dt u_{k-1} = dt raw_k`` (the momentum balance of
:mod:`fdi.observers.terms`), the filter runs on the measured-minus-estimated
momentum ``e = z - p_hat`` and needs neither ``z`` nor ``M`` at every step; with
``P = [[A, C], [C^T, D]]``, ``Q_pp = Q_q + dt² diag(s_tau²)`` (the momentum
block of ``Q``) and vectors and blocks stored batch-last::

    predict:  A = A + dt (C + C^T) + dt² D + Q_pp ;  C = C + dt D ;  D = D + diag(q_d) dt
    update:   y = e + dt (raw_k - d_hat)                   (= z_k - H x_prior)
              S = A + R ;  K_p = A S^-1 ;  K_d = C^T S^-1
              e = (I - K_p) y ;  d_hat = d_hat + K_d y ;  nis = y^T S^-1 y
              A = A - K_p A ;  C = C - K_p C ;  D = D - K_d C     (P = P - K S K^T)

which is filterpy's ``KalmanFilter`` on ``F, B, H, Q, R`` fed with ``z_k`` and
``u_{k-1}`` (the tests check every step to 1e-10). ``nis`` is chi-squared with nv
degrees of freedom when the model holds. Rows with a non-finite measurement
skip the correction (``y`` and ``nis`` are NaN), predicting from the held sample.
:meth:`KalmanObserver.use_compiled` runs the same step as a numba kernel per row
(:mod:`fdi.observers._kalman_kernel`; a diagnosis switches it with
``[diagnosis] compiled``).

Choosing ``q_d``: in steady state the disturbance estimate follows a step with
a second-order response of natural frequency about ``(q_d / (R_ii dt))^(1/4)``
rad/s, so ``q_d`` trades noise on ``d_hat`` for speed; and since a fault-free
arm has a constant (zero) disturbance, the model's walk is not realised and the
mean NIS falls below nv as ``q_d`` grows. On ``arm2dof`` with the shipped
sensors, ``q_d`` = 1e-3 (the default) gives a fault-free mean NIS about 3.5 %
below nv and brings ``d_hat`` within 1 % of a step in about 0.3 s (15 % off after
0.1 s); 1e-2 gives 6 % below nv and a 90 % rise in 60 ms. An abrupt fault shows
at once in the innovations (NIS), before ``d_hat`` follows.
On an arm its model does not fit exactly the model error is a disturbance too,
and 1e-3 can be far too small for it (NIS many times nv);
``disturbance_intensity = "calibrated"`` fits ``q_d`` on fault-free runs of the
arm so that the NIS is consistent (:mod:`fdi.sim.calibration_kalman`). With the
input-noise term the torque measurement's noise is accounted for in ``Q``, and
the fitted ``q_d`` covers only the disturbance and the model error.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from types import ModuleType
from typing import ClassVar

import numpy as np
import pinocchio as pin

from fdi import _interrupt
from fdi._fields import validated
from fdi.errors import ConfigError
from fdi.observers._batched import inv_last, mm_last, mv_last, symmetrise_last
from fdi.observers.base import Observer
from fdi.observers.sensor_model import SensorNoise, per_joint
from fdi.observers.terms import DynamicsTerms
from fdi.robot import Robot

__all__ = ["CALIBRATED", "DEFAULT_INTENSITY", "KalmanObserver", "KalmanSpec"]

#: The default ``q_d``, (N m)²/s: the response chosen for an exact model (module docstring).
DEFAULT_INTENSITY = 1.0e-3

#: ``disturbance_intensity`` fitted on fault-free runs of the scenario's arm
#: (:mod:`fdi.sim.calibration_kalman`) before its detectors are calibrated.
CALIBRATED = "calibrated"


def _check_positive(value: float | tuple[float, ...] | None, key: str) -> None:
    if value is None:
        return
    values = value if isinstance(value, tuple) else (value,)
    for i, x in enumerate(values):
        if not (math.isfinite(x) and x > 0.0):
            where = f"{key}[{i}]" if isinstance(value, tuple) else key
            raise ConfigError(f"must be a finite number > 0, got {x}", key=where)


@validated
@dataclass(frozen=True)
class KalmanSpec:
    """Disturbance model of the Kalman observer.

    Attributes:
        disturbance_intensity: ``q_d``, spectral density of the white noise driving the
            disturbance random walk, (N m)²/s, one value or one per joint: after 1 s the
            disturbance has drifted by ``sqrt(q_d)`` N m (1 sigma). See the module
            docstring for the trade-off. ``"calibrated"`` (:data:`CALIBRATED`): fitted on
            fault-free runs of the scenario's arm so that the filter is consistent there
            (:mod:`fdi.sim.calibration_kalman`); a simulation replaces it by the number
            before any observer is built.
        disturbance_prior_std: ``s_d0``, prior standard deviation of the disturbance at
            step 0, N m, one value or one per joint; ``None`` takes each joint's effort limit.
        mass_every: Steps between evaluations of ``M(q)`` for the measurement covariance.
        input_noise: Whether the measured torque's noise (``SensorNoise.torque_std``)
            enters the process covariance through the input matrix, ``B diag(s_tau²)
            B^T``; ``False`` leaves it to the disturbance intensity.
    """

    disturbance_intensity: float | tuple[float, ...] | str = DEFAULT_INTENSITY
    disturbance_prior_std: float | tuple[float, ...] | None = None
    mass_every: int = 10
    input_noise: bool = True

    def __post_init__(self) -> None:
        if isinstance(self.disturbance_intensity, str):
            if self.disturbance_intensity != CALIBRATED:
                raise ConfigError(
                    f"must be a number > 0 (N m)^2/s, one per joint, or {CALIBRATED!r}; "
                    f"got {self.disturbance_intensity!r}",
                    key="disturbance_intensity",
                )
        else:
            _check_positive(self.disturbance_intensity, "disturbance_intensity")
        _check_positive(self.disturbance_prior_std, "disturbance_prior_std")
        if isinstance(self.mass_every, bool) or self.mass_every < 1:
            raise ConfigError(
                f"must be an integer >= 1 (steps), got {self.mass_every!r}", key="mass_every"
            )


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
        F: State transition, (2 nv, 2 nv).
        B: Input matrix, (2 nv, nv).
        H: Measurement matrix, (nv, 2 nv).
    """

    #: :mod:`fdi.observers._kalman_kernel`, once an observer has switched to it.
    _kernels: ClassVar[ModuleType | None] = None

    def __init__(
        self,
        robot: Robot,
        dt: float,
        noise: SensorNoise,
        config: KalmanSpec | None = None,
    ) -> None:
        super().__init__(robot, dt)
        nv = robot.nv
        self.noise = noise
        self.config = config if config is not None else KalmanSpec()
        self.mass_every = self.config.mass_every
        self._var_v = noise.velocity_variance(nv)
        self._var_q = noise.position_variance(nv)
        self._var_tau = noise.torque_variance(nv) if self.config.input_noise else np.zeros(nv)
        if not np.all(self._var_v > 0.0):
            raise ConfigError(
                "the Kalman observer needs velocity noise > 0 on every joint (its measurement "
                f"covariance M diag(s_v^2) M must be positive definite), got {noise.velocity_std}",
                key="velocity_std",
            )
        if isinstance(self.config.disturbance_intensity, str):
            raise ConfigError(
                f"{CALIBRATED!r} is fitted on fault-free runs before the observer runs "
                "(fdi.simulate, fdi calibrate and the campaigns do it: "
                "fdi.sim.calibration_kalman); "
                "give a number in (N m)^2/s to build the observer directly",
                key="disturbance_intensity",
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
        self._prior_d = np.diag(s_d0**2)
        # Q_dd = diag(q_d) dt: d held over the step, var(d_k - d_{k-1}) = q_d dt
        self._q_dd = np.diag(q_d * self.dt)
        eye, zero = np.eye(nv), np.zeros((nv, nv))
        self.F = np.block([[eye, self.dt * eye], [zero, eye]])
        self.B = np.vstack([self.dt * eye, zero])
        self.H = np.hstack([eye, zero])
        # B diag(s_tau^2) B^T = blockdiag(dt^2 diag(s_tau^2), 0): the measured torque's noise
        self._q_tau = (self.B @ np.diag(self._var_tau) @ self.B.T)[:nv, :nv]
        self._q_dd_diag = np.ascontiguousarray(np.diag(self._q_dd))
        self._compiled = False  # step() runs the kernel (use_compiled)
        self._reset(1)

    @property
    def compiled(self) -> bool:
        """Whether :meth:`step` runs the compiled kernel (:mod:`fdi.observers._kalman_kernel`)."""
        return self._compiled

    def use_compiled(self, on: bool = True) -> None:
        """Step with the compiled kernel (``on``) or the numpy reference; the state is kept.

        The kernel module (and numba) is imported on the first call with ``on``; it
        updates the state in place, so arrays read from the observer (``nis``,
        ``innovation``, ...) are overwritten by the next step, as the residual is.
        """
        if on and not self._compiled:
            if KalmanObserver._kernels is None:
                # compiled at import (Ctrl-C waits for its end); on the class: picklable instances
                KalmanObserver._kernels = _interrupt.import_module("fdi.observers._kalman_kernel")
            self._compiled = True
            for name in ("_e", "_dh", "_y", "_a", "_c", "_d", "_s", "_nis"):
                setattr(self, name, np.ascontiguousarray(getattr(self, name)))
            self._d_std[...] = np.sqrt(np.diagonal(self._d, axis1=0, axis2=1))
        elif not on:
            self._compiled = False

    def _reset(self, batch: int) -> None:
        # Batch-last storage (see fdi.observers._batched): vectors (nv, B), blocks (nv, nv, B).
        nv = self.robot.nv
        vec, square = (nv, batch), (nv, nv, batch)
        self._e, self._dh, self._y = np.zeros(vec), np.zeros(vec), np.zeros(vec)
        self._a, self._c, self._d = np.zeros(square), np.zeros(square), np.zeros(square)
        self._q_pp, self._r, self._s = np.zeros(square), np.zeros(square), np.zeros(square)
        self._nis = np.zeros(batch)
        self._d_std = np.zeros((batch, nv))  # sqrt(diag D), batch-first (the compiled step's)
        self._q_dd_last = np.ascontiguousarray(np.broadcast_to(self._q_dd[:, :, None], square))

    # -- results ------------------------------------------------------------------------------

    @property
    def d_hat(self) -> np.ndarray:
        """Disturbance estimate, (B, nv), N m (the residual)."""
        return self._residual

    @property
    def d_cov(self) -> np.ndarray:
        """Covariance of the disturbance estimate, (B, nv, nv), (N m)²."""
        return self._d.transpose(2, 0, 1)

    @property
    def d_std(self) -> np.ndarray:
        """Standard deviation of the disturbance estimate per joint, (B, nv), N m."""
        if self._compiled:
            return self._d_std  # sqrt(diag D), filled by the kernel at each step
        return np.sqrt(np.diagonal(self._d, axis1=0, axis2=1))

    @property
    def innovation(self) -> np.ndarray:
        """Innovation ``z - H x_prior`` of the last step, (B, nv), N m s (NaN: no update)."""
        return self._y.T

    @property
    def innovation_cov(self) -> np.ndarray:
        """Innovation covariance ``S``, (B, nv, nv), (N m s)² (``R`` at step 0)."""
        return self._s.transpose(2, 0, 1)

    @property
    def nis(self) -> np.ndarray:
        """Normalised innovation squared ``y^T S^-1 y``, (B,) (NaN: no update)."""
        return self._nis

    @property
    def momentum_error(self) -> np.ndarray:
        """``e = z - p_hat``, measured minus estimated momentum (posterior), (B, nv), N m s."""
        return self._e.T

    @property
    def R(self) -> np.ndarray:
        """Measurement covariance used at the last step, (B, nv, nv), (N m s)²."""
        return self._r.transpose(2, 0, 1)

    @property
    def P(self) -> np.ndarray:
        """State covariance ``[[A, C], [C^T, D]]``, (B, 2 nv, 2 nv)."""
        top = np.concatenate([self._a, self._c], axis=1)
        bottom = np.concatenate([self._c.transpose(1, 0, 2), self._d], axis=1)
        return np.concatenate([top, bottom], axis=0).transpose(2, 0, 1)

    @property
    def Q(self) -> np.ndarray:
        """Process noise per row, (B, 2 nv, 2 nv).

        ``[[Q_q, 0], [0, diag(q_d) dt]] + B diag(s_tau²) B^T`` (module docstring).
        """
        nv, b = self._q_pp.shape[1:]
        q = np.zeros((b, 2 * nv, 2 * nv))
        q[:, :nv, :nv] = self._q_pp.transpose(2, 0, 1)
        q[:, nv:, nv:] = self._q_dd
        return q

    # -- the filter ---------------------------------------------------------------------------

    def step(self, terms: DynamicsTerms) -> np.ndarray:
        """Predict and correct with the terms of this step; return ``d_hat`` (B, nv)."""
        if not terms.mass_every or self.mass_every % terms.mass_every:
            raise ValueError(
                f"the Kalman observer needs M(q) every {self.mass_every} steps; these terms "
                f"evaluate it every {terms.mass_every} (0: never); use an ObserverBank"
            )
        kernels = KalmanObserver._kernels if self._compiled else None
        if terms.step % self.mass_every == 0:
            # R = M diag(s_v^2) M^T
            if kernels is not None:
                kernels.measurement_cov(np.ascontiguousarray(terms.mass), self._var_v, self._r)
            else:
                mass = terms.mass.transpose(1, 2, 0)
                self._r[...] = mm_last(mass * self._var_v[None, :, None], mass.transpose(1, 0, 2))
        if terms.step == 0:
            self._start(terms)
            return self._residual
        if kernels is not None:
            kernels.kalman_step(
                self._a,
                self._c,
                self._d,
                self._e,
                self._dh,
                self._y,
                self._s,
                self._nis,
                np.ascontiguousarray(terms.raw),
                self._q_pp,
                self._q_dd_diag,
                self._r,
                np.ascontiguousarray(terms.measured),
                self.dt,
                self._residual,
                self._d_std,
            )
            return self._residual
        dt, d_hat = self.dt, self._dh
        # A = A + dt (C + C^T) + dt^2 D + Q_pp ; C = C + dt D ; D = D + Q_dd
        a = self._c + self._c.transpose(1, 0, 2)
        a *= dt
        a += self._a
        a += (dt * dt) * self._d
        a += self._q_pp
        c = self._c + dt * self._d
        d = self._d + self._q_dd_last
        # y = e + dt (raw - d_hat)
        y = terms.raw.T - d_hat
        y *= dt
        y += self._e
        # S = A + R ; K_p = A S^-1 ; K_d = C^T S^-1
        s = a + self._r
        si = inv_last(s)
        k_p = mm_last(a, si)
        k_d = mm_last(c.transpose(1, 0, 2), si)
        # e = (I - K_p) y ; d_hat = d_hat + K_d y ; nis = y^T S^-1 y
        e = y - mv_last(k_p, y)
        d_new = d_hat + mv_last(k_d, y)
        nis = np.einsum("ib,ib->b", y, mv_last(si, y))
        # A = A - K_p A ; C = C - K_p C ; D = D - K_d C
        a_new = a - mm_last(k_p, a)
        c_new = c - mm_last(k_p, c)
        d_cov = d - mm_last(k_d, c)
        symmetrise_last(a_new)
        symmetrise_last(d_cov)
        if not terms.measured.all():
            # No correction: the posterior is the prior (e = z - p_prior = y).
            skip = ~terms.measured
            e[:, skip], d_new[:, skip] = y[:, skip], d_hat[:, skip]
            a_new[..., skip], c_new[..., skip], d_cov[..., skip] = (
                a[..., skip],
                c[..., skip],
                d[..., skip],
            )
            y[:, skip], nis[skip] = np.nan, np.nan
        self._e, self._y, self._s, self._nis, self._dh = e, y, s, nis, d_new
        self._a, self._c, self._d = a_new, c_new, d_cov
        self._residual[...] = d_new.T
        return self._residual

    def _start(self, terms: DynamicsTerms) -> None:
        """x_0 = [z_0; 0], P_0 = blockdiag(R_0, diag(s_d0^2)); Q_pp from dg/dq at q_0."""
        self._e.fill(0.0)
        self._dh.fill(0.0)
        self._residual.fill(0.0)
        self._a[...] = self._r
        self._c.fill(0.0)
        self._d[...] = self._prior_d[:, :, None]
        self._s[...] = self._r
        self._y.fill(0.0)
        self._nis.fill(0.0)
        self._d_std[...] = np.sqrt(np.diagonal(self._d, axis1=0, axis2=1))
        for i in range(terms.batch):
            # Q_pp = Q_q + dt^2 diag(s_tau^2), Q_q = dt^2 G diag(s_q^2 + h^2/12) G^T, G = dg/dq
            grad = pin.computeGeneralizedGravityDerivatives(
                self.robot.model, self.robot.data, terms.q[i]
            )
            self._q_pp[:, :, i] = self.dt**2 * (grad * self._var_q) @ grad.T + self._q_tau
