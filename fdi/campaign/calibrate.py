"""Calibrate a campaign's detectors once, in the parent, before any faulty run.

The thresholds are fitted on the campaign's fault-free calibration runs
(:func:`fdi.monitor.calibrate_scenario`), saved as ``DIR/calibration.toml`` (one
file per controller kind when there are several), and every run's
``diagnosis.calibration`` points at the file, so that workers never recalibrate.
"""

from __future__ import annotations

import dataclasses
from pathlib import Path

from fdi.campaign.plan import CampaignPlan

__all__ = ["calibrated"]


def _diagnosed(plan: CampaignPlan) -> bool:
    d = getattr(plan.base, "diagnosis", None)
    if d is None:
        return False
    if d.enabled is None:
        return plan.base.sensors.velocity_noise_std > 0
    return bool(d.enabled)


def calibrated(plan: CampaignPlan, root: Path) -> CampaignPlan:
    """Calibrate the detectors once per controller on fault-free runs; point every run at it.

    Without a diagnosis, with ``calibration.runs = 0``, or with a calibration the
    base scenario names already, the plan is returned as it is. A calibration
    saved by an earlier invocation into the folder is reused.
    """
    spec = plan.spec
    if spec.calibration.runs == 0 or not _diagnosed(plan) or plan.base.diagnosis.calibration:
        return plan
    try:
        from fdi.monitor import calibrate_scenario
    except ImportError:
        return plan
    kinds = sorted({r.scenario.controller.kind.value for r in plan.runs})
    files: dict[str, Path] = {}
    for kind in kinds:
        name = "calibration.toml" if len(kinds) == 1 else f"calibration-{kind}.toml"
        path = root / name
        if not path.is_file():
            base = plan.base.replace(
                name=f"{spec.name}-calibration",
                controller=dataclasses.replace(
                    plan.base.controller, kind=type(plan.base.controller.kind)(kind)
                ),
            )
            calibrate_scenario(base, runs=spec.calibration.runs).save(path)
        files[kind] = path.resolve()
    runs = []
    for r in plan.runs:
        d = dataclasses.replace(
            r.scenario.diagnosis, calibration=str(files[r.scenario.controller.kind.value])
        )
        runs.append(dataclasses.replace(r, scenario=r.scenario.replace(diagnosis=d)))
    return dataclasses.replace(plan, runs=tuple(runs))
