"""The controller's state estimate, from the diagnosis's Kalman observer, causal at every step.

The Kalman observer (:mod:`fdi.observers.kalman`) estimates the momentum
``p = M(q) v`` and the disturbance torque ``d``. Its innovation at step ``k``
needs the measurement of step ``k`` and the command of step ``k - 1`` only
(:meth:`fdi.observers.DynamicsTerms.measure`), so the loop steps the diagnosis on
step ``k``'s samples *before* the controller acts, and hands it the command
afterwards. The controller of step ``k`` reads the observer's *prior* velocity of
step ``k``: its posterior after step ``k - 1`` (fed with the measurement of step
``k - 1`` and the command of step ``k - 2``) propagated one step with the
observer's own model (the nominal one, or the identified one of
``diagnosis.model``, in which ``p`` and ``d`` are estimated), the command of step
``k - 1`` (as the observer saw it, within the effort limits and less the model's
friction) and ``d_hat``. With the innovation ``y_k = z_k - p_prior,k`` and
``z_k = M(q_k) y_v,k`` that is::

    v_hat_k = M^-1 p_prior,k = y_v,k - M(q_j)^-1 y_k              prior velocity

in which ``y_v,k`` cancels: ``v_hat_k`` is a function of the samples up to step
``k - 1`` (and of ``q_k`` through ``M``), so the loop stays causal. ``M`` is the
observer's model's at the last step ``j <= k`` the diagnosis evaluated it (every
``mass_every`` = 10 steps; in 10 ms at its speed limit the mass matrix of
``arm2dof`` changes by under 0.1 %, and ``y_k`` is of the order of the noise).
This costs one batched ``nv x nv`` product per step and an inverse every
``mass_every`` steps, no dynamics call of its own; it equals the one-step
forward-dynamics prediction ``v_hat_{k-1} + dt ABA(q, y_v, tau + d_hat - e / dt)``
the loop used before to about 1 % of the estimate's error (RMS; see the tests).

The prior, not the posterior ``y_v,k - M^-1 e_k``, because the gains' jitter is a
step-to-step quantity: on ``paper``'s true arm (away from the disturbances) the
posterior's error is a little smaller (0.23 / 0.40 against 0.23 / 0.43 mrad/s RMS,
joints 1 / 2) but its step-to-step change is not (0.19 / 0.43 against 0.18 / 0.39
mrad/s), and the Kp jitter rose from 1.34 / 0.274 to 1.36 / 0.301 (Ki 10.2 / 3.64 to
10.3 / 3.88).

The position estimate integrates that velocity and corrects with the measured
position, a steady-state scalar Kalman filter per joint::

    q_pred = q_hat_{k-1} + dt v_hat_k ;  q_hat_k = q_pred + L (y_q,k - q_pred)
    L = P / (P + R_q),  P = (Q_w + sqrt(Q_w² + 4 Q_w R_q)) / 2     (steady-state prior)
    R_q = s_q² + h² / 12 ,  Q_w = (dt s_v)²

``Q_w`` trusts ``v_hat`` no more than a measured velocity sample (a bound:
``v_hat`` is several times better, see the tests). With the shipped sensors
(``s_q`` = 2e-5 rad, a 17-bit encoder, ``s_v`` = 1e-3 rad/s) ``L`` = 0.040 per
step, a 25 ms time constant. Without position noise ``L`` = 1 (``q_hat = y_q``).

Fallback: where the estimate is not valid the controller gets the held measured
sample (what the measured-rate loop uses), and the position filter restarts
there: at step 0 (no posterior yet), on rows whose observer skipped its
correction at step ``k - 1`` (a lost sample: the posterior is an uncorrected
prediction), where the sample of step ``k`` is lost, and where the observer's
model does not hold: its NIS of step ``k - 1`` above the ``1 - 1e-3`` quantile
of ``χ²(nv)`` (13.8 for two joints; :data:`GATE_RATE`), as at an abrupt torque
step, while ``d_hat`` has not caught up (without the gate ``v_hat`` misses the
measured rate by up to 0.4 rad/s for about 30 ms after the end of the paper's
-10 N·m actuator step). Healthy, the gate takes the measurement on about 0.1 %
of the steps (on ``paper``'s true arm with the identified model, 0.6 %).
The gate acts from the second step of such a step on: the first, whose
innovation the prior does not contain, carries the whole one-step error
(0.22 rad/s on the paper's elbow at 251 ms). Gating on the NIS of step ``k``
instead would take that step too, but it hands the controller just the samples
the model explains worst: on ``paper``'s true arm the Kp jitter rose from 1.34 /
0.274 to 1.44 / 0.283. The velocity posterior starts at the measurement (``P_0 = R``),
so there is no other convergence phase to wait for. :attr:`LoopEstimate.valid`
records which rows used the estimate.
"""

from __future__ import annotations

import math

import numpy as np

from fdi.monitor.pipeline import BatchDiagnosis
from fdi.observers._batched import inv_last, mv_last
from fdi.observers.kalman import KalmanObserver, KalmanSpec
from fdi.observers.sensor_model import SensorNoise
from fdi.observers.terms import DynamicsTerms
from fdi.robot import Robot
from fdi.sim.sensors import SampleHold

__all__ = ["GATE_RATE", "LoopEstimate", "position_gain", "replay_estimate"]

#: Share of fault-free steps on which the NIS gate falls back to the measurement.
GATE_RATE = 1e-3


def position_gain(noise: SensorNoise, nv: int, dt: float) -> np.ndarray:
    """``L`` per joint of the position filter (see the module docstring), ``(nv,)``."""
    r_q = noise.position_variance(nv)
    q_w = (dt * dt) * noise.velocity_variance(nv)
    gain = np.ones(nv)
    for j in range(nv):
        r, w = float(r_q[j]), float(q_w[j])
        if r > 0.0 and w > 0.0:
            p = 0.5 * (w + math.sqrt(w * w + 4.0 * w * r))
            gain[j] = p / (p + r)
        elif r > 0.0:
            gain[j] = 0.0
    return gain


class LoopEstimate:
    """The state estimate the controller reads before each step (see the module docstring).

    Args:
        kalman: The diagnosis's Kalman observer (read after each of its steps).
        terms: The terms that observer steps on (the held samples of its last step).
        nominal: The model the observer runs on (its ``robot``).
        noise: The sensor model the diagnosis assumes.
        dt: Control period, s.
        gate_rate: Share of fault-free steps whose NIS the gate refuses (``None``: no gate).
        position: Run the position filter; without it ``q_hat`` is the measured sample (for
            a controller that reads the estimated velocity only).

    Attributes:
        q_hat: ``(B, nv)`` position estimate of the current step, rad.
        v_hat: ``(B, nv)`` velocity estimate of the current step, rad/s.
        valid: ``(B,)`` rows that used the estimate at the current step (else the measurement).
        nis_gate: The NIS above which the estimate is not used (``None``: no gate).
    """

    def __init__(
        self,
        kalman: KalmanObserver,
        terms: DynamicsTerms,
        nominal: Robot,
        noise: SensorNoise,
        *,
        dt: float,
        gate_rate: float | None = GATE_RATE,
        position: bool = True,
    ) -> None:
        self._kf = kalman
        self._terms = terms
        self.dt = float(dt)
        b, nv = terms.batch, nominal.nv
        self._gain = position_gain(noise, nv, dt)
        self._exact = bool(np.all(self._gain == 1.0)) or not position
        self.q_hat, self.v_hat = np.zeros((b, nv)), np.zeros((b, nv))
        self.valid = np.zeros(b, dtype=bool)
        self._mass_inv: np.ndarray | None = None
        self._nis = np.zeros(b)  # the observer's NIS of the last step
        self._nis_spare = np.zeros(b)
        self.nis_gate: float | None = None
        if gate_rate is not None:
            from scipy import stats

            # nis ~ chi2(nv) while the model holds: the (1 - gate_rate) quantile
            self.nis_gate = float(stats.chi2.ppf(1.0 - gate_rate, nv))

    @classmethod
    def of(
        cls,
        diagnosis: BatchDiagnosis,
        nominal: Robot,
        noise: SensorNoise,
        *,
        dt: float,
        position: bool = True,
    ) -> LoopEstimate:
        """The estimate from a batch's diagnosis (its Kalman observer, its model and terms).

        ``nominal`` is the controller's model; the prediction uses the observer's
        (the same on the nominal model; on an identified one, the inertias and
        gravity ``p_hat`` and ``d_hat`` were estimated with).
        """
        bank = diagnosis.bank
        kalman = [o for o in bank.observers.values() if isinstance(o, KalmanObserver)]
        if not kalman:
            raise ValueError("the loop's state estimate needs the diagnosis's Kalman observer")
        return cls(kalman[0], bank.terms, kalman[0].robot, noise, dt=dt, position=position)

    def update(
        self, k: int, u_q: np.ndarray, u_v: np.ndarray, sample_ok: np.ndarray | None
    ) -> None:
        """The estimate for step ``k``, after the observer's step ``k`` (see the module docstring).

        Args:
            k: Step.
            u_q: Held measured positions of step ``k`` ``(B, nv)``, rad.
            u_v: Held measured velocities ``(B, nv)``, rad/s.
            sample_ok: ``(B, nv)`` False where step ``k``'s sample is lost (``None``: all fine).
        """
        terms, kf = self._terms, self._kf
        current = terms.step == k
        if current and (terms.mass_updated or self._mass_inv is None):
            # M(q_j)^-1 at each evaluation of M (every mass_every steps), batch-last (nv, nv, B)
            self._mass_inv = inv_last(np.ascontiguousarray(terms.mass.transpose(1, 2, 0)))
        # nis_{k-1} for the gate, nis_k kept for the next step (two buffers, swapped)
        nis_before = self._nis
        self._nis, self._nis_spare = self._nis_spare, nis_before
        np.copyto(self._nis, kf.nis)
        if k == 0 or not current or self._mass_inv is None:
            np.copyto(self.q_hat, u_q)
            np.copyto(self.v_hat, u_v)
            self.valid.fill(False)
            return
        dt = self.dt
        # v_hat_k = M^-1 p_prior,k = y_v,k - M(q_j)^-1 y_k   (y batch-last: innovation.T)
        v_hat = np.subtract(terms.v, mv_last(self._mass_inv, kf.innovation.T).T)
        # q_hat_k = q_pred + L (y_q,k - q_pred), q_pred = q_hat_{k-1} + dt v_hat_k
        if self._exact:
            q_hat = np.array(u_q, dtype=float)
        else:
            q_pred = self.q_hat + dt * v_hat
            q_hat = q_pred + self._gain * (u_q - q_pred)
        # the sample of step k is there (else y_k is NaN: the observer skips its correction)
        valid = terms.measured.copy()
        if self.nis_gate is not None:
            # the observer's model held at step k - 1: nis_{k-1} <= chi2 quantile (False for
            # a NaN, as after a skipped correction, and for a filter gone non-finite)
            valid &= np.less_equal(nis_before, self.nis_gate)
        else:
            valid &= np.isfinite(v_hat).all(axis=1)
            valid &= np.isfinite(q_hat).all(axis=1)
        if sample_ok is not None:
            valid &= sample_ok.all(axis=1)
        if not valid.all():
            bad = ~valid
            v_hat[bad] = u_v[bad]
            q_hat[bad] = u_q[bad]
        self.q_hat, self.v_hat, self.valid = q_hat, v_hat, valid


def replay_estimate(
    nominal: Robot,
    noise: SensorNoise,
    *,
    dt: float,
    q_meas: np.ndarray,
    v_meas: np.ndarray,
    tau_cmd: np.ndarray,
    q0: np.ndarray,
    v0: np.ndarray,
    kalman: KalmanSpec | None = None,
) -> tuple[np.ndarray, np.ndarray]:
    """The estimate a loop's controller read, replayed from its logged series.

    The observer sees what it saw in the loop (the measured samples, NaN where
    lost, and the command within the effort limits), and the estimate the held
    samples (from ``q0``, ``v0``, the reference's start, as :class:`SampleHold`),
    so the result equals the loop's ``v_hat`` step by step.

    Args:
        nominal: The nominal model.
        noise: The sensor model the diagnosis assumed.
        dt: Control period, s.
        q_meas: Measured positions ``(n, nv)``, rad (NaN: a lost sample).
        v_meas: Measured velocities ``(n, nv)``, rad/s.
        tau_cmd: Commands ``(n, nv)``, N·m.
        q0: Position the hold starts from ``(nv,)``, rad.
        v0: Velocity the hold starts from ``(nv,)``, rad/s.
        kalman: The Kalman observer's settings (default :class:`KalmanSpec`).

    Returns:
        ``(q_hat, v_hat)``, each ``(n, nv)``.
    """
    n, nv = q_meas.shape
    kf = KalmanObserver(nominal, dt, noise, kalman)
    kf.reset(1)
    terms = DynamicsTerms(nominal, dt, mass_every=kf.mass_every)
    est = LoopEstimate(kf, terms, nominal, noise, dt=dt)
    hold = SampleHold(np.reshape(q0, (1, nv)), np.reshape(v0, (1, nv)))
    hi = np.asarray(nominal.effort_max, dtype=float)
    q_hat, v_hat = np.empty((n, nv)), np.empty((n, nv))
    for k in range(n):
        y_q, y_v = q_meas[k : k + 1], v_meas[k : k + 1]
        u_q, u_v = hold(y_q, y_v)
        terms.measure(y_q, y_v)
        kf.step(terms)
        est.update(k, u_q, u_v, hold.valid)
        q_hat[k], v_hat[k] = est.q_hat[0], est.v_hat[0]
        terms.command(np.clip(tau_cmd[k : k + 1], -hi, hi))
    return q_hat, v_hat
