"""The diagnosis a scenario runs inside the closed loop.

- :class:`DiagnosisSpec` (a scenario's ``[diagnosis]`` table) and :class:`ToleranceSpec`.
- :class:`BatchDiagnosis`: observers (momentum, Kalman), detectors, the measurement
  validity check and online isolation of one lockstep batch.
- :func:`calibrate_series`: every detector of a diagnosis fitted on fault-free
  observer series into a :class:`fdi.detect.CalibrationSet` (fitting it on
  fault-free copies of a scenario is :func:`fdi.sim.calibration.calibrate_scenario`).
"""

from __future__ import annotations

from fdi.monitor.pipeline import BatchDiagnosis, IsolationEvent
from fdi.monitor.spec import DETECTOR_KINDS, VALIDITY, DetectorTable, DiagnosisSpec, ToleranceSpec
from fdi.monitor.wiring import DetectorSlot, calibrate_series, detector_slots, warmup_steps

__all__ = [
    "DETECTOR_KINDS",
    "VALIDITY",
    "BatchDiagnosis",
    "DetectorSlot",
    "DetectorTable",
    "DiagnosisSpec",
    "IsolationEvent",
    "ToleranceSpec",
    "calibrate_series",
    "detector_slots",
    "warmup_steps",
]
