"""Joint sensor noise as variances, the input of the observers' noise covariances.

The closed loop measures every joint as (see :mod:`fdi.sim.loop`)::

    y_q = Q(q + n_q),   n_q ~ N(0, s_q^2),   Q rounds to multiples of the encoder step h
    y_v = v + n_v,      n_v ~ N(0, s_v^2)

and reads the joint torque (``[sensors.torque]``, :mod:`fdi.sim.torque_sensing`)
with a white noise of its own, drawn every step::

    y_tau = tau_m + n_tau,   n_tau ~ N(0, s_tau^2)   (s_tau = 0 when it reads the command)

Treating the rounding error as uniform on [-h/2, h/2] and independent of the
noise, the measurement errors have the variances::

    var(y_q - q) = s_q^2 + h^2 / 12
    var(y_v - v) = s_v^2
    var(n_tau)   = s_tau^2
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from fdi._joints import joint_values
from fdi.errors import ConfigError
from fdi.sensors import SensorSpec, TorqueKind

__all__ = ["SensorNoise", "per_joint"]


def per_joint(value: float | Sequence[float], nv: int, key: str) -> np.ndarray:
    """One value per joint: a scalar broadcast to ``(nv,)`` or a sequence of length ``nv``.

    Raises:
        ConfigError: ``key`` names a sequence of the wrong length.
    """
    arr = np.array(value, dtype=np.float64)
    if arr.ndim == 0:
        return np.full(nv, float(arr))
    if arr.shape != (nv,):
        raise ConfigError(
            f"expected one value or {nv} values (one per joint), got {value}", key=key
        )
    return arr


def _check_nonnegative(value: float | tuple[float, ...], key: str) -> None:
    values = value if isinstance(value, tuple) else (value,)
    for i, x in enumerate(values):
        if not (math.isfinite(x) and x >= 0.0):
            where = f"{key}[{i}]" if isinstance(value, tuple) else key
            raise ConfigError(f"must be a finite number >= 0, got {x}", key=where)


@dataclass(frozen=True)
class SensorNoise:
    """Joint measurement noise: Gaussian noise plus encoder quantisation, and torque noise.

    Each field is one value for every joint or a tuple with one value per joint.

    Attributes:
        position_std: Standard deviation s_q of the position noise, rad (m for a prismatic joint).
        velocity_std: Standard deviation s_v of the velocity noise, rad/s.
        resolution: Encoder step h, rad (0: no quantisation).
        torque_std: Standard deviation s_tau of the white noise on the measured joint
            torque the observers read, N m (0: they read the command).
    """

    position_std: float | tuple[float, ...] = 0.0
    velocity_std: float | tuple[float, ...] = 0.0
    resolution: float | tuple[float, ...] = 0.0
    torque_std: float | tuple[float, ...] = 0.0

    def __post_init__(self) -> None:
        for name in ("position_std", "velocity_std", "resolution", "torque_std"):
            _check_nonnegative(getattr(self, name), name)

    @classmethod
    def from_spec(cls, spec: SensorSpec) -> SensorNoise:
        """The noise of a scenario's sensor model (:class:`fdi.sensors.SensorSpec`).

        ``torque_std`` is ``[sensors.torque] noise_std``, the σ the plant draws the
        measured torque's noise with (:mod:`fdi.sim.torque_sensing`); 0 when the
        observers read the command (``kind = "command"``).
        """
        torque: float | tuple[float, ...] = 0.0
        if spec.torque.kind is not TorqueKind.COMMAND:
            values = joint_values(spec.torque.noise_std)
            if len(values) == 1:
                torque = float(values[0])
            elif values:
                torque = tuple(float(x) for x in values)
        return cls(
            position_std=float(spec.position_noise_std),
            velocity_std=float(spec.velocity_noise_std),
            resolution=float(spec.resolution),
            torque_std=torque,
        )

    def position_variance(self, nv: int) -> np.ndarray:
        """Variance of the position error per joint, s_q^2 + h^2 / 12, rad², shape ``(nv,)``."""
        s_q = per_joint(self.position_std, nv, "position_std")
        h = per_joint(self.resolution, nv, "resolution")
        # var = s_q^2 + h^2 / 12 (uniform rounding error)
        return s_q**2 + h**2 / 12.0

    def velocity_variance(self, nv: int) -> np.ndarray:
        """Variance of the velocity error per joint, s_v^2, (rad/s)², shape ``(nv,)``."""
        return per_joint(self.velocity_std, nv, "velocity_std") ** 2

    def torque_variance(self, nv: int) -> np.ndarray:
        """Variance of the measured torque's noise per joint, s_tau^2, (N m)², shape ``(nv,)``."""
        return per_joint(self.torque_std, nv, "torque_std") ** 2
