"""Settings of the PID law: what the derivative gain multiplies, anti-windup, compensation.

:class:`PIDConfig` is shared by :class:`fdi.control.pid.PID` and the fuzzy PID
(:class:`fdi.control.fuzzy_pid.FuzzyPID`); the law itself is described in
:mod:`fdi.control.pid`.
"""

from __future__ import annotations

import enum
from dataclasses import dataclass

__all__ = ["AntiWindup", "DerivativeMode", "PIDConfig"]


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
    """

    gravity_compensation: bool = True
    feedforward: bool = False
    derivative: DerivativeMode = DerivativeMode.ERROR_RATE
    anti_windup: AntiWindup = AntiWindup.CLAMPING
