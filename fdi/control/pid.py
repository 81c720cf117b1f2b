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
integral term jump. Anti-windup is *conditional integration* (clamping): at a
step where the unclamped command is beyond the effort limit and the error
would push it further (``e · u > 0``), the integral is not updated.
"""

from __future__ import annotations

import enum
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

from fdi.control.base import Controller, NominalModel
from fdi.control.gains import PIDGains

__all__ = ["PID", "AntiWindup", "DerivativeMode", "PIDOptions"]


class DerivativeMode(enum.Enum):
    """What the derivative gain multiplies."""

    #: ``Kd (v_ref - v_meas)``: the error rate from the measured velocity and the
    #: planner's reference velocity.
    ERROR_RATE = "error_rate"
    #: ``-Kd v_meas``: derivative on the measurement only.
    MEASUREMENT = "measurement"


class AntiWindup(enum.Enum):
    """How the integral behaves while the output saturates."""

    #: Conditional integration: hold the integral while saturated in the error's direction.
    CLAMPING = "clamping"
    #: Integrate always (for comparison; the integral winds up).
    NONE = "none"


@dataclass(frozen=True)
class PIDOptions:
    """Options of the PID law shared by :class:`PID` and the fuzzy PID.

    Attributes:
        gravity_compensation: Add ``g(q_meas)`` of the nominal model.
        feedforward: Add ``M(q_ref) a_ref + C(q_ref, v_ref) v_ref`` of the
            nominal model (computed as ``RNEA(q_ref, v_ref, a_ref) - g(q_ref)``).
        derivative: What ``Kd`` multiplies.
        anti_windup: Integral behaviour under saturation.
    """

    gravity_compensation: bool = True
    feedforward: bool = False
    derivative: DerivativeMode = DerivativeMode.ERROR_RATE
    anti_windup: AntiWindup = AntiWindup.CLAMPING


class PID(Controller):
    """Fixed-gain PID per joint, vectorised over the batch.

    Args:
        robot: The nominal model (effort limits, gravity and inverse dynamics).
        gains: Gains per joint.
        dt: Control period, s.
        options: Law options (compensation, derivative mode, anti-windup).
        effort_max: Output limit per joint, N·m; defaults to ``robot.effort_max``.
    """

    def __init__(
        self,
        *,
        robot: NominalModel,
        gains: PIDGains,
        dt: float,
        options: PIDOptions | None = None,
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
        self.options = options if options is not None else PIDOptions()
        self.base_gains = gains
        self.effort_max = tau_max
        self.effort_max.setflags(write=False)
        self._clamping = self.options.anti_windup is AntiWindup.CLAMPING
        self._on_error_rate = self.options.derivative is DerivativeMode.ERROR_RATE
        self.reset(1)

    def reset(self, batch: int) -> None:
        """Zero the integral terms and size the state for ``batch`` scenarios."""
        b = self._check_batch(batch)
        shape = (b, self.nv)
        self.batch = b
        self._integral = np.zeros(shape)
        # Per-joint constants broadcast to (B, nv) once: same-shape numpy operations
        # in the loop are several times faster than broadcasting a (nv,) row.
        self._tau_hi = np.ascontiguousarray(np.broadcast_to(self.effort_max, shape))
        self._tau_lo = -self._tau_hi
        # eec = (e, ec) for the schedule; ed = (e, d) with d = ec or -v_meas for the law.
        self._eec = np.zeros((2,) + shape)
        self._ed = self._eec if self._on_error_rate else np.zeros((2,) + shape)
        g = np.empty((3,) + shape)
        g[:] = self.base_gains.as_array().T[:, None, :]
        self._g0 = g  # rows Kp0, Ki0, Kd0
        self._ki0_dt = g[1] * self.dt
        self._gains_now = g
        self._u = np.empty(shape)
        self._inc = np.empty(shape)
        self._tmp = np.empty(shape)
        self._keep = np.empty(shape, dtype=bool)

    @property
    def integral(self) -> NDArray[np.float64]:
        """Integral terms ``∫ Ki e dt`` per scenario and joint, N·m (a copy)."""
        return self._integral.copy()

    @property
    def gains(self) -> NDArray[np.float64]:
        """Gains of the last step, ``(B, nv, 3)``: a read-only view, valid until the next step."""
        view = self._gains_now.transpose(1, 2, 0)
        view.flags.writeable = False
        return view

    def _schedule(self, eec: NDArray[np.float64]) -> NDArray[np.float64] | None:
        """Gains ``(3, B, nv)`` (rows ``Kp, Ki, Kd``) for this step from ``eec = (e, ec)``.

        Returns ``None`` for the fixed base gains.
        """
        return None

    def _compensation(
        self,
        q_ref: NDArray[np.float64],
        v_ref: NDArray[np.float64],
        a_ref: NDArray[np.float64],
        q_meas: NDArray[np.float64],
    ) -> NDArray[np.float64] | None:
        opts = self.options
        tau_c: NDArray[np.float64] | None = None
        if opts.gravity_compensation:
            # tau_c = g(q_meas)
            tau_c = np.asarray(self.robot.gravity(q_meas), dtype=float).reshape(q_meas.shape)
        if opts.feedforward:
            # tau_c += M(q_ref) a_ref + C(q_ref, v_ref) v_ref = RNEA(q_ref, v_ref, a_ref) - g(q_ref)
            ff = np.asarray(self.robot.inverse_dynamics(q_ref, v_ref, a_ref), dtype=float)
            ff = ff - np.asarray(self.robot.gravity(q_ref), dtype=float)
            tau_c = ff.reshape(q_ref.shape) if tau_c is None else tau_c + ff.reshape(q_ref.shape)
        return tau_c

    def step(
        self,
        q_ref: NDArray[np.float64],
        v_ref: NDArray[np.float64],
        a_ref: NDArray[np.float64],
        q_meas: NDArray[np.float64],
        v_meas: NDArray[np.float64],
    ) -> NDArray[np.float64]:
        """One control period (see :meth:`Controller.step`); returns ``tau_cmd (B, nv)``."""
        eec, ed = self._eec, self._ed
        e = eec[0]
        np.subtract(q_ref, q_meas, out=e)  # e = q_ref - q_meas
        np.subtract(v_ref, v_meas, out=eec[1])  # ec = v_ref - v_meas
        if ed is not eec:
            np.copyto(ed[0], e)
            np.negative(v_meas, out=ed[1])  # d = -v_meas
        k = self._schedule(eec)
        u, inc = self._u, self._inc
        # u = Kp e + Kd d ; inc = Ki dt e
        if k is None:
            k = self._g0
            np.multiply(self._ki0_dt, e, out=inc)
        else:
            np.multiply(k[1], e, out=inc)
            inc *= self.dt
        np.multiply(k[0], e, out=u)
        u += np.multiply(k[2], ed[1], out=self._tmp)
        tau_c = self._compensation(q_ref, v_ref, a_ref, q_meas)
        if tau_c is not None:
            u += tau_c
        u += self._integral
        if self._clamping:
            # Hold the integral where e pushes an output beyond the limit further out:
            # sign(e) (u + inc) > tau_max.
            u_new = np.add(u, inc, out=self._tmp)
            u_new *= np.sign(e)
            inc *= np.less_equal(u_new, self._tau_hi, out=self._keep)
        u += inc
        self._integral += inc
        # tau = clip(u, -tau_max, tau_max), returned as a new array
        out = np.minimum(u, self._tau_hi)
        return np.maximum(out, self._tau_lo, out=out)
