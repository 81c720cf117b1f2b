"""A campaign's calibration policy: fit the detectors once per controller, in the parent.

The thresholds are fitted on fault-free copies of the base scenario with the
controller and the Kalman settings of the runs they serve (the intensity
:mod:`fdi.campaign.intensity` fitted; :func:`fdi.sim.fit.calibrate_scenario`,
``diagnosis.calibration_runs`` runs, through the fit cache), saved as
``DIR/calibration.toml`` (one file per controller kind when there are several),
and every run's ``diagnosis.calibration`` points at the file, so that workers
never recalibrate. A plan with a fitting scenario
(:attr:`~fdi.campaign.plan.CampaignPlan.fit`) calibrates on copies of it instead;
its runs on another plant than the fit's (a family with drifted friction, say) use
the set deliberately, so their ``diagnosis.calibration_check`` is off (any other
difference from the set's scenario is still refused). A motion normalisation the
base leaves to the fit (:attr:`fdi.monitor.normalise.NormalisationSpec.to_fit`) is
fitted with the thresholds, and every run gets its coefficients as numbers (those
the set records in its context), so that workers never fit them.
"""

from __future__ import annotations

import dataclasses
from pathlib import Path

from fdi.campaign.plan import CampaignPlan
from fdi.detect.calibration_set import CalibrationSet
from fdi.monitor.normalise import NormalisationSpec
from fdi.sim.fit import calibrate_scenario
from fdi.sim.prepare import diagnosis_enabled

__all__ = ["calibrated"]


def calibrated(plan: CampaignPlan, root: Path, *, cache: bool = True) -> CampaignPlan:
    """Calibrate the detectors once per controller on fault-free runs; point every run at it.

    Without a diagnosis (:func:`fdi.sim.prepare.diagnosis_enabled`), or with a
    calibration the base scenario names already, the plan is returned as it is.
    A calibration saved by an earlier invocation into the folder is reused.

    Args:
        plan: The campaign's plan.
        root: The campaign's folder.
        cache: Use the fit cache (see :mod:`fdi.sim.fit`).
    """
    if not diagnosis_enabled(plan.base) or plan.base.diagnosis.calibration:
        return plan
    kinds = sorted({r.scenario.controller.kind.value for r in plan.runs})
    # the Kalman settings of a controller's runs: their fitted intensity (fdi.campaign.intensity)
    kalman = {r.scenario.controller.kind.value: r.scenario.diagnosis.kalman for r in plan.runs}
    files: dict[str, Path] = {}
    for kind in kinds:
        name = "calibration.toml" if len(kinds) == 1 else f"calibration-{kind}.toml"
        path = root / name
        if not path.is_file():
            on = plan.base if plan.fit is None else plan.fit
            base = on.replace(
                name=f"{plan.spec.name}-calibration",
                controller=dataclasses.replace(on.controller, kind=type(on.controller.kind)(kind)),
                diagnosis=dataclasses.replace(on.diagnosis, kalman=kalman[kind]),
            )
            calibrate_scenario(base, cache=cache).save(path)
        files[kind] = path.resolve()
    norms = {k: _recorded_normalisation(p) for k, p in files.items()}
    runs = []
    for r in plan.runs:
        kind = r.scenario.controller.kind.value
        d = dataclasses.replace(r.scenario.diagnosis, calibration=str(files[kind]))
        norm = norms[kind]
        if d.normalisation.to_fit and norm is not None:
            d = dataclasses.replace(d, normalisation=norm)
        if plan.fit is not None and r.scenario.plant != plan.fit.plant:
            d = dataclasses.replace(d, calibration_check=False)
        runs.append(dataclasses.replace(r, scenario=r.scenario.replace(diagnosis=d)))
    return dataclasses.replace(plan, runs=tuple(runs))


def _recorded_normalisation(path: Path) -> NormalisationSpec | None:
    """The motion normalisation a saved set was calibrated on (its context), or ``None``."""
    table = CalibrationSet.load(path).context.get("diagnosis", {}).get("normalisation")
    if not table or not (table.get("velocity") or table.get("acceleration")):
        return None
    return NormalisationSpec(**table)
