"""Change detectors on residuals and innovations, events, and threshold calibration.

Detectors (batched, online, with an exact offline twin): a fixed threshold with
debounce and hold, the two-sided CUSUM, a sliding-window GLR for a mean change
of unknown size, and a windowed χ² test on the NIS. Thresholds are calibrated
from fault-free series to a target false-alarm rate per hour, and the
calibration is saved to a TOML or JSON file that later runs reuse::

    cal = calibrate(fault_free_residual, Cusum(shift=1.0), dt=1e-3,
                    target=CalibrationTarget(false_alarms_per_hour=1.0), robot="arm2dof")
    cal.save("cusum.toml")
    det = Calibration.load("cusum.toml", robot="arm2dof", nv=2).make_detector()
    trace = det.run(residual)            # (n, nv) -> alarms, statistic
    events = trace.events(min_separation=0.5)

The detectors form one registry (:data:`DETECTORS`, :mod:`fdi.detect.registry`),
of classes of the detector protocol (:class:`Detector`, :mod:`fdi.detect.protocol`):
the shipped :class:`Threshold`, :class:`Cusum`, :class:`Glr` and :class:`Chi2`
(:mod:`fdi.detect.kinds`) as any of your own, passed as an object or registered
with ``DETECTORS.register``; :func:`check_detector` runs
the family's conformance rules on a registered kind. Calibration files share one format
(:mod:`fdi.detect.record` for one detector, :mod:`fdi.detect.calibration_set`
for a scenario family's set).
"""

from __future__ import annotations

from typing import TYPE_CHECKING

from fdi._lazy import lazy_names

if TYPE_CHECKING:
    from fdi.detect.arl import ArlMethod, cusum_arl, cusum_arl_one_sided, cusum_threshold_for_arl
    from fdi.detect.base import BatchDetector, DetectionEvent, DetectorTrace, LevelDetector
    from fdi.detect.calibration_set import CalibrationSet
    from fdi.detect.check import check_detector
    from fdi.detect.chi2 import Chi2, Chi2Detector
    from fdi.detect.cusum import Cusum, CusumDetector
    from fdi.detect.events import OnsetTracker, alarm_events, alarm_onsets
    from fdi.detect.factory import (
        DetectorConfig,
        detector_config_from_dict,
        detector_config_to_dict,
        make_detector,
    )
    from fdi.detect.fitting import calibrate
    from fdi.detect.glr import Glr, GlrDetector
    from fdi.detect.kinds import SHIPPED
    from fdi.detect.native import NativeDetector
    from fdi.detect.noise import NoiseModel
    from fdi.detect.protocol import Detector
    from fdi.detect.rates import RateEstimate, poisson_interval
    from fdi.detect.record import (
        Calibration,
        CalibrationData,
        CalibrationMethod,
        CalibrationTarget,
    )
    from fdi.detect.registry import DETECTORS, DetectorContext, DetectorEntry
    from fdi.detect.threshold import Threshold, ThresholdDetector

#: Module -> the names it defines, imported on first access: importing one piece of
#: fdi.detect (a scenario's table, say) does not load the whole package.
_LAZY = {
    "fdi.detect.arl": ("ArlMethod", "cusum_arl", "cusum_arl_one_sided", "cusum_threshold_for_arl"),
    "fdi.detect.base": ("BatchDetector", "DetectionEvent", "DetectorTrace", "LevelDetector"),
    "fdi.detect.calibration_set": ("CalibrationSet",),
    "fdi.detect.check": ("check_detector",),
    "fdi.detect.chi2": ("Chi2", "Chi2Detector"),
    "fdi.detect.cusum": ("Cusum", "CusumDetector"),
    "fdi.detect.events": ("OnsetTracker", "alarm_events", "alarm_onsets"),
    "fdi.detect.factory": (
        "DetectorConfig",
        "detector_config_from_dict",
        "detector_config_to_dict",
        "make_detector",
    ),
    "fdi.detect.fitting": ("calibrate",),
    "fdi.detect.glr": ("Glr", "GlrDetector"),
    "fdi.detect.kinds": ("DETECTORS", "SHIPPED"),
    "fdi.detect.native": ("NativeDetector",),
    "fdi.detect.noise": ("NoiseModel",),
    "fdi.detect.protocol": ("Detector",),
    "fdi.detect.rates": ("RateEstimate", "poisson_interval"),
    "fdi.detect.record": (
        "Calibration",
        "CalibrationData",
        "CalibrationMethod",
        "CalibrationTarget",
    ),
    "fdi.detect.registry": ("DetectorContext", "DetectorEntry"),
    "fdi.detect.threshold": ("Threshold", "ThresholdDetector"),
}


__all__ = [
    "DETECTORS",
    "SHIPPED",
    "ArlMethod",
    "BatchDetector",
    "Calibration",
    "CalibrationData",
    "CalibrationMethod",
    "CalibrationSet",
    "CalibrationTarget",
    "Chi2",
    "Chi2Detector",
    "Cusum",
    "CusumDetector",
    "DetectionEvent",
    "Detector",
    "DetectorConfig",
    "DetectorContext",
    "DetectorEntry",
    "DetectorTrace",
    "Glr",
    "GlrDetector",
    "LevelDetector",
    "NativeDetector",
    "NoiseModel",
    "OnsetTracker",
    "RateEstimate",
    "Threshold",
    "ThresholdDetector",
    "alarm_events",
    "alarm_onsets",
    "calibrate",
    "check_detector",
    "cusum_arl",
    "cusum_arl_one_sided",
    "cusum_threshold_for_arl",
    "detector_config_from_dict",
    "detector_config_to_dict",
    "make_detector",
    "poisson_interval",
]

__getattr__, __dir__ = lazy_names(__name__, _LAZY, __all__)
