"""The joint sensors of a scenario (its ``[sensors]`` table).

A configuration record below both the scenario and the observers, so that
:mod:`fdi.scenario` and :mod:`fdi.observers.sensor_model` each import it and
neither imports the other. :class:`fdi.scenario.SensorSpec` is this class.

What the observers read as the joint torque is ``[sensors.torque]``
(:class:`TorqueSensingSpec`); the measured velocity is either an independent
sensor (``velocity = "sensor"``) or derived from the encoder
(``velocity = "encoder"``, :class:`VelocitySource`).
"""

from __future__ import annotations

import enum
import math
from dataclasses import dataclass, field

from fdi._fields import validated
from fdi._joints import as_joint_tuple as _as_joint_tuple
from fdi._joints import joint_values
from fdi.errors import ConfigError

__all__ = ["SensorSpec", "TorqueKind", "TorqueSensingSpec", "VelocitySource"]


class VelocitySource(enum.Enum):
    """Where the measured joint velocity comes from.

    ``sensor``: ``y_v = v + n_v``, an independent velocity sensor. ``encoder``: the
    quantised, noisy position differenced and low-passed, as most drives report it::

        y_v,k = y_v,k-1 + β ((y_q,k - y_q,k-1) / dt - y_v,k-1),  β = 1 - exp(-2π f_v dt)
    """

    SENSOR = "sensor"
    ENCODER = "encoder"


class TorqueKind(enum.Enum):
    """What the observers read as the joint torque (see :class:`TorqueSensingSpec`)."""

    COMMAND = "command"
    MOTOR_CURRENT = "motor_current"
    TORQUE_SENSOR = "torque_sensor"


@validated
@dataclass(frozen=True)
class TorqueSensingSpec:
    """The joint-torque measurement the observers read (``[sensors.torque]``).

    Per joint, with ``tau_d`` the drive's output (after delay, low-pass and rate
    limit, saturated) and ``tau`` the torque the joint receives (after actuator
    faults)::

        command:        tau_m = clip(tau_cmd)                       the controller's output
        motor_current:  tau_m = (1 + e) tau_d + n + A sin(P q + φ)   k_t i, before the gear
        torque_sensor:  tau_m = tau + o + w(t) + n                   link side, after the gear
                        w(t) random walk, w_k = w_k-1 + σ_w √dt ε_k

    ``e ~ N(0, gain_error²)``, ``o ~ N(0, offset_std²)`` and the ripple phase
    ``φ ~ U(0, 2π)`` are drawn once per physical arm (its arm seed); ``n ~ N(0,
    noise_std²)`` and ``ε`` per step from the run's seed.

    A motor current measures the drive's own output: an actuator fault (bias,
    loss of effectiveness in motor or gear) acts after it, so it stays in the
    momentum residual. A link-side sensor measures the fault's torque too: the
    residual does not see it, the commanded-vs-measured difference does.

    Attributes:
        kind: Which measurement.
        noise_std: ``σ_n`` per joint, N·m (one value: every joint).
        gain_error: Relative 1σ of the torque-constant error ``e`` (motor current).
        ripple: Ripple amplitude ``A`` per joint, N·m (motor current).
        ripple_periods: ``P``, ripple periods per joint revolution (motor current).
        offset_std: 1σ of the offset ``o`` per joint, N·m (torque sensor).
        offset_drift: ``σ_w`` per joint, N·m/√s, the offset's random walk (torque sensor).
    """

    kind: TorqueKind = TorqueKind.COMMAND
    noise_std: tuple[float, ...] | float = ()
    gain_error: float = 0.0
    ripple: tuple[float, ...] | float = ()
    ripple_periods: float = 0.0
    offset_std: tuple[float, ...] | float = ()
    offset_drift: tuple[float, ...] | float = ()

    def __post_init__(self) -> None:
        for name in ("noise_std", "ripple", "offset_std", "offset_drift"):
            _as_joint_tuple(self, name)
        for name in ("noise_std", "ripple", "offset_std", "offset_drift"):
            for i, value in enumerate(joint_values(getattr(self, name))):
                if not (math.isfinite(value) and value >= 0):
                    raise ConfigError(
                        f"must be a finite value >= 0, got {value}", key=f"{name}[{i}]"
                    )
        for name in ("gain_error", "ripple_periods"):
            value = getattr(self, name)
            if not (math.isfinite(value) and value >= 0):
                raise ConfigError(f"must be a finite value >= 0, got {value}", key=name)
        if self.kind is not TorqueKind.MOTOR_CURRENT:
            for name in ("gain_error", "ripple", "ripple_periods"):
                if any(joint_values(getattr(self, name))):
                    raise ConfigError(
                        f"is a motor-current term; kind is {self.kind.value!r}", key=name
                    )
        if self.kind is not TorqueKind.TORQUE_SENSOR:
            for name in ("offset_std", "offset_drift"):
                if any(joint_values(getattr(self, name))):
                    raise ConfigError(
                        f"is a torque-sensor term; kind is {self.kind.value!r}", key=name
                    )
        if self.kind is TorqueKind.COMMAND and any(joint_values(self.noise_std)):
            raise ConfigError("the command is read exactly: no noise_std", key="noise_std")


@validated
@dataclass(frozen=True)
class SensorSpec:
    """Joint sensor model: encoder quantisation plus seeded Gaussian noise.

    Attributes:
        position_noise_std: Standard deviation of position noise, rad.
        velocity_noise_std: Standard deviation of velocity noise, rad/s (the
            independent sensor's; with ``velocity = "encoder"`` the σ the
            observers assume).
        encoder_counts_per_rev: Encoder resolution; the position is rounded to
            multiples of 2π / counts (0 disables quantisation).
        velocity: Where the measured velocity comes from.
        velocity_filter_hz: Cut-off ``f_v`` of the encoder velocity's low-pass, Hz.
        torque: The joint-torque measurement the observers read.
    """

    position_noise_std: float = 0.0
    velocity_noise_std: float = 0.0
    encoder_counts_per_rev: int = 0
    velocity: VelocitySource = VelocitySource.SENSOR
    velocity_filter_hz: float = 100.0
    torque: TorqueSensingSpec = field(default_factory=TorqueSensingSpec)

    def __post_init__(self) -> None:
        for name in ("position_noise_std", "velocity_noise_std", "encoder_counts_per_rev"):
            if getattr(self, name) < 0:
                raise ConfigError(f"must be >= 0, got {getattr(self, name)}", key=name)
        if not (math.isfinite(self.velocity_filter_hz) and self.velocity_filter_hz > 0):
            raise ConfigError(
                f"must be a finite cut-off > 0 Hz, got {self.velocity_filter_hz}",
                key="velocity_filter_hz",
            )

    @property
    def resolution(self) -> float:
        """Encoder step, rad (0 when not quantised)."""
        if self.encoder_counts_per_rev == 0:
            return 0.0
        return 2.0 * math.pi / self.encoder_counts_per_rev
