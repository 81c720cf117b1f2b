"""A campaign's identification policy: identify each physical arm once, in the parent.

With ``diagnosis.model = "identified"`` in the base scenario, the model is fitted
on fault-free runs of the base scenario's arm (:class:`fdi.sim.identification.Identifier`,
``diagnosis.identification_runs`` excitation runs, checked on held-out motions) once per
physical arm (robot and plant) among the runs, saved as ``DIR/model.toml``
(``DIR/model-<i>.toml`` when there are several arms), and every run's
``diagnosis.model`` (and the base's) points at its file, so that the Kalman
intensity fit and the calibration (:mod:`fdi.campaign.intensity` and
:mod:`fdi.campaign.calibrate`, next) and the workers use it and never identify.
A plan with a fitting scenario (:attr:`~fdi.campaign.plan.CampaignPlan.fit`)
identifies once, on that scenario's arm and motion, and every run, whatever its
own motion or arm, gets that model.
"""

from __future__ import annotations

import dataclasses
import json
from pathlib import Path

from fdi._config import to_dict
from fdi._output import write_bytes
from fdi.campaign.plan import CampaignPlan
from fdi.monitor.spec import MODEL_IDENTIFIED
from fdi.scenario import Scenario
from fdi.sim.identification import Identifier
from fdi.sim.prepare import RobotCache, diagnosis_enabled

__all__ = ["identified"]


def _arm(scenario: Scenario) -> str:
    """The physical arm of a run: its robot and plant."""
    return json.dumps([scenario.robot, to_dict(scenario.plant)], sort_keys=True, default=str)


def _with_model(scenario: Scenario, path: Path) -> Scenario:
    return scenario.replace(diagnosis=dataclasses.replace(scenario.diagnosis, model=str(path)))


def identified(plan: CampaignPlan, root: Path) -> CampaignPlan:
    """Identify each physical arm once on fault-free runs; point every run at its model file.

    Without a diagnosis, or unless the base scenario asks for ``"identified"``, the
    plan is returned as it is. A model saved by an earlier invocation into the
    folder is reused.

    Args:
        plan: The campaign's plan.
        root: The campaign's folder (its model files persist the fit).
    """
    if not diagnosis_enabled(plan.base) or plan.base.diagnosis.model != MODEL_IDENTIFIED:
        return plan
    identifier = Identifier(RobotCache())
    if plan.fit is not None:
        path = root / "model.toml"
        if not path.is_file():
            write_bytes(path, Path(identifier(plan.fit).diagnosis.model).read_bytes())
        model = path.resolve()
        return dataclasses.replace(
            plan,
            base=_with_model(plan.base, model),
            fit=_with_model(plan.fit, model),
            runs=tuple(
                dataclasses.replace(r, scenario=_with_model(r.scenario, model)) for r in plan.runs
            ),
        )
    arms: dict[str, Scenario] = {}  # arm -> a run (or the base) of it
    for s in (plan.base, *(r.scenario for r in plan.runs)):
        arms.setdefault(_arm(s), s)
    files: dict[str, Path] = {}
    for i, (arm, like) in enumerate(arms.items()):
        path = root / ("model.toml" if len(arms) == 1 else f"model-{i}.toml")
        if not path.is_file():
            base = plan.base.replace(
                name=f"{plan.spec.name}-identification", robot=like.robot, plant=like.plant
            )
            write_bytes(path, Path(identifier(base).diagnosis.model).read_bytes())
        files[arm] = path.resolve()
    runs = tuple(
        dataclasses.replace(r, scenario=_with_model(r.scenario, files[_arm(r.scenario)]))
        for r in plan.runs
    )
    return dataclasses.replace(plan, base=_with_model(plan.base, files[_arm(plan.base)]), runs=runs)
