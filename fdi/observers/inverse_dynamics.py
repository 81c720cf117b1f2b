"""Inverse-dynamics residual: the torque the nominal model needs for the measured motion.

The acceleration estimate is the backward difference of the measured velocity,
the mean acceleration over the last control step, and the residual is filtered
by ``N`` cascaded first-order low-pass sections of time constant ``T``::

    a_{k-1} = (v_k - v_{k-1}) / dt
    raw_k   = RNEA(q_{k-1}, v_{k-1}, a_{k-1}) - tau_{k-1}          (N m)
    s0_k = raw_k ;  si_k = si_{k-1} + alpha (s(i-1)_k - si_{k-1}),  i = 1..N
    r_k  = sN_k ,   alpha = 1 - exp(-dt / T)         (exact discretisation of 1 / (T s + 1))

Since RNEA is affine in the acceleration and ``M(q)`` changes slowly against
``T``, this is the residual of the filtered acceleration ``a_hat = LP(a)`` with
the torque and the nonlinear terms filtered alike (matched delays)::

    r ~ M(q) a_hat + LP(C(q, v) v + g(q) - tau)

The sign makes the residual an estimate of the unmodelled torque ``tau_ext``
(true torque = ``tau_cmd + tau_ext``): it is ``RNEA(q, v, a_hat) - tau``, the
negative of ``tau - RNEA``. A constant ``tau_ext`` starting at step ``j`` reaches
``raw`` at step ``j + 1`` (exactly, for the loop's semi-implicit Euler plant) and
the residual follows the filter's step response; with ``N = 1`` it is within 1 %
after ``dt + T ln 100``. The mean (DC group) delay against the continuous-time
torque is :attr:`InverseDynamicsResidual.delay` ``= dt / 2 + N dt e^(-dt/T) / alpha``
(~ ``N T``). White velocity noise of std ``s_v`` gives, with ``N = 1``, a residual
noise of std ``alpha sqrt(2 / (2 - alpha)) |M_i| s_v / dt`` on joint ``i``, with
``|M_i|`` the norm of row ``i`` of ``M(q)`` (a low-passed difference of white noise).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from fdi._fields import validated
from fdi.errors import ConfigError
from fdi.observers.base import Observer
from fdi.observers.terms import DynamicsTerms
from fdi.robot import Robot

__all__ = ["InverseDynamicsConfig", "InverseDynamicsResidual"]

_MAX_ORDER = 4


@validated
@dataclass(frozen=True)
class InverseDynamicsConfig:
    """Filter of the inverse-dynamics residual.

    Attributes:
        time_constant: Time constant ``T`` of each low-pass section, s.
        order: Number ``N`` of cascaded first-order sections, 1 to 4.
    """

    time_constant: float = 0.005
    order: int = 2

    def __post_init__(self) -> None:
        if not (math.isfinite(self.time_constant) and self.time_constant > 0.0):
            raise ConfigError(
                f"must be a finite time > 0 s, got {self.time_constant}", key="time_constant"
            )
        if isinstance(self.order, bool) or self.order not in range(1, _MAX_ORDER + 1):
            raise ConfigError(
                f"must be an integer from 1 to {_MAX_ORDER}, got {self.order!r}", key="order"
            )


class InverseDynamicsResidual(Observer):
    """Filtered inverse-dynamics residual ``RNEA(q, v, a_hat) - tau`` (see the module docstring).

    Args:
        robot: The nominal model.
        dt: Control period, s.
        config: The filter.

    Attributes:
        alpha: Filter coefficient ``1 - exp(-dt / T)``.
    """

    def __init__(
        self, robot: Robot, dt: float, config: InverseDynamicsConfig | None = None
    ) -> None:
        super().__init__(robot, dt)
        self.config = config if config is not None else InverseDynamicsConfig()
        self.alpha = -math.expm1(-self.dt / self.config.time_constant)
        self._stages = np.zeros((self.config.order, 1, robot.nv))

    @property
    def delay(self) -> float:
        """Mean (DC group) delay of the residual behind the continuous-time torque, s."""
        # dt / 2 from the backward difference, (1 - alpha) / alpha steps per section
        return self.dt / 2.0 + self.config.order * self.dt * (1.0 - self.alpha) / self.alpha

    def _reset(self, batch: int) -> None:
        self._stages = np.zeros((self.config.order, batch, self.robot.nv))

    def step(self, terms: DynamicsTerms) -> np.ndarray:
        """Advance the filter with the terms of this step; return the residual (B, nv)."""
        if terms.step == 0:
            return self._residual
        x = terms.raw
        for s in self._stages:
            # s_k = s_{k-1} + alpha (x_k - s_{k-1})
            s += self.alpha * (x - s)
            x = s
        self._residual[...] = x
        return self._residual
