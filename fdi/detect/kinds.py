"""The shipped detector kinds, one registry entry each (see :mod:`fdi.detect.registry`).

In a diagnosis the residual detectors watch the momentum residual (N·m) and the
kinematic consistency residual (rad/s) of each joint, normalised to their
fault-free spread; the χ² test watches the Kalman NIS. Their defaults: the
threshold test on ``|z|`` with a debounce of 3 samples, CUSUM tuned for a shift
of 4 standard deviations, GLR over 30 samples, and the χ² test summing the
diagnosis's ``chi2_window`` NIS samples of ``nv`` degrees of freedom each.
"""

from __future__ import annotations

from fdi.detect.chi2 import Chi2Config, Chi2Detector
from fdi.detect.cusum import CusumConfig, CusumDetector
from fdi.detect.glr import GlrConfig, GlrDetector
from fdi.detect.registry import DETECTORS, DetectorEntry
from fdi.detect.threshold import ThresholdConfig, ThresholdDetector

__all__ = ["SHIPPED"]

_RESIDUALS = ("residual", "consistency")

#: The detectors of the toolkit, in the order a diagnosis runs them by default.
SHIPPED = DETECTORS.ship((
    DetectorEntry(
        "threshold", ThresholdConfig, ThresholdDetector, _RESIDUALS, "|z|", "σ",
        defaults=lambda ctx: {"debounce": 3},
        description="fixed threshold on the normalised residual, with debounce and hold",
    ),
    DetectorEntry(
        "cusum", CusumConfig, CusumDetector, _RESIDUALS, "CUSUM g", "σ",
        defaults=lambda ctx: {"shift": 4.0},
        description="two-sided CUSUM for a mean shift of the normalised residual",
    ),
    DetectorEntry(
        "glr", GlrConfig, GlrDetector, _RESIDUALS, "GLR log-likelihood ratio", "1",
        defaults=lambda ctx: {"window": 30},
        description="sliding-window GLR for a mean change of unknown size",
    ),
    DetectorEntry(
        "chi2", Chi2Config, Chi2Detector, ("nis",), "windowed NIS", "1",
        defaults=lambda ctx: {"dof": ctx.nv, "window": ctx.window},
        description="windowed chi-squared test on the Kalman filter's NIS",
    ),
))  # fmt: skip
