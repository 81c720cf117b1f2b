"""Settings of the PID law: what the derivative gain multiplies, anti-windup, compensation.

:class:`PIDConfig` is shared by :class:`fdi.control.pid.PID` and the fuzzy PID
(:class:`fdi.control.fuzzy_pid.FuzzyPID`); the law itself is described in
:mod:`fdi.control.pid`.
"""

from __future__ import annotations

import enum
from dataclasses import dataclass

from fdi._fields import validated

__all__ = ["AntiWindup", "DerivativeMode", "PIDConfig", "SignalSource"]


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


class SignalSource(enum.Enum):
    """Where a controller input comes from: the sensors, or the state observer."""

    #: The measured sample (held over a lost one).
    MEASURED = "measured"
    #: The loop's state estimate from the Kalman observer (:mod:`fdi.sim.estimate`),
    #: handed to :meth:`fdi.control.pid.PID.step` as ``estimate``; the measured
    #: sample where the estimate is not valid.
    OBSERVER = "observer"


@validated
@dataclass(frozen=True)
class PIDConfig:
    """Settings of the PID law shared by :class:`~fdi.control.pid.PID` and the fuzzy PID.

    Built in code (:attr:`fdi.control.factory.ControllerSpec.pid_config` fills it
    from a scenario's ``[controller]`` table).

    Attributes:
        gravity_compensation: Add ``g(q_meas)`` of the nominal model.
        feedforward: Add ``M(q_ref) a_ref + C(q_ref, v_ref) v_ref`` of the
            nominal model (computed as ``RNEA(q_ref, v_ref, a_ref) - g(q_ref)``).
        derivative: What ``Kd`` multiplies.
        anti_windup: Integral behaviour under saturation.
        schedule_error: Source of the error ``e`` a gain schedule reads
            (``q_ref - q_meas`` or ``q_ref - q_hat``); the P and I terms always
            act on the measured error.
        schedule_rate: Source of the error rate ``ec`` a gain schedule reads
            (``v_ref - v_meas`` or ``v_ref - v_hat``).
        derivative_source: Velocity the derivative term acts on.
    """

    gravity_compensation: bool = True
    feedforward: bool = False
    derivative: DerivativeMode = DerivativeMode.ERROR_RATE
    anti_windup: AntiWindup = AntiWindup.CLAMPING
    schedule_error: SignalSource = SignalSource.MEASURED
    schedule_rate: SignalSource = SignalSource.MEASURED
    derivative_source: SignalSource = SignalSource.MEASURED

    @property
    def uses_estimate(self) -> bool:
        """Whether any input comes from the state observer."""
        obs = SignalSource.OBSERVER
        return obs in (self.schedule_error, self.schedule_rate, self.derivative_source)
