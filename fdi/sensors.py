"""The joint sensors of a scenario (its ``[sensors]`` table).

A configuration record below both the scenario and the observers, so that
:mod:`fdi.scenario` and :mod:`fdi.observers.sensor_model` each import it and
neither imports the other. :class:`fdi.scenario.SensorSpec` is this class.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from fdi.errors import ConfigError

__all__ = ["SensorSpec"]


@dataclass(frozen=True)
class SensorSpec:
    """Joint sensor model: encoder quantisation plus seeded Gaussian noise.

    Attributes:
        position_noise_std: Standard deviation of position noise, rad.
        velocity_noise_std: Standard deviation of velocity noise, rad/s.
        encoder_counts_per_rev: Encoder resolution; the position is rounded to
            multiples of 2π / counts (0 disables quantisation).
    """

    position_noise_std: float = 0.0
    velocity_noise_std: float = 0.0
    encoder_counts_per_rev: int = 0

    def __post_init__(self) -> None:
        for name in ("position_noise_std", "velocity_noise_std", "encoder_counts_per_rev"):
            if getattr(self, name) < 0:
                raise ConfigError(f"must be >= 0, got {getattr(self, name)}", key=name)

    @property
    def resolution(self) -> float:
        """Encoder step, rad (0 when not quantised)."""
        if self.encoder_counts_per_rev == 0:
            return 0.0
        return 2.0 * math.pi / self.encoder_counts_per_rev
