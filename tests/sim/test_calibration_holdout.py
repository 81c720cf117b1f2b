"""A scenario's calibration checked on held-out fault-free runs of the same arm."""

from __future__ import annotations

import dataclasses

import pytest

import fdi
from fdi.detect import CalibrationMethod
from fdi.errors import ConfigError
from fdi.sim.fit import calibrate_scenario, holdout_rates


def test_holdout_runs_are_new_seeds_and_count_every_detector() -> None:
    s = fdi.Scenario.load("arm2dof-nominal").ideal().replace(duration=1.0)
    s = s.replace(diagnosis=s.diagnosis.plain())  # 1 s runs: the 50 ms warm-up, no settle
    cal = calibrate_scenario(s, runs=1, cache=False)
    rates = holdout_rates(s, cal, 2)
    assert set(rates) == set(cal.detectors)
    for r in rates.values():
        assert r.hours == pytest.approx(2 * (1.0 - 0.05) / 3600)  # after the 50 ms warm-up
        assert r.alarms >= 0 and r.interval[0] <= r.rate <= r.interval[1]
    with pytest.raises(ConfigError, match="holdout_runs"):
        holdout_rates(s, cal, 0)


@pytest.mark.slow  # 160 + 120 fault-free runs of 10 s: a few minutes
def test_arm_calibrated_to_100_per_hour_holds_on_held_out_runs() -> None:
    # 0.44 h of fit data hold 11 alarms per channel at 25/h (100/h over 4 channels): every
    # threshold comes from the data. 120 held-out runs (0.33 h) expect 33 alarms each.
    base = fdi.Scenario.load("arm2dof-nominal").ideal()
    # on the task's copies: the shipped base calibrates on 4 training motions x 5 runs
    spec = dataclasses.replace(
        base.diagnosis,
        false_alarms_per_hour=100.0,
        calibration_runs=160,
        holdout_runs=120,
        calibration_motions="task",
    )
    s = base.replace(diagnosis=spec)
    cal = calibrate_scenario(s, cache=False)
    rates = holdout_rates(s, cal)
    for name, c in cal.detectors.items():
        assert c.method is CalibrationMethod.EMPIRICAL, name
        r = rates[name]
        lo, hi = r.interval
        assert 50.0 <= r.rate <= 200.0, (name, r.alarms, r.hours)
        assert hi / lo < 2.5  # enough held-out time to tell a factor of 2


def test_an_identified_model_without_a_cache_lives_until_the_set_is_fitted(
    tmp_path, monkeypatch
) -> None:
    # Without a cache the identified model's file is a temporary one: it must outlive the
    # Kalman fit and the calibration that read it, and no fit goes to the disk cache (the
    # URDF's passed check and planned references are kept there whatever the flag).
    monkeypatch.setenv("FDI_CACHE_DIR", str(tmp_path / "cache"))
    base = fdi.Scenario.load("arm2dof-nominal").replace(duration=1.0)
    # 1 s runs: the plain residual (the shipped adaptation's detectors watch from 1 s on)
    plain = base.diagnosis.plain()
    s = base.replace(diagnosis=dataclasses.replace(plain, identification_runs=1))
    assert s.diagnosis.model == "identified"
    cal = calibrate_scenario(s, runs=3, cache=False)  # 2.85 s after the warm-ups
    rates = holdout_rates(s, cal, 1, cache=False)
    assert set(rates) == set(cal.detectors)
    assert not (tmp_path / "cache" / "fits").exists()
