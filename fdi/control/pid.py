"""Independent-joint PID with anti-windup, saturation and model-based compensation.

Per joint, with ``e = q_ref - q_meas`` and sampling period ``dt``:

    I_k   = I_{k-1} + Ki e_k dt                       (integral term, skipped while clamped)
    D_k   = Kd (v_ref - v_meas)      [derivative="error_rate", default]
          = -Kd v_meas               [derivative="measurement"]
    tau   = clip(Kp e_k + I_k + D_k + tau_c, -tau_max, tau_max)
    tau_c = g(q_meas)                                 [gravity_compensation]
          + M(q_ref) a_ref + C(q_ref, v_ref) v_ref    [feedforward]

The derivative acts on the measured velocity, never on a differentiated
reference, so a step of ``q_ref`` (a reference disturbance) gives no derivative
kick in either mode. ``error_rate`` (the default) also feeds the planner's
reference velocity forward through ``Kd``: on a moving reference
``-Kd v_meas`` alone opposes the motion and leaves a lag ``e ≈ (Kd/Kp) v``
that only the integral removes, whereas ``Kd (v_ref - v_meas)`` damps the error
itself.

The integral state holds ``∫ Ki e dt`` (not ``∫ e dt``), so a gain schedule
changing ``Ki`` (:class:`fdi.control.fuzzy_pid.FuzzyPID`) does not make the
integral term jump. :meth:`PID.set_gain_scale` multiplies ``Kp`` and ``Ki`` by a
factor ``β`` per scenario and joint (after any schedule and its clamp), the hook
of fault-tolerant control (:mod:`fdi.monitor.tolerance`); ``Kd`` stays, so the
frozen-gain loop's Routh–Hurwitz condition ``Kd Kp > m Ki`` holds whatever ``β``.

Anti-windup is *conditional integration* (clamping): at a step where the
unclamped command is beyond the effort limit and the error would push it
further (``e · u > 0``), the integral is not updated.

The law is written once (:func:`fdi.control.law.pid_law`): a batch of at most
:data:`fdi.control._small.SMALL_BATCH` joint values (one run of an arm) runs it
element by element on Python floats, since a numpy call costs about 1 µs
whatever its size; larger batches run it on numpy arrays. Both give
bit-identical results. A gain schedule (the fuzzy PID) only supplies the gains.

With a state estimate ``(q_hat, v_hat)`` (:meth:`PID.step_estimated`, the
loop's :mod:`fdi.sim.estimate`), the settings choose per signal what the gain
schedule and the derivative read::

    e_s  = q_ref - q_hat      [schedule_error = "observer"]     else e
    ec_s = v_ref - v_hat      [schedule_rate = "observer"]      else v_ref - v_meas
    D_k  = Kd (v_ref - v_hat) or -Kd v_hat  [derivative_source = "observer"]

while ``Kp e`` and the integral act on the measured error. That path runs on
numpy arrays at every batch size.

The law's settings (:class:`PIDConfig` and its enums) are in :mod:`fdi.control.pid_config`
and re-exported here.
"""

from __future__ import annotations

from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from fdi.control._small import SMALL_BATCH, Packer, as_floats, floats_of, is_plain
from fdi.control.base import Controller, NominalModel
from fdi.control.gains import PIDGains
from fdi.control.law import ARRAYS, FLOATS, pid_law
from fdi.control.pid_config import AntiWindup, DerivativeMode, PIDConfig, SignalSource

__all__ = ["PID", "AntiWindup", "DerivativeMode", "PIDConfig", "SignalSource"]


class PID(Controller):
    """Fixed-gain PID per joint, vectorised over the batch.

    Args:
        robot: The nominal model (effort limits, gravity and inverse dynamics).
        gains: Gains per joint.
        dt: Control period, s.
        config: Law settings (compensation, derivative mode, anti-windup).
        effort_max: Output limit per joint, N·m; defaults to ``robot.effort_max``.
    """

    def __init__(
        self,
        *,
        robot: NominalModel,
        gains: PIDGains,
        dt: float,
        config: PIDConfig | None = None,
        effort_max: ArrayLike | None = None,
    ) -> None:
        if not dt > 0:
            raise ValueError(f"dt must be > 0 s, got {dt}")
        self.nv = int(robot.nv)
        if gains.nv != self.nv:
            raise ValueError(f"gains have {gains.nv} joints, the robot has {self.nv}")
        limit = robot.effort_max if effort_max is None else effort_max
        tau_max = np.array(limit, dtype=float, copy=True).reshape(-1)
        if tau_max.shape != (self.nv,) or np.any(~(tau_max > 0)):
            raise ValueError(f"effort_max must be {self.nv} values > 0, got {tau_max.tolist()}")
        self.robot = robot
        self.dt = float(dt)
        self.config = config if config is not None else PIDConfig()
        self.base_gains = gains
        self.effort_max = tau_max
        self.effort_max.setflags(write=False)
        self._clamping = self.config.anti_windup is AntiWindup.CLAMPING
        self._on_error_rate = self.config.derivative is DerivativeMode.ERROR_RATE
        self._gravity = self.config.gravity_compensation
        self._feedforward = self.config.feedforward
        obs = SignalSource.OBSERVER
        self._est_e = self.config.schedule_error is obs
        self._est_ec = self.config.schedule_rate is obs
        self._est_d = self.config.derivative_source is obs
        self._config = tuple(self.__dict__)  # what reset() does not rebuild
        self.reset(1)

    def __getstate__(self) -> dict[str, Any]:
        # The buffers of reset() are views of one another, which pickling would part:
        # keep the configuration and the state, and rebuild the buffers on loading.
        state = {name: self.__dict__[name] for name in self._config}
        state["_config"] = self._config
        scale = None if self._scale is None else self._scale.copy()
        state["_pickled"] = (self.batch, self.integral, np.array(self.gains), scale)
        return state

    def __setstate__(self, state: dict[str, Any]) -> None:
        batch, integral, gains, scale = state.pop("_pickled")
        self.__dict__.update(state)
        self.reset(batch)
        self._integral[...] = integral
        self._k[...] = gains.transpose(2, 0, 1)
        if scale is not None:
            self.set_gain_scale(scale)

    def reset(self, batch: int) -> None:
        """Zero the integral terms and size the state for ``batch`` scenarios."""
        b = self._check_batch(batch)
        shape = (b, self.nv)
        self.batch = b
        self._shape = shape
        self._integral = np.zeros(shape)
        # The small-batch path keeps the integral as a flat list (None: the array holds it).
        self._integral_list: list[float] | None = None
        # Per-joint constants broadcast to (B, nv) once: same-shape numpy operations
        # in the loop are several times faster than broadcasting a (nv,) row.
        self._tau_hi = np.ascontiguousarray(np.broadcast_to(self.effort_max, shape))
        self._tau_lo = -self._tau_hi
        # eec = (e, ec) for the schedule; d = ec or -v_meas for the derivative term.
        self._eec = np.zeros((2,) + shape)
        self._e, self._ec = self._eec
        self._d = self._ec if self._on_error_rate else np.zeros(shape)
        # The law's own e and ec when the schedule reads the estimate (step_estimated).
        self._e_law, self._ec_law, self._d_est = np.zeros(shape), np.zeros(shape), np.zeros(shape)
        # Base gains, rows Kp0, Ki0, Kd0, and the gains in use (a schedule overwrites them).
        k0 = np.empty((3,) + shape)
        k0[:] = self.base_gains.as_array().T[:, None, :]
        self._k0 = k0
        self._k0_rows = (k0[0], k0[1], k0[2])
        self._ki0_dt = k0[1] * self.dt
        self._dt = np.full(shape, self.dt)
        self._k = k0.copy()
        self._k_rows = (self._k[0], self._k[1], self._k[2])
        view = self._k.transpose(1, 2, 0)
        view.flags.writeable = False
        self._gains_view = view
        # Small batches run the same law on Python floats (see fdi.control._small).
        m = b * self.nv
        self._small = m <= SMALL_BATCH
        self._pack = Packer(m)
        self._pack_gains = Packer(3 * m)
        # Per element: (Kp0, Ki0 dt, Kd0, None), and tau_max.
        self._law_consts: list[tuple[float, float, float, float | None]] = [
            (kp, ki_dt, kd, None)
            for kp, ki_dt, kd in zip(
                k0[0].ravel().tolist(),
                self._ki0_dt.ravel().tolist(),
                k0[2].ravel().tolist(),
                strict=True,
            )
        ]
        self._limits = self._tau_hi.ravel().tolist()
        # No gain scale: the law runs on the base or scheduled gains as they are.
        self._scale: NDArray[np.float64] | None = None

    def set_gain_scale(self, scale: ArrayLike | None) -> None:
        """Scale ``Kp`` and ``Ki`` per scenario and joint from the next step on.

        ``Kp <- β Kp`` and ``Ki <- β Ki`` after the gain schedule and its clamp
        (so a fuzzy PID's gains stay within ``β [K_min, K_max]``); ``Kd`` is
        left as it is. The integral state holds ``∫ Ki e dt``, so a change of
        ``β`` does not make the integral term jump.

        Args:
            scale: ``β``, finite and > 0. A C-contiguous float64 array of shape
                ``(B, nv)`` is read at every step, not copied (update it in
                place to change ``β`` without another call); anything else that
                broadcasts to ``(B, nv)`` is copied. ``None`` restores the
                unscaled law (and its cost).

        Raises:
            ValueError: When ``scale`` does not broadcast to ``(B, nv)`` or holds a
                value that is not finite and > 0.
        """
        if scale is None:
            if self._scale is not None and not self._adaptive:
                self._k[...] = self._k0  # fixed gains: back to the base gains
            self._scale = None
            return
        if is_plain(scale, self._shape) and scale.flags.c_contiguous:  # type: ignore[union-attr]
            beta: NDArray[np.float64] = scale  # type: ignore[assignment]
        else:
            try:
                beta = np.array(np.broadcast_to(np.asarray(scale, dtype=float), self._shape))
            except ValueError as e:
                raise ValueError(
                    f"gain scale must broadcast to (batch, nv) = {self._shape}, "
                    f"got shape {np.shape(scale)}"
                ) from e
        if not (np.all(np.isfinite(beta)) and np.all(beta > 0)):
            raise ValueError(f"gain scale must be finite and > 0, got {beta.tolist()}")
        self._scale = beta

    @property
    def gain_scale(self) -> NDArray[np.float64] | None:
        """The factor ``β`` on ``Kp`` and ``Ki``, ``(B, nv)`` (a copy), or ``None``."""
        return None if self._scale is None else self._scale.copy()

    @property
    def integral(self) -> NDArray[np.float64]:
        """Integral terms ``∫ Ki e dt`` per scenario and joint, N·m (a copy)."""
        if self._integral_list is not None:
            return np.array(self._integral_list).reshape(self._shape)
        return self._integral.copy()

    @property
    def gains(self) -> NDArray[np.float64]:
        """Gains of the last step, ``(B, nv, 3)``: a read-only view, valid until the next step."""
        return self._gains_view

    def _schedule(self, eec: NDArray[np.float64]) -> bool:
        """Write this step's gains into ``self._k`` (rows ``Kp, Ki, Kd``) from ``eec = (e, ec)``.

        Returns ``False`` for the fixed base gains (nothing written).
        """
        return False

    #: Whether :meth:`_schedule` writes the gains at every step.
    _adaptive = False

    def step(
        self,
        q_ref: NDArray[np.float64],
        v_ref: NDArray[np.float64],
        a_ref: NDArray[np.float64],
        q_meas: NDArray[np.float64],
        v_meas: NDArray[np.float64],
    ) -> NDArray[np.float64]:
        """One control period (see :meth:`Controller.step`); returns ``tau_cmd (B, nv)``."""
        if self._small and (self._adaptive or self._scale is None):
            x = as_floats(self._shape, q_ref, v_ref, q_meas, v_meas)
            if x is not None and (not self._feedforward or is_plain(a_ref, self._shape)):
                return self._step_small(q_ref, v_ref, a_ref, q_meas, *x)
        return self._step_batch(q_ref, v_ref, a_ref, q_meas, v_meas)

    @property
    def uses_estimate(self) -> bool:
        """Whether :meth:`step_estimated` reads the estimate (see :class:`PIDConfig`)."""
        return self.config.uses_estimate

    def step_estimated(
        self,
        q_ref: NDArray[np.float64],
        v_ref: NDArray[np.float64],
        a_ref: NDArray[np.float64],
        q_meas: NDArray[np.float64],
        v_meas: NDArray[np.float64],
        q_hat: NDArray[np.float64],
        v_hat: NDArray[np.float64],
    ) -> NDArray[np.float64]:
        """One period with the state estimate (see the module docstring and :class:`PIDConfig`)."""
        if not self.config.uses_estimate:
            return self.step(q_ref, v_ref, a_ref, q_meas, v_meas)
        if self._integral_list is not None:  # back from the small-batch path
            self._pack.into(self._integral, self._integral_list)
            self._integral_list = None
        e = _sub(q_ref, q_meas, self._e_law)  # e = q_ref - q_meas (P and I terms)
        ec = _sub(v_ref, v_meas, self._ec_law)  # ec = v_ref - v_meas
        # e_s = q_ref - q_hat ; ec_s = v_ref - v_hat  (what the schedule reads)
        _sub(q_ref, q_hat, self._e) if self._est_e else np.copyto(self._e, e)
        _sub(v_ref, v_hat, self._ec) if self._est_ec else np.copyto(self._ec, ec)
        if self._est_d:  # d = v_ref - v_hat or -v_hat
            d = _sub(v_ref, v_hat, self._d_est) if self._on_error_rate else _neg(v_hat, self._d_est)
        else:  # d = v_ref - v_meas or -v_meas
            d = ec if self._on_error_rate else _neg(v_meas, self._d_est)
        kp, ki, kd, dt = self._gains_batch()
        tau_c = self._compensation(q_ref, v_ref, a_ref, q_meas)
        tau, self._integral = pid_law(
            ARRAYS, e, d, kp, ki, kd, dt, tau_c, self._integral, self._tau_hi, self._clamping
        )
        return tau

    # -- numpy path ---------------------------------------------------------------------------

    def _compensation(
        self,
        q_ref: NDArray[np.float64],
        v_ref: NDArray[np.float64],
        a_ref: NDArray[np.float64],
        q_meas: NDArray[np.float64],
    ) -> NDArray[np.float64] | None:
        tau_c: NDArray[np.float64] | None = None
        if self._gravity:
            # tau_c = g(q_meas)
            tau_c = np.asarray(self.robot.gravity(q_meas), dtype=float).reshape(np.shape(q_meas))
        if self._feedforward:
            # tau_c += M(q_ref) a_ref + C(q_ref, v_ref) v_ref = RNEA(q_ref, v_ref, a_ref) - g(q_ref)
            ff = np.asarray(self.robot.inverse_dynamics(q_ref, v_ref, a_ref), dtype=float)
            ff = (ff - np.asarray(self.robot.gravity(q_ref), dtype=float)).reshape(np.shape(q_ref))
            tau_c = ff if tau_c is None else tau_c + ff
        return tau_c

    def _step_batch(
        self,
        q_ref: NDArray[np.float64],
        v_ref: NDArray[np.float64],
        a_ref: NDArray[np.float64],
        q_meas: NDArray[np.float64],
        v_meas: NDArray[np.float64],
    ) -> NDArray[np.float64]:
        if self._integral_list is not None:  # back from the small-batch path
            self._pack.into(self._integral, self._integral_list)
            self._integral_list = None
        e = _sub(q_ref, q_meas, self._e)  # e = q_ref - q_meas
        ec = _sub(v_ref, v_meas, self._ec)  # ec = v_ref - v_meas
        d = ec if self._on_error_rate else _neg(v_meas, self._d)  # d = ec or -v_meas
        kp, ki, kd, dt = self._gains_batch()
        tau_c = self._compensation(q_ref, v_ref, a_ref, q_meas)
        tau, self._integral = pid_law(
            ARRAYS, e, d, kp, ki, kd, dt, tau_c, self._integral, self._tau_hi, self._clamping
        )
        return tau

    def _gains_batch(
        self,
    ) -> tuple[
        NDArray[np.float64], NDArray[np.float64], NDArray[np.float64], NDArray[np.float64] | None
    ]:
        """This step's gains ``(Kp, Ki, Kd, dt)``, each ``(B, nv)`` (no ``dt``: Ki holds Ki dt)."""
        scheduled = self._schedule(self._eec)
        scale = self._scale
        if scale is not None:
            # Kp <- β Kp ; Ki <- β Ki  (Kd as scheduled)
            k, src = self._k, (self._k if scheduled else self._k0)
            _mul(src[0], scale, k[0])
            _mul(src[1], scale, k[1])
            scheduled = True
        if scheduled:
            kp, ki, kd = self._k_rows
            return kp, ki, kd, self._dt
        kp, _, kd = self._k0_rows
        return kp, self._ki0_dt, kd, None

    # -- small-batch path: the same operations, in the same order, on Python floats ----------

    def _compensation_small(
        self,
        q_ref: NDArray[np.float64],
        v_ref: NDArray[np.float64],
        a_ref: NDArray[np.float64],
        q_meas: NDArray[np.float64],
    ) -> list[float] | None:
        robot = self.robot
        one = self.batch == 1  # one state (nv,): the model's direct single-state call
        tau_c: list[float] | None = None
        if self._gravity:
            # tau_c = g(q_meas)
            g = robot.gravity(q_meas[0]) if one else robot.gravity(q_meas)
            tau_c = g.tolist() if type(g) is np.ndarray and g.ndim == 1 else floats_of(g)
        if self._feedforward:
            # tau_c += RNEA(q_ref, v_ref, a_ref) - g(q_ref)
            if one:
                tau_id = robot.inverse_dynamics(q_ref[0], v_ref[0], a_ref[0])
                g_ref = robot.gravity(q_ref[0])
            else:
                tau_id = robot.inverse_dynamics(q_ref, v_ref, a_ref)
                g_ref = robot.gravity(q_ref)
            ff = [a - b for a, b in zip(floats_of(tau_id), floats_of(g_ref), strict=True)]
            tau_c = ff if tau_c is None else [a + b for a, b in zip(tau_c, ff, strict=True)]
        return tau_c

    def _step_small(
        self,
        q_ref: NDArray[np.float64],
        v_ref: NDArray[np.float64],
        a_ref: NDArray[np.float64],
        q_meas: NDArray[np.float64],
        qr: list[float],
        vr: list[float],
        qm: list[float],
        vm: list[float],
    ) -> NDArray[np.float64]:
        tau_c = self._compensation_small(q_ref, v_ref, a_ref, q_meas)
        integral = self._integral_state()
        rate, clamping, limits = self._on_error_rate, self._clamping, self._limits
        gains_at = self._gains_small
        tau = []
        # The law of _step_batch, element by element on floats.
        for i in range(len(limits)):
            e = qr[i] - qm[i]  # e = q_ref - q_meas
            ec = vr[i] - vm[i]  # ec = v_ref - v_meas
            kp, ki, kd, dt = gains_at(i, e, ec)
            u, integral[i] = pid_law(
                FLOATS,
                e,
                ec if rate else -vm[i],
                kp,
                ki,
                kd,
                dt,
                None if tau_c is None else tau_c[i],
                integral[i],
                limits[i],
                clamping,
            )
            tau.append(u)
        self._gains_small_done()
        return self._pack.new(self._shape, tau)

    def _gains_small(self, i: int, e: float, ec: float) -> tuple[float, float, float, float | None]:
        """Element ``i``'s ``(Kp, Ki dt, Kd, None)``: the fixed gains (see :meth:`_gains_batch`)."""
        return self._law_consts[i]

    def _gains_small_done(self) -> None:
        """After a small-batch step: nothing to record for the fixed gains."""

    def _integral_state(self) -> list[float]:
        """The integral as the small-batch path's flat list (moved there from the array)."""
        integral = self._integral_list
        if integral is None:
            integral = self._integral_list = self._integral.ravel().tolist()
        return integral


_sub, _mul, _neg = np.subtract, np.multiply, np.negative
