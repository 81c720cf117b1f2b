"""Computed-torque control on the nominal model, the model-based baseline.

    a_cmd = a_ref + Kp e + Kd ė,      e = q_ref - q_meas,  ė = v_ref - v_meas
    tau   = clip(M(q) a_cmd + C(q, v) v + g(q), -tau_max, tau_max)   at (q_meas, v_meas)

computed in one RNEA call per scenario (``robot.inverse_dynamics``). On a plant
equal to the nominal model (and within the effort limits) the error obeys
``ë + Kd ė + Kp e = 0``: with ``Kp = ω²``, ``Kd = 2ω`` a double pole at ``-ω``,
and zero error stays zero. ``Kp`` (1/s²) and ``Kd`` (1/s) act on
accelerations, unlike the PID's torque gains; :attr:`ComputedTorque.gains`
reports them with ``Ki = 0``.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike, NDArray

from fdi.control.base import Controller, NominalModel

__all__ = ["ComputedTorque"]


class ComputedTorque(Controller):
    """Computed-torque (inverse-dynamics) controller.

    Args:
        robot: The nominal model.
        omega: Error-dynamics pole magnitude per joint (one value or ``(nv,)``), rad/s;
            ``Kp = ω²``, ``Kd = 2ω``.
        dt: Control period, s (kept for the interface; the law is static).
        effort_max: Output limit per joint, N·m; defaults to ``robot.effort_max``.
    """

    def __init__(
        self,
        *,
        robot: NominalModel,
        omega: ArrayLike,
        dt: float,
        effort_max: ArrayLike | None = None,
    ) -> None:
        if not dt > 0:
            raise ValueError(f"dt must be > 0 s, got {dt}")
        self.nv = int(robot.nv)
        w = np.array(omega, dtype=float, copy=True).reshape(-1)
        if w.size == 1:
            w = np.full(self.nv, w[0])
        if w.shape != (self.nv,) or np.any(~(w > 0)) or not np.all(np.isfinite(w)):
            raise ValueError(f"omega must be one value or {self.nv} values > 0, got {w.tolist()}")
        limit = robot.effort_max if effort_max is None else effort_max
        tau_max = np.array(limit, dtype=float, copy=True).reshape(-1)
        if tau_max.shape != (self.nv,) or np.any(~(tau_max > 0)):
            raise ValueError(f"effort_max must be {self.nv} values > 0, got {tau_max.tolist()}")
        self.robot = robot
        self.dt = float(dt)
        self.omega = w
        self.kp = w**2
        self.kd = 2.0 * w
        self.effort_max = tau_max
        for a in (self.omega, self.kp, self.kd, self.effort_max):
            a.setflags(write=False)
        self.reset(1)

    def reset(self, batch: int) -> None:
        """Size the (stateless) controller for ``batch`` scenarios."""
        b = self._check_batch(batch)
        shape = (b, self.nv)
        self.batch = b
        self._shape = shape
        g = np.zeros((b, self.nv, 3))
        g[..., 0] = self.kp
        g[..., 2] = self.kd
        g.flags.writeable = False
        self._gains = g
        # Per-joint constants as (B, nv) arrays (numpy is fastest on operands of one shape).
        self._kp = np.ascontiguousarray(np.broadcast_to(self.kp, shape))
        self._kd = np.ascontiguousarray(np.broadcast_to(self.kd, shape))
        self._hi = np.ascontiguousarray(np.broadcast_to(self.effort_max, shape))
        self._lo = -self._hi
        self._a = np.empty(shape)
        self._tmp = np.empty(shape)

    @property
    def gains(self) -> NDArray[np.float64]:
        """``(Kp, 0, Kd)`` per scenario and joint, ``(B, nv, 3)``, in 1/s² and 1/s."""
        return self._gains

    def step(
        self,
        q_ref: NDArray[np.float64],
        v_ref: NDArray[np.float64],
        a_ref: NDArray[np.float64],
        q_meas: NDArray[np.float64],
        v_meas: NDArray[np.float64],
    ) -> NDArray[np.float64]:
        """One control period (see :meth:`Controller.step`); returns ``tau_cmd (B, nv)``."""
        if getattr(q_meas, "shape", None) != self._shape:
            return self._step_any(q_ref, v_ref, a_ref, q_meas, v_meas)
        # a_cmd = a_ref + Kp e + Kd ė
        a_cmd = _mul(self._kp, _sub(q_ref, q_meas, self._a), self._a)
        _add(a_cmd, _mul(self._kd, _sub(v_ref, v_meas, self._tmp), self._tmp), a_cmd)
        _add(a_cmd, a_ref, a_cmd)
        # tau = M(q) a_cmd + C(q, v) v + g(q)   (RNEA on the nominal model), clipped
        tau = np.asarray(self.robot.inverse_dynamics(q_meas, v_meas, a_cmd), dtype=float)
        out = _max(tau.reshape(self._shape), self._lo)
        return _min(out, self._hi, out=out)

    def _step_any(
        self,
        q_ref: ArrayLike,
        v_ref: ArrayLike,
        a_ref: ArrayLike,
        q_meas: ArrayLike,
        v_meas: ArrayLike,
    ) -> NDArray[np.float64]:
        """:meth:`step` for inputs of other shapes (one state ``(nv,)``, lists): same law."""
        a_cmd = self.kp * np.subtract(q_ref, q_meas)
        a_cmd += self.kd * np.subtract(v_ref, v_meas)
        a_cmd += a_ref
        tau = np.array(self.robot.inverse_dynamics(q_meas, v_meas, a_cmd), dtype=float)
        tau = tau.reshape(np.shape(q_meas))
        out = _max(tau, -self.effort_max)
        return _min(out, self.effort_max, out=out)


_add, _sub, _mul, _min, _max = np.add, np.subtract, np.multiply, np.minimum, np.maximum
