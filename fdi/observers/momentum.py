"""Generalised-momentum observer: the unmodelled joint torque without acceleration.

With the momentum ``p = M(q) v`` the arm obeys ``dp/dt = tau + tau_ext + C^T(q, v) v - g(q)``
(using ``dM/dt = C + C^T``). The first-order observer with gain ``K`` (1/s, per joint)::

    r(t) = K (p(t) - p(0) - int_0^t (tau + C^T v - g + r) ds)

gives ``dr/dt = K (tau_ext - r)``: the residual follows ``tau_ext`` with time
constant ``1 / K``. Two exact discrete-time forms, both with ``r_0 = 0`` and
``p_hat_0 = p_0``, the torque ``tau_k`` held over ``[t_k, t_{k+1}]``:

``coriolis`` (the continuous observer, integral by the left rectangle rule)::

    p_hat_k = p_hat_{k-1} + dt (tau_{k-1} + C^T(q_{k-1}, v_{k-1}) v_{k-1} - g(q_{k-1}) + r_{k-1})
    r_k     = K (M(q_k) v_k - p_hat_k)

with ``C`` from ``pin.computeCoriolisMatrix`` (one call per row) and
``M v = RNEA(q, 0, v) - g``. Its error against a continuous plant is first
order in ``dt``.

``step`` (the default) takes the integral over each step exactly for a torque
held over the step and a plant integrated by semi-implicit Euler, with
``C^T v - g = dM/dt v - C v - g`` and ``dt dM/dt v = (M_k - M_{k-1}) v_k``. Then
``p_k - p_hat_k = p_{k-1} - p_hat_{k-1} + dt (raw_k - r_{k-1})`` with the one-step
residual ``raw_k = RNEA(q_{k-1}, v_{k-1}, (v_k - v_{k-1}) / dt) - tau_{k-1}`` (see
:mod:`fdi.observers.terms`), and the same observer reads::

    r_k = r_{k-1} + K dt (raw_k - r_{k-1})

one batched RNEA call per step and no Coriolis matrix. For a constant
``tau_ext`` from step 0, ``r_k = (1 - (1 - K dt)^k) tau_ext`` exactly on that
plant, within 1 % after ``5 / K`` seconds (``e^-5 = 0.7 %``). It is also the
first-order inverse-dynamics residual (:mod:`fdi.observers.inverse_dynamics`
with ``order = 1`` and ``alpha = K dt``): the momentum observer is a low-pass
filter of the inverse-dynamics residual that needs no acceleration.

Both forms need ``0 < K dt <= 1`` (the pole ``1 - K dt`` in ``[0, 1)``).
:meth:`MomentumObserver.use_compiled` runs the ``step`` form as a numba kernel
(:mod:`fdi.observers._momentum_kernel`, bit for bit; a diagnosis switches it with
``[diagnosis] compiled``).
"""

from __future__ import annotations

import enum
import math
from dataclasses import dataclass
from types import ModuleType
from typing import ClassVar

import numpy as np

from fdi import _interrupt
from fdi._fields import validated
from fdi.errors import ConfigError
from fdi.observers.base import Observer
from fdi.observers.sensor_model import per_joint
from fdi.observers.terms import DynamicsTerms
from fdi.robot import Robot

__all__ = ["MomentumForm", "MomentumObserver", "MomentumObserverConfig"]


class MomentumForm(enum.Enum):
    """Discrete-time form of the momentum observer (see :mod:`fdi.observers.momentum`)."""

    STEP = "step"
    CORIOLIS = "coriolis"


@validated
@dataclass(frozen=True)
class MomentumObserverConfig:
    """Momentum observer settings.

    Attributes:
        gain: Observer gain ``K`` per joint, 1/s (one value for every joint, or one per
            joint); the residual's time constant is ``1 / K``.
        form: Discrete-time form.
    """

    gain: float | tuple[float, ...] = 100.0
    form: MomentumForm = MomentumForm.STEP

    def __post_init__(self) -> None:
        gains = self.gain if isinstance(self.gain, tuple) else (self.gain,)
        for i, k in enumerate(gains):
            if not (math.isfinite(k) and k > 0.0):
                key = f"gain[{i}]" if isinstance(self.gain, tuple) else "gain"
                raise ConfigError(f"must be a finite gain > 0 1/s, got {k}", key=key)


class MomentumObserver(Observer):
    """First-order generalised-momentum observer (see the module docstring).

    Args:
        robot: The nominal model.
        dt: Control period, s.
        config: Gain and discrete-time form.

    Raises:
        ConfigError: A gain of the wrong length, or ``K dt > 1``.

    Attributes:
        gain: ``K`` per joint, (nv,), 1/s.
    """

    #: :mod:`fdi.observers._momentum_kernel`, once an observer has switched to it.
    _kernels: ClassVar[ModuleType | None] = None

    def __init__(
        self, robot: Robot, dt: float, config: MomentumObserverConfig | None = None
    ) -> None:
        super().__init__(robot, dt)
        self.config = config if config is not None else MomentumObserverConfig()
        self.gain = per_joint(self.config.gain, robot.nv, "gain")
        worst = int(np.argmax(self.gain))
        if self.gain[worst] * self.dt > 1.0:
            raise ConfigError(
                f"K dt must be <= 1 for a stable, non-oscillating discrete observer; joint "
                f"{robot.joint_names[worst]!r} has K = {self.gain[worst]} 1/s at dt = {self.dt} s "
                f"(valid: 0 < K <= {1.0 / self.dt:g} 1/s)",
                key="gain",
            )
        self._kdt = np.ascontiguousarray(self.gain * self.dt)
        self._compiled = False  # step() runs the kernel (use_compiled)
        self._p_hat = np.zeros((1, robot.nv))
        self._drift = np.zeros((1, robot.nv))  # tau + C^T v - g of the last step

    @property
    def time_constant(self) -> np.ndarray:
        """Continuous-time constant ``1 / K`` per joint, s."""
        return 1.0 / self.gain

    @property
    def compiled(self) -> bool:
        """Whether :meth:`step` runs the compiled kernel (:mod:`fdi.observers._momentum_kernel`)."""
        return self._compiled

    def use_compiled(self, on: bool = True) -> None:
        """Step with the compiled kernel (``on``) or the numpy reference; the state is kept.

        Only the ``step`` form has a kernel; the ``coriolis`` form stays in numpy.
        The kernel module (and numba) is imported on the first call with ``on``.
        """
        on = bool(on) and self.config.form is MomentumForm.STEP
        if on and MomentumObserver._kernels is None:
            # compiled at import (Ctrl-C waits for its end); on the class: picklable instances
            MomentumObserver._kernels = _interrupt.import_module("fdi.observers._momentum_kernel")
        self._compiled = on

    def _reset(self, batch: int) -> None:
        self._p_hat = np.zeros((batch, self.robot.nv))
        self._drift = np.zeros((batch, self.robot.nv))
        self._coriolis_t_v = np.zeros((batch, self.robot.nv))
        self._g = np.zeros((batch, self.robot.nv))

    def step(self, terms: DynamicsTerms) -> np.ndarray:
        """Advance the observer with the terms of this step; return the residual (B, nv)."""
        if self.config.form is MomentumForm.CORIOLIS:
            return self._step_coriolis(terms)
        if terms.step > 0:
            kernels = MomentumObserver._kernels if self._compiled else None
            if kernels is not None:
                kernels.momentum_step(self._residual, terms.raw, self._kdt)
                return self._residual
            # r_k = r_{k-1} + K dt (raw_k - r_{k-1})
            r = self._residual
            r += self._kdt * (terms.raw - r)
        return self._residual

    def _step_coriolis(self, terms: DynamicsTerms) -> np.ndarray:
        robot, q, v = self.robot, terms.q, terms.v
        g = robot.gravity(q)
        # p_k = M(q_k) v_k = RNEA(q_k, 0, v_k) - g(q_k)
        p = robot.inverse_dynamics(q, np.zeros_like(v), v) - g
        if terms.step == 0:
            self._p_hat[...] = p  # p_hat_0 = p_0
        else:
            # p_hat_k = p_hat_{k-1} + dt (tau + C^T v - g + r)_{k-1}
            self._p_hat += self.dt * (self._drift + self._residual)
        # r_k = K (p_k - p_hat_k)
        np.multiply(self.gain, p - self._p_hat, out=self._residual)
        # C^T(q_k, v_k) v_k and g(q_k); the command of step k joins them in command()
        self._coriolis_t_v = np.einsum("bji,bj->bi", robot.coriolis(q, v), v)
        self._g = g
        return self._residual

    def command(self, terms: DynamicsTerms) -> None:
        """The drift of the next step, ``tau_k + C^T(q_k, v_k) v_k - g(q_k)`` (Coriolis form)."""
        if self.config.form is MomentumForm.CORIOLIS:
            np.subtract(terms.tau + self._coriolis_t_v, self._g, out=self._drift)
