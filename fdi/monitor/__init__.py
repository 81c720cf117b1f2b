"""The diagnosis a scenario runs inside the closed loop.

- :class:`DiagnosisSpec` (a scenario's ``[diagnosis]`` table) and :class:`ToleranceSpec`.
- :class:`BatchDiagnosis`: observers (momentum, Kalman), detectors, the measurement
  validity check and online isolation of one lockstep batch: the one diagnosis step
  of the loop, the diagnosis of recordings and the online monitor.
- :class:`Monitor`: that step fed one live sample at a time (:mod:`fdi.monitor.online`).
- :func:`calibrate_series`: every detector of a diagnosis fitted on fault-free
  observer series into a :class:`fdi.detect.CalibrationSet` (fitting it on
  fault-free copies of a scenario is :func:`fdi.sim.fit.calibrate_scenario`).
"""

from __future__ import annotations

from typing import TYPE_CHECKING

from fdi._lazy import lazy_names

if TYPE_CHECKING:
    from fdi.monitor.online import Monitor
    from fdi.monitor.pipeline import BatchDiagnosis, IsolationEvent
    from fdi.monitor.spec import (
        DETECTOR_KINDS,
        VALIDITY,
        DetectorTable,
        DiagnosisSpec,
        ToleranceSpec,
    )
    from fdi.monitor.wiring import DetectorSlot, calibrate_series, detector_slots, warmup_steps

#: Name -> its module, imported on first access: importing one piece of fdi.monitor
#: (a scenario's table, say) does not load the whole package.
_LAZY = {
    "BatchDiagnosis": "fdi.monitor.pipeline",
    "DETECTOR_KINDS": "fdi.monitor.spec",
    "DetectorSlot": "fdi.monitor.wiring",
    "DetectorTable": "fdi.monitor.spec",
    "DiagnosisSpec": "fdi.monitor.spec",
    "IsolationEvent": "fdi.monitor.pipeline",
    "Monitor": "fdi.monitor.online",
    "ToleranceSpec": "fdi.monitor.spec",
    "VALIDITY": "fdi.monitor.spec",
    "calibrate_series": "fdi.monitor.wiring",
    "detector_slots": "fdi.monitor.wiring",
    "warmup_steps": "fdi.monitor.wiring",
}


__all__ = [
    "DETECTOR_KINDS",
    "VALIDITY",
    "BatchDiagnosis",
    "DetectorSlot",
    "DetectorTable",
    "DiagnosisSpec",
    "IsolationEvent",
    "Monitor",
    "ToleranceSpec",
    "calibrate_series",
    "detector_slots",
    "warmup_steps",
]

__getattr__, __dir__ = lazy_names(__name__, _LAZY, __all__)
