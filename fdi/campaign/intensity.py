"""A campaign's Kalman-intensity policy: fit it once per controller, in the parent.

With ``diagnosis.kalman.disturbance_intensity = "calibrated"`` in the base
scenario, the intensity is fitted on fault-free copies
(:class:`fdi.sim.calibration_kalman.IntensityFitter`, ``diagnosis.calibration_runs``
runs) once per distinct fit (:func:`fingerprint
<fdi.sim.calibration_kalman.fingerprint>`: the arm, controller, sensors, model and
Kalman settings; one per controller kind of a campaign), after the model
(:mod:`fdi.campaign.identify`) and before the detectors (:mod:`fdi.campaign.calibrate`),
as :func:`fdi.simulate` does. Every run's ``disturbance_intensity`` becomes the
fitted number, so that the calibration and the workers use it and never fit it
(a cluster's workers have caches of their own). The base scenario keeps
``"calibrated"``: the calibration of a controller
takes the number of that controller's runs. A plan with a fitting scenario
(:attr:`~fdi.campaign.plan.CampaignPlan.fit`) fits on it, with each run's
controller, and hands the number to every run whatever its motion.
"""

from __future__ import annotations

import dataclasses

from fdi.campaign.plan import CampaignPlan
from fdi.observers.kalman import CALIBRATED, KalmanSpec
from fdi.scenario import Scenario
from fdi.sim.calibration_kalman import IntensityFitter
from fdi.sim.prepare import RobotCache, diagnosis_enabled

__all__ = ["intensity_fitted"]


def _shared(scenario: Scenario) -> Scenario:
    """What a fit may depend on: the scenario without its name, seed and faults."""
    return scenario.replace(name="", seed=0, faults=())


def intensity_fitted(plan: CampaignPlan) -> CampaignPlan:
    """Fit the Kalman intensity once per distinct fit; give every run the number.

    Without a diagnosis, or unless the base scenario asks for ``"calibrated"``, the
    plan is returned as it is. Call it once the model is resolved
    (:func:`fdi.campaign.identify.identified`): the fit runs on it.

    Args:
        plan: The campaign's plan.

    Raises:
        ConfigError: If a fit fails (every copy diverged, or the filter is not
            consistent at any intensity searched).
    """
    spec = plan.base.diagnosis
    if not diagnosis_enabled(plan.base) or spec.kalman.disturbance_intensity != CALIBRATED:
        return plan
    fitter = IntensityFitter(RobotCache())
    # the runs differ in name, seed and faults, none of which the fit reads: one lookup
    # (a hash of the scenario and the model file) per distinct rest
    fitted: dict[Scenario, KalmanSpec] = {}
    runs = []
    for r in plan.runs:
        on = r.scenario if plan.fit is None else plan.fit.replace(controller=r.scenario.controller)
        key = _shared(on)
        if key not in fitted:
            fitted[key] = fitter(on).diagnosis.kalman
        diagnosis = dataclasses.replace(r.scenario.diagnosis, kalman=fitted[key])
        runs.append(dataclasses.replace(r, scenario=r.scenario.replace(diagnosis=diagnosis)))
    return dataclasses.replace(plan, runs=tuple(runs))
