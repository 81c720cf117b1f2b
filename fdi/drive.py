"""The command path of the joint drives: the ``[plant.drive]`` table of a scenario.

Between the controller's command and the torque of the motor a real drive
filters and rate-limits (Franka: a 100 Hz first-order low-pass in libfranka
``lowpass_filter.h`` and a 1000 N·m/s torque-rate limit, Franka docs, joint
control parameters), after the communication delay ``plant.mismatch.actuator_delay``::

    u_k   = tau_cmd_{k-d}                                   delay of d periods
    y_k   = y_{k-1} + α (u_k - y_{k-1}),  α = 1 - exp(-2π f_c dt)   low-pass
    tau_k = tau_{k-1} + clip(y_k - tau_{k-1}, -ρ dt, ρ dt)  rate limit ρ

``α`` is the exact discretisation of ``1 / (1 + s / (2π f_c))`` under a held
input: a unit step reaches ``1 - e⁻¹`` after one time constant ``1 / (2π f_c)``.
Both stages start at the first command (no start-up transient). All zero (the
default) is no filter and no limit.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from fdi._fields import validated
from fdi._joints import as_joint_tuple as _as_joint_tuple
from fdi._joints import joint_values
from fdi.errors import ConfigError

__all__ = ["DriveSpec"]


@validated
@dataclass(frozen=True)
class DriveSpec:
    """Torque-rate limit and command low-pass of every joint's drive.

    Attributes:
        rate_limit: Torque-rate limit ``ρ`` per joint, N·m/s (one value: every
            joint; 0 or empty: none).
        lowpass_hz: Cut-off ``f_c`` of the first-order command low-pass, Hz (0: none).
    """

    rate_limit: tuple[float, ...] | float = ()
    lowpass_hz: float = 0.0

    def __post_init__(self) -> None:
        _as_joint_tuple(self, "rate_limit")
        for i, value in enumerate(joint_values(self.rate_limit)):
            if not (math.isfinite(value) and value >= 0):
                raise ConfigError(
                    f"must be a finite rate >= 0 N·m/s (0: no limit), got {value}",
                    key=f"rate_limit[{i}]",
                )
        if not (math.isfinite(self.lowpass_hz) and self.lowpass_hz >= 0):
            raise ConfigError(
                f"must be a finite cut-off >= 0 Hz (0: no filter), got {self.lowpass_hz}",
                key="lowpass_hz",
            )

    @property
    def ideal(self) -> bool:
        """Whether the drive passes the command through unchanged."""
        return not any(joint_values(self.rate_limit)) and self.lowpass_hz == 0.0

    def rates(self, nv: int) -> np.ndarray:
        """``ρ`` per joint ``(nv,)``, N·m/s, ``inf`` where there is no limit.

        Raises:
            ConfigError: Neither one value nor ``nv`` values.
        """
        values = joint_values(self.rate_limit)
        if len(values) not in (0, 1, nv):
            raise ConfigError(
                f"give one value (every joint) or one per joint: the robot has {nv} joints, "
                f"got {len(values)} values",
                key="plant.drive.rate_limit",
            )
        rho = np.broadcast_to(np.array(values or (0.0,), dtype=float), (nv,)).copy()
        rho[rho == 0.0] = np.inf
        return rho

    def alpha(self, dt: float) -> float:
        """The low-pass gain ``α = 1 - exp(-2π f_c dt)`` (1: no filter)."""
        if self.lowpass_hz == 0.0:
            return 1.0
        return 1.0 - math.exp(-2.0 * math.pi * self.lowpass_hz * dt)
