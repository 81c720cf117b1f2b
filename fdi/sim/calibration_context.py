"""What a saved calibration set is checked against besides robot, period and sensors.

:func:`calibration_context` gives the parts of a scenario a calibration's
thresholds depend on, as plain values a :class:`~fdi.detect.calibration_set.CalibrationSet`
records (its ``context`` table) and compares entry by entry when it is used
(:meth:`~fdi.detect.calibration_set.CalibrationSet.check`).
"""

from __future__ import annotations

import hashlib
import json
import os
from pathlib import Path
from typing import Any

from fdi._config import drop_none, to_dict
from fdi._toml import tomllib
from fdi.detect.factory import detector_config_to_dict
from fdi.monitor.wiring import detector_slots
from fdi.scenario import Scenario

__all__ = ["calibration_context"]


def calibration_context(scenario: Scenario, nv: int) -> dict[str, Any]:
    """What else a calibration's thresholds depend on, as a set records and checks it.

    ``plant``: the simulated arm's table as the scenario gives it (a mismatch drawn
    from the scenario's seed resolved to the arm it draws, where the scenario can
    pin it); ``diagnosis``: the model the observers run on (a model file by its
    content hash), the observers and their settings, the false-alarm target, and
    each detector's settings other than those a calibration fits. Whatever fields
    these tables have are compared, so that a new one is covered as it is added.
    """
    pin = getattr(scenario, "pin_arm", None)
    arm = pin() if callable(pin) else scenario
    spec = scenario.diagnosis
    detectors = {}
    for slot in detector_slots(spec, nv):
        table = detector_config_to_dict(slot.config)
        detectors[slot.name] = {k: v for k, v in table.items() if k not in _FITTED}
    diagnosis: dict[str, Any] = {
        "observers": list(spec.observers),
        "momentum_gain": spec.momentum_gain,
        "kalman": to_dict(spec.kalman),
        "false_alarms_per_hour": spec.calibration_rate,  # what the thresholds are fitted for
        "detectors": detectors,
    }
    for name in ("adaptation", "normalisation"):  # recorded when set: they move the residual
        section = getattr(spec, name, None)
        if section is not None and section != type(section)():
            diagnosis[name] = to_dict(section)
    model = getattr(spec, "model", None)
    if model is not None:
        diagnosis["model"] = _model_value(model)
    return {"plant": _plain(to_dict(arm.plant)), "diagnosis": _plain(diagnosis)}


#: Keys of a model file that name runs (not compared).
_RUN_NAMES = frozenset({"runs", "holdout_runs"})

#: BatchDetector settings a calibration sets (not compared).
_FITTED = frozenset({"threshold", "false_alarm_probability"})


def _model_value(model: Any) -> Any:
    """``diagnosis.model`` as compared: a model file by its content, anything else as it is.

    The content is the model's TOML tables without the names of the runs it was
    fitted and checked on (``runs`` and ``holdout_runs``: they follow the scenario's
    name, which the thresholds do not depend on); a file that is no TOML counts by
    its bytes.
    """
    if isinstance(model, str | os.PathLike) and Path(model).is_file():
        data = Path(model).read_bytes()
        try:
            table = tomllib.loads(data.decode("utf-8"))
        except (UnicodeDecodeError, tomllib.TOMLDecodeError):
            return "sha256:" + hashlib.sha256(data).hexdigest()
        text = json.dumps(_without_run_names(table), sort_keys=True, default=str)
        return "sha256:" + hashlib.sha256(text.encode()).hexdigest()
    return to_dict(model)


def _without_run_names(value: Any) -> Any:
    """A TOML table without its names of runs, at any depth."""
    if isinstance(value, dict):
        return {k: _without_run_names(v) for k, v in value.items() if k not in _RUN_NAMES}
    if isinstance(value, list):
        return [_without_run_names(v) for v in value]
    return value


def _plain(value: Any) -> Any:
    """Plain TOML values: tables without ``None`` entries (a saved file leaves them out)."""
    return drop_none(json.loads(json.dumps(value, default=str)))
