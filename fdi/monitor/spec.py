"""What a scenario's diagnosis runs: observers, detectors, calibration, isolation, tolerance.

The ``[diagnosis]`` table of a scenario::

    [diagnosis]
    momentum_gain = 100.0                  # K of the momentum observer, 1/s
    detectors = ["threshold", "cusum", "glr", "chi2"]
    primary = "cusum"                      # drives isolation and fault-tolerant control
    false_alarms_per_hour = 1.0            # calibration target
    calibration = "calibration.toml"       # saved thresholds; "" = calibrate from fault-free runs

    [diagnosis.kalman]
    disturbance_intensity = 1e-3           # (N m)^2/s

    [diagnosis.tolerance]
    adapt = true                           # fuzzy PID gains from the diagnosed state
    compensate = true                      # tau <- tau - d_hat after an actuator/external diagnosis
    gain_boost = 2.0                       # largest factor on Kp, Ki of a diagnosed joint
    full_boost_at = 0.1                    # |d_hat| / effort limit at which the boost is full
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

from fdi.errors import ConfigError
from fdi.observers.kalman import KalmanConfig

__all__ = ["DETECTOR_KINDS", "VALIDITY", "DiagnosisSpec", "ToleranceSpec"]

#: Detectors a diagnosis may run, by name: the residual detectors watch the
#: momentum residual per joint, ``chi2`` the Kalman NIS.
DETECTOR_KINDS = ("threshold", "cusum", "glr", "chi2")
#: Name of the measurement validity check (a non-finite sample is an alarm on its joint);
#: it always runs and needs no calibration.
VALIDITY = "validity"


@dataclass(frozen=True)
class ToleranceSpec:
    """Fault-tolerant control: what the controller does with the diagnosis.

    Both actions start on a joint once the isolator names an actuator or external
    fault there (see :mod:`fdi.monitor.tolerance` for the laws).

    Attributes:
        adapt: Feed the diagnosed state into the fuzzy PID's gain adaptation: on
            a diagnosed joint, ``Kp`` and ``Ki`` (as the rule base schedules them)
            are multiplied by ``β = 1 + (gain_boost - 1) σ``, with ``σ`` in [0, 1]
            the Kalman disturbance estimate ``|d̂|`` (less 3 standard deviations)
            relative to ``full_boost_at`` times the joint's effort limit.
        compensate: Subtract the Kalman disturbance estimate from the command of
            a diagnosed joint (``tau <- tau - d_hat``).
        gain_boost: Largest factor ``β`` on the proportional and integral gains of
            a diagnosed joint under ``adapt``, >= 1 (1 turns the boost off).
        full_boost_at: Estimated fault torque at which ``β`` reaches
            ``gain_boost``, as a fraction of the joint's effort limit, in (0, 1].
    """

    adapt: bool = False
    compensate: bool = False
    gain_boost: float = 2.0
    full_boost_at: float = 0.1

    def __post_init__(self) -> None:
        for name in ("adapt", "compensate"):
            if not isinstance(getattr(self, name), bool):
                raise ConfigError(f"must be true or false, got {getattr(self, name)!r}", key=name)
        if not (math.isfinite(self.gain_boost) and self.gain_boost >= 1.0):
            raise ConfigError(
                f"must be a finite number >= 1, got {self.gain_boost}", key="gain_boost"
            )
        if not (math.isfinite(self.full_boost_at) and 0.0 < self.full_boost_at <= 1.0):
            raise ConfigError(
                f"must be a fraction of the effort limit in (0, 1], got {self.full_boost_at}",
                key="full_boost_at",
            )

    @property
    def active(self) -> bool:
        """Whether the controller uses the diagnosis at all."""
        return self.adapt or self.compensate


@dataclass(frozen=True)
class DiagnosisSpec:
    """The diagnosis of a scenario (see the module docstring).

    Attributes:
        enabled: Run observers and detectors; ``None`` (default) runs them when the
            sensors have velocity noise (the Kalman filter's measurement noise).
        momentum_gain: Gain ``K`` of the momentum observer, 1/s (time constant 1/K).
        kalman: Disturbance model of the Kalman observer.
        detectors: Detectors to run, from :data:`DETECTOR_KINDS`.
        primary: The detector whose events drive isolation and tolerance; one of ``detectors``.
        false_alarms_per_hour: Calibration target per detector, 1/h, > 0.
        calibration: Saved calibration set (TOML) to reuse; ``""`` calibrates on
            fault-free copies of the scenario before the runs.
        calibration_runs: Fault-free runs of the scenario's length for calibration, >= 1.
        chi2_window: Samples summed by the χ² test on the NIS, >= 1.
        min_separation: Shortest gap between two events of a detector on a joint, s.
        isolation_delay: Time after a detection the isolator waits for, s (its window).
        grace: Time after a fault's end during which a detection still counts, s.
        tolerance: Fault-tolerant control options.
    """

    enabled: bool | None = None
    momentum_gain: float = 100.0
    kalman: KalmanConfig = field(default_factory=KalmanConfig)
    detectors: tuple[str, ...] = DETECTOR_KINDS
    primary: str = "cusum"
    false_alarms_per_hour: float = 1.0
    calibration: str = ""
    calibration_runs: int = 4
    chi2_window: int = 20
    min_separation: float = 0.05
    isolation_delay: float = 0.05
    grace: float = 0.2
    tolerance: ToleranceSpec = field(default_factory=ToleranceSpec)

    def __post_init__(self) -> None:
        for name in ("momentum_gain", "false_alarms_per_hour", "isolation_delay"):
            value = getattr(self, name)
            if not (math.isfinite(value) and value > 0):
                raise ConfigError(f"must be a finite number > 0, got {value}", key=name)
        for name in ("min_separation", "grace"):
            value = getattr(self, name)
            if not (math.isfinite(value) and value >= 0):
                raise ConfigError(f"must be a finite number >= 0 s, got {value}", key=name)
        if not self.detectors:
            raise ConfigError(
                f"needs at least one detector; valid: {', '.join(DETECTOR_KINDS)}", key="detectors"
            )
        for i, name in enumerate(self.detectors):
            if name not in DETECTOR_KINDS:
                raise ConfigError(
                    f"unknown detector {name!r}; valid: {', '.join(DETECTOR_KINDS)}",
                    key=f"detectors[{i}]",
                )
        if len(set(self.detectors)) != len(self.detectors):
            raise ConfigError(f"lists a detector twice: {list(self.detectors)}", key="detectors")
        if self.primary not in self.detectors:
            raise ConfigError(
                f"{self.primary!r} is not among the detectors {list(self.detectors)}",
                key="primary",
            )
        for name in ("calibration_runs", "chi2_window"):
            if getattr(self, name) < 1:
                raise ConfigError(f"must be an integer >= 1, got {getattr(self, name)}", key=name)
