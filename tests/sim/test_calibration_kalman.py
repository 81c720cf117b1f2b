"""The Kalman intensity fitted on fault-free runs: the true arm, the ideal arm, the fitter."""

from __future__ import annotations

import dataclasses
import math
from pathlib import Path

import numpy as np
import pytest

import fdi
from fdi._config import from_dict
from fdi.errors import ConfigError
from fdi.monitor.wiring import warmup_steps
from fdi.observers.kalman import CALIBRATED, DEFAULT_INTENSITY, KalmanObserver, KalmanSpec
from fdi.observers.sensor_model import SensorNoise
from fdi.robot import Robot
from fdi.sim.calibration_kalman import (
    consistent_mean,
    fault_free_samples,
    fit_intensity,
    gated_mean,
    replay_nis,
    resolve_intensity,
)
from fdi.sim.identification import identify_scenario
from fdi.sim.prepare import RobotCache, prepare

GATE = 13.815510557964274  # chi2(2) quantile 1 - 1e-3 = -2 ln(1e-3)


def _true_arm(folder: Path, duration: float = 2.0, runs: int = 2) -> fdi.Scenario:
    """``paper-feasible`` on its true arm, shortened, its model identified.

    Within the model's family (the observers read the command, no drive filter):
    the intensity the inertial and delay mismatch alone needs.
    """
    s = fdi.Scenario.load("paper-feasible").within_model_family().replace(duration=duration)
    s = s.replace(diagnosis=dataclasses.replace(s.diagnosis, calibration_runs=runs))
    path = identify_scenario(s).save(folder / "model.toml")
    return s.replace(diagnosis=dataclasses.replace(s.diagnosis, model=str(path)))


def _with(s: fdi.Scenario, q_d: float) -> fdi.Scenario:
    kalman = dataclasses.replace(s.diagnosis.kalman, disturbance_intensity=q_d)
    return s.replace(diagnosis=dataclasses.replace(s.diagnosis, kalman=kalman))


def test_the_consistent_gated_mean_is_that_of_chi2_below_the_gate() -> None:
    # chi2(2) is exponential with mean 2: E[X | X <= c] = 2 - c e^(-c/2) / (1 - e^(-c/2))
    c = GATE
    expected = 2.0 - c * math.exp(-c / 2) / (1.0 - math.exp(-c / 2))
    assert consistent_mean(2, c) == pytest.approx(expected, rel=1e-12)
    assert consistent_mean(2, c) == pytest.approx(1.9862, abs=1e-4)
    nis = np.array([1.0, 3.0, np.nan, 20.0, 13.0])
    assert gated_mean(nis, c) == pytest.approx(17.0 / 3.0)


def test_on_the_true_arm_the_fit_makes_the_held_out_nis_consistent(tmp_path: Path) -> None:
    robots = RobotCache()
    s = _true_arm(tmp_path)
    fitted = fit_intensity(s, robots)
    # 0.0125 (N m)^2/s on paper-feasible with its model identified on excitation runs
    # (about 0.1 with one fitted on the task): an order above the exact-model 1e-3
    assert 0.005 < fitted.intensity < 0.1, fitted
    assert fitted.gated_mean == pytest.approx(fitted.target, rel=0.01)
    # copies on seeds the fit never saw: consistent at the fitted intensity, not at 1e-3
    q, v, tau = fault_free_samples(s, robots, holdout=True)
    nominal = robots(s.robot)
    k0 = warmup_steps(s.diagnosis, s.dt)

    def nis_at(q_d: float) -> np.ndarray:
        (p,) = prepare([_with(s, q_d).replace(faults=(), disturbances=())], robots)
        return replay_nis(p, nominal, q, v, tau)[k0:]

    at_fit, at_default = nis_at(fitted.intensity), nis_at(DEFAULT_INTENSITY)
    assert gated_mean(at_fit, GATE) == pytest.approx(fitted.target, rel=0.05)
    # the model identified on excitation runs leaves little model error, so 1e-3 is only
    # somewhat inconsistent: measured gated mean 2.16 at 1e-3 against 2.01 at the fit
    # (target 1.986), 6.0 % against 5.0 % of steps above the gate (what stays there: the
    # reference step's response)
    assert gated_mean(at_default, GATE) > 1.04 * fitted.target
    assert np.mean(at_fit > GATE) < 0.9 * np.mean(at_default > GATE)


def test_on_the_ideal_arm_the_fit_keeps_the_default() -> None:
    s = fdi.Scenario.load("paper-feasible").ideal().replace(duration=1.0)
    s = s.replace(diagnosis=dataclasses.replace(s.diagnosis, calibration_runs=2))
    assert s.diagnosis.kalman.disturbance_intensity == CALIBRATED
    fit = fit_intensity(s, RobotCache())
    assert fit.intensity == DEFAULT_INTENSITY
    assert fit.gated_mean < fit.target  # consistent there already: every smaller q_d is too


def test_the_intensity_is_resolved_in_a_copy_and_numbers_are_left_alone() -> None:
    s = fdi.Scenario.load("paper-feasible").ideal().replace(duration=0.5)
    s = s.replace(diagnosis=dataclasses.replace(s.diagnosis, calibration_runs=1))
    resolved, fit = resolve_intensity(s, RobotCache())
    assert fit is not None and resolved.diagnosis.kalman.disturbance_intensity == fit.intensity
    assert fit.intensity == DEFAULT_INTENSITY
    assert s.diagnosis.kalman.disturbance_intensity == CALIBRATED  # the scenario is kept
    explicit = _with(s, 0.25)
    assert resolve_intensity(explicit, RobotCache()) == (explicit, None)
    with pytest.raises(ConfigError, match="identify first"):
        resolve_intensity(fdi.Scenario.load("paper-feasible"), RobotCache())


def test_calibrated_is_the_only_word_and_the_observer_needs_a_number(arm2dof: Robot) -> None:
    assert from_dict(KalmanSpec, {"disturbance_intensity": "calibrated"}) == KalmanSpec(
        disturbance_intensity=CALIBRATED
    )
    with pytest.raises(ConfigError, match="disturbance_intensity: must be a number > 0"):
        KalmanSpec(disturbance_intensity="fitted")
    with pytest.raises(ConfigError, match="fitted on fault-free runs before the observer runs"):
        KalmanObserver(
            arm2dof,
            1e-3,
            SensorNoise(velocity_std=1e-3),
            KalmanSpec(disturbance_intensity=CALIBRATED),
        )
