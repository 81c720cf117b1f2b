"""The diagnosis a scenario runs inside the closed loop, and its calibration.

- :class:`DiagnosisSpec` (a scenario's ``[diagnosis]`` table) and :class:`ToleranceSpec`.
- :class:`BatchDiagnosis`: observers (momentum, Kalman), detectors, the measurement
  validity check and online isolation of one lockstep batch.
- :class:`CalibrationSet`: every detector's calibration for a scenario family, fitted
  on fault-free runs (:func:`calibrate_scenario`), saved and reused.
"""

from __future__ import annotations

import importlib
from typing import TYPE_CHECKING, Any

from fdi.monitor.spec import DETECTOR_KINDS, VALIDITY, DiagnosisSpec, ToleranceSpec

if TYPE_CHECKING:
    from fdi.monitor.calibration import CalibrationSet, calibrate_series, fingerprint
    from fdi.monitor.pipeline import BatchDiagnosis, IsolationEvent

# fdi.scenario imports the spec module, and the calibration and pipeline modules import
# fdi.scenario through the detectors: they load on first use.
_LAZY = {
    "CalibrationSet": "fdi.monitor.calibration",
    "calibrate_series": "fdi.monitor.calibration",
    "fingerprint": "fdi.monitor.calibration",
    "BatchDiagnosis": "fdi.monitor.pipeline",
    "IsolationEvent": "fdi.monitor.pipeline",
}


def __getattr__(name: str) -> Any:
    if name in _LAZY:
        return getattr(importlib.import_module(_LAZY[name]), name)
    raise AttributeError(f"module 'fdi.monitor' has no attribute {name!r}")


__all__ = [
    "DETECTOR_KINDS",
    "VALIDITY",
    "BatchDiagnosis",
    "CalibrationSet",
    "DiagnosisSpec",
    "IsolationEvent",
    "ToleranceSpec",
    "calibrate_scenario",
    "calibrate_series",
    "fingerprint",
]


def calibrate_scenario(scenario: Any, runs: int | None = None) -> CalibrationSet:
    """Fit a scenario's detectors on fault-free copies of it (see :mod:`fdi.sim.prepare`).

    Args:
        scenario: A :class:`fdi.Scenario`, or a shipped scenario name or path.
        runs: Fault-free runs (default: the scenario's ``diagnosis.calibration_runs``).
    """
    import dataclasses

    from fdi.scenario import Scenario
    from fdi.sim.prepare import RobotCache, fit_calibration

    s = scenario if isinstance(scenario, Scenario) else Scenario.load(str(scenario))
    if runs is not None:
        s = s.replace(diagnosis=dataclasses.replace(s.diagnosis, calibration_runs=runs))
    return fit_calibration(s, RobotCache())
