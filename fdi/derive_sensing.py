"""The sensing of a derived scenario: the shipped bases' sensors, scaled to the arm.

As on ``arm2dof-nominal`` and ``ur5-nominal``: a 17-bit encoder, position noise
2e-5 rad and velocity noise 1e-3 rad/s, and the torque the observers read is the
motor current times a torque constant (``[sensors.torque] kind = "motor_current"``),
with noise :data:`TORQUE_NOISE_SHARE` and ripple :data:`RIPPLE_SHARE` of each
joint's effort limit (UR CB3 current-based estimates resolve ±5 N·m on 150 N·m
joints, Panda's residuals after identification are 0.16-1.0 N·m RMS on 87 N·m:
Gaz et al., RA-L 2019; the ripple and the torque-constant error are assumptions,
docs/sensing.md). With velocity noise the diagnosis runs (its Kalman observer
needs a measurement noise).
"""

from __future__ import annotations

from typing import Any

import numpy as np

__all__ = [
    "ENCODER_COUNTS",
    "GAIN_ERROR",
    "POSITION_NOISE",
    "RIPPLE_PERIODS",
    "RIPPLE_SHARE",
    "TORQUE_NOISE_SHARE",
    "VELOCITY_NOISE",
    "derived_sensors",
]

#: Encoder counts per revolution (17 bit), as on the shipped bases.
ENCODER_COUNTS = 131072
#: Position noise σ, rad.
POSITION_NOISE = 2e-5
#: Velocity noise σ, rad/s.
VELOCITY_NOISE = 1e-3
#: Torque reading noise σ as a share of the joint's effort limit.
TORQUE_NOISE_SHARE = 0.003
#: Torque ripple amplitude as a share of the joint's effort limit (assumed).
RIPPLE_SHARE = 0.001
#: Ripple periods per joint revolution: 6 per motor turn through a 100:1 gear (assumed).
RIPPLE_PERIODS = 600.0
#: 1σ error of the torque constant (assumed).
GAIN_ERROR = 0.02


def derived_sensors(effort_max: np.ndarray) -> dict[str, Any]:
    """The ``[sensors]`` table of a derived scenario for joints of these effort limits.

    Args:
        effort_max: ``(nv,)`` effort limits, N·m (N for a prismatic joint).

    Returns:
        A table for :meth:`fdi.Scenario.from_dict`: encoder, noise and torque sensing.
    """
    effort = np.asarray(effort_max, dtype=np.float64)
    return {
        "position_noise_std": POSITION_NOISE,
        "velocity_noise_std": VELOCITY_NOISE,
        "encoder_counts_per_rev": ENCODER_COUNTS,
        "torque": {
            "kind": "motor_current",
            "noise_std": [float(f"{x:.3g}") for x in TORQUE_NOISE_SHARE * effort],
            "gain_error": GAIN_ERROR,
            "ripple": [float(f"{x:.3g}") for x in RIPPLE_SHARE * effort],
            "ripple_periods": RIPPLE_PERIODS,
        },
    }
