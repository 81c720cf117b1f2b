"""Threshold calibration: false-alarm rates against the target, method choice,
calibration files and their errors."""

from __future__ import annotations

import dataclasses
import json
import math
from pathlib import Path

import numpy as np
import pytest
import tomllib

from fdi.detect import (
    ArlMethod,
    Calibration,
    CalibrationMethod,
    CalibrationTarget,
    Chi2,
    Cusum,
    DetectorConfig,
    Glr,
    NoiseModel,
    Threshold,
    alarm_onsets,
    calibrate,
    cusum_arl,
)
from fdi.errors import ConfigError
from fdi.robot import Robot
from fdi.scenario import SensorSpec

DT = 1e-3
N60 = 60_000  # 60 s at 1 kHz
STD = np.array([0.3, 2.0])  # N·m, per joint
OFFSET = np.array([0.1, -0.5])


def residual(seed: int, shape: tuple[int, ...] = (N60, 2)) -> np.ndarray:
    """Fault-free Gaussian torque residual at 1 kHz, different noise per joint."""
    return OFFSET + STD * np.random.default_rng(seed).standard_normal(shape)


def nis(seed: int, shape: tuple[int, ...] = (N60, 2)) -> np.ndarray:
    """Fault-free per-joint NIS of a consistent filter (χ²(1))."""
    return np.random.default_rng(seed).standard_normal(shape) ** 2


def data_for(config: DetectorConfig, seed: int, shape: tuple[int, ...] = (N60, 2)) -> np.ndarray:
    return nis(seed, shape) if isinstance(config, Chi2) else residual(seed, shape)


def onsets(cal: Calibration, x: np.ndarray) -> int:
    trace = cal.make_detector().run(x)
    return int(np.count_nonzero(alarm_onsets(trace.alarms, trace.t)))


CONFIGS = [
    Threshold(),
    Threshold(debounce=3, hold=10),
    Cusum(shift=1.0),
    Glr(window=50),
    Chi2(dof=1),
    Chi2(dof=1, window=10),
]


@pytest.mark.parametrize("method", [CalibrationMethod.AUTO, CalibrationMethod.EMPIRICAL])
@pytest.mark.parametrize("config", CONFIGS, ids=repr)
def test_no_false_alarm_on_a_fresh_fault_free_60s_series(
    config: DetectorConfig, method: CalibrationMethod
) -> None:
    cal = calibrate(
        data_for(config, 0), config, dt=DT, target=CalibrationTarget(1.0, method=method)
    )
    # 60 s hold 0.017 alarms at 1/h: the data alone cannot set it, a tail fit extrapolates
    expected = CalibrationMethod.TAIL
    if method is CalibrationMethod.AUTO and not isinstance(config, Glr):
        expected = CalibrationMethod.THEORY  # white Gaussian data: the theory holds
    assert cal.method is expected
    assert cal.false_alarms_per_hour <= 1.0 + 1e-9
    assert cal.data.alarms == 0  # none on its own data either
    assert onsets(cal, data_for(config, 1)) == 0
    # The noise fit recovers each joint's offset and std (robust estimate, 60 000 samples).
    if not isinstance(config, Chi2):
        np.testing.assert_allclose(cal.noise.scale, STD, rtol=0.02)
        assert (np.abs(np.array(cal.noise.offset) - OFFSET) < 0.02 * STD).all()
    else:
        np.testing.assert_allclose(cal.noise.scale, 1.0, rtol=0.03)


def test_theory_thresholds_by_hand() -> None:
    # 1 alarm per hour on 2 joints at 1 kHz: c = 0.5 / 3.6e6 alarms per sample and joint.
    c = 0.5 / 3.6e6
    x = residual(0)
    thr = calibrate(x, Threshold(), target=CalibrationTarget(1.0)).detector
    assert isinstance(thr, Threshold)
    # p (1 - p) = c, h = Q⁻¹(p / 2): h = 5.2667
    assert thr.threshold == pytest.approx(5.2667, abs=1e-4)
    cus = calibrate(x, Cusum(shift=1.0), target=CalibrationTarget(1.0)).detector
    assert isinstance(cus, Cusum)
    assert cusum_arl(0.5, cus.threshold) == pytest.approx(1 / c, rel=1e-6)
    assert cus.threshold == pytest.approx(14.631, abs=1e-3)
    # Siegmund's approximation is 0.8 % off in ARL there: 0.008 in h.
    target = CalibrationTarget(1.0, arl_method=ArlMethod.SIEGMUND)
    sieg = calibrate(x, Cusum(shift=1.0), target=target).detector
    assert isinstance(sieg, Cusum)
    assert sieg.threshold == pytest.approx(cus.threshold, abs=0.02)
    chi = calibrate(nis(0), Chi2(), target=CalibrationTarget(1.0)).detector
    assert isinstance(chi, Chi2)
    assert chi.false_alarm_probability == pytest.approx(c) and chi.threshold is None


@pytest.mark.parametrize(
    "config",
    [Threshold(), Threshold(debounce=2), Cusum(), Chi2()],
    ids=repr,
)
def test_theory_calibration_gives_the_target_rate(config: DetectorConfig) -> None:
    # At 720 alarms per hour, 10 fresh runs of 60 s expect 120 alarms.
    target = CalibrationTarget(720.0, method=CalibrationMethod.THEORY)
    cal = calibrate(data_for(config, 0), config, target=target)
    count = onsets(cal, data_for(config, 2, (N60, 10, 2)))
    expected = 720.0 * 600 / 3600
    assert abs(count - expected) <= 4 * math.sqrt(expected)


@pytest.mark.parametrize("config", [Threshold(), Cusum(), Glr()], ids=repr)
def test_empirical_calibration_rate(config: DetectorConfig) -> None:
    expected = 720.0 * 600 / 3600
    x = data_for(config, 10, (N60, 10, 2))  # a batch of ten fault-free runs
    fresh = data_for(config, 2, (N60, 10, 2))
    target = CalibrationTarget(720.0, CalibrationMethod.EMPIRICAL)
    plain = calibrate(x, config, target=target)
    # 600 s hold 60 alarms per channel at 360/h: the thresholds come from the data alone
    assert plain.method is CalibrationMethod.EMPIRICAL and plain.data.n_runs == 10
    assert plain.data.extrapolation == (0.0, 0.0)
    assert plain.data.excursions is not None and plain.data.excursions > 1000
    assert plain.false_alarms_per_hour == pytest.approx(720.0)
    assert plain.data.alarms == pytest.approx(120, abs=6)  # K peaks above each threshold
    count = onsets(plain, fresh)
    assert 0.6 * expected <= count <= 1.4 * expected
    # An explicit margin, and only when asked for
    safe = calibrate(x, config, target=dataclasses.replace(target, safety_factor=1.5))
    np.testing.assert_allclose(
        np.array(safe.detector.threshold), 1.5 * np.array(plain.detector.threshold)
    )
    assert onsets(safe, fresh) < 0.1 * count


def coloured(seed: int, n: int = N60, rho: float = 0.95) -> np.ndarray:
    """A first-order low-pass of white noise (like a momentum-observer residual)."""
    from scipy.signal import lfilter

    w = np.random.default_rng(seed).standard_normal((n + 2000, 2))
    return lfilter([1.0], [1.0, -rho], w, axis=0)[2000:] * STD


def test_auto_uses_the_empirical_tail_on_coloured_residuals() -> None:
    auto = calibrate(coloured(0), Cusum(), target=CalibrationTarget(1.0))
    assert auto.method is CalibrationMethod.TAIL
    assert auto.data.extrapolation is not None and min(auto.data.extrapolation) > 2
    assert auto.data.hours_needed == pytest.approx(10 * 2 / 1.0)
    assert min(auto.data.autocorrelation) > 0.9
    assert onsets(auto, coloured(1)) == 0
    # The white-noise theory would alarm all the time on the same residual.
    forced = calibrate(
        coloured(0), Cusum(), target=CalibrationTarget(1.0, CalibrationMethod.THEORY)
    )
    assert onsets(forced, coloured(1)) > 50


def test_auto_falls_back_when_the_data_contradict_the_theory() -> None:
    # White but heavy-tailed (Student t, 3 degrees of freedom): the Gaussian tail is wrong.
    heavy = np.random.default_rng(4).standard_t(3, size=(N60, 2))
    theory = calibrate(heavy, Threshold(), target=CalibrationTarget(1.0, CalibrationMethod.THEORY))
    assert theory.data.alarms > 5
    auto = calibrate(heavy, Threshold(), target=CalibrationTarget(1.0))
    assert auto.method is CalibrationMethod.TAIL
    fresh = np.random.default_rng(5).standard_t(3, size=(N60, 2))
    assert onsets(auto, fresh) < onsets(theory, fresh) / 5


@pytest.mark.parametrize("suffix", [".toml", ".json"])
def test_calibration_file_round_trip(tmp_path: Path, suffix: str) -> None:
    robot = Robot.load("arm2dof")
    sensors = SensorSpec(position_noise_std=1e-4, velocity_noise_std=2e-3)
    cal = calibrate(
        residual(0),
        Cusum(shift=1.5),
        target=CalibrationTarget(0.5),
        robot=robot.name,
        joint_names=robot.joint_names,
        sensors=sensors,
        source="arm2dof-nominal seeds 0-9, momentum residual",
    )
    path = cal.save(tmp_path / f"cusum{suffix}")
    loaded = Calibration.load(path, robot="arm2dof", nv=robot.nv, dt=DT)
    assert loaded == cal
    assert loaded.sensors == sensors and loaded.joint_names == robot.joint_names
    x = residual(3)
    np.testing.assert_array_equal(
        loaded.make_detector().run(x).statistic, cal.make_detector().run(x).statistic
    )
    text = path.read_text()
    table = tomllib.loads(text) if suffix == ".toml" else json.loads(text)
    assert table["robot"] == "arm2dof" and table["nv"] == 2
    assert table["detector"]["kind"] == "cusum" and "drift" not in table["detector"]
    assert table["data"]["source"].startswith("arm2dof-nominal")


def test_loading_a_calibration_for_another_robot_names_both(tmp_path: Path) -> None:
    cal = calibrate(residual(0), Cusum(), robot="arm2dof")
    path = cal.save(tmp_path / "cal.toml")
    msg = (
        "calibration made for robot 'arm2dof' with 2 joints cannot be used for robot 'ur5' "
        "with 6 joints"
    )
    with pytest.raises(ConfigError, match=msg) as info:
        Calibration.load(path, robot="ur5", nv=6)
    assert str(path) in str(info.value)
    with pytest.raises(
        ConfigError, match="with 2 joints cannot be used for robot 'arm2dof' with 3"
    ):
        Calibration.load(path, nv=3)
    with pytest.raises(ConfigError, match=r"made at dt = 0.001 s cannot be used at dt = 0.002 s"):
        Calibration.load(path, dt=2e-3)


def test_bad_calibration_files(tmp_path: Path) -> None:
    table = calibrate(residual(0), Glr(), robot="arm2dof").to_dict()
    bad = dict(table, detector=dict(table["detector"], threshold=-1.0))
    path = tmp_path / "bad.json"
    path.write_text(json.dumps(bad))
    with pytest.raises(ConfigError) as info:
        Calibration.load(path)
    assert info.value.key == "detector.threshold" and info.value.source == str(path)
    path.write_text(json.dumps(dict(table, format="something else")))
    with pytest.raises(ConfigError, match="not a detector calibration") as info:
        Calibration.load(path)
    assert info.value.key == "format"
    path.write_text(json.dumps(dict(table, noise={"offset": [0.0], "scale": [1.0, 1.0]})))
    with pytest.raises(ConfigError) as info:
        Calibration.load(path)
    assert info.value.key == "noise.offset"
    with pytest.raises(ConfigError, match="file not found"):
        Calibration.load(tmp_path / "missing.toml")
    with pytest.raises(ValueError, match=r"must end in .toml or .json"):
        Calibration.from_dict(table).save(tmp_path / "cal.yaml")


@pytest.mark.parametrize(
    ("kwargs", "key"),
    [
        ({"false_alarms_per_hour": 0.0}, "false_alarms_per_hour"),
        ({"false_alarms_per_hour": -1.0}, "false_alarms_per_hour"),
        ({"safety_factor": 0.9}, "safety_factor"),
        ({"max_autocorrelation": 1.0}, "max_autocorrelation"),
        ({"tail_quantile": 1.0}, "tail_quantile"),
    ],
)
def test_bad_targets_name_the_key(kwargs: dict, key: str) -> None:
    with pytest.raises(ConfigError) as info:
        CalibrationTarget(**kwargs)
    assert info.value.key == key


def test_glr_has_no_theory_and_short_series_are_refused() -> None:
    with pytest.raises(ConfigError, match="GLR has no closed-form") as info:
        calibrate(residual(0), Glr(), target=CalibrationTarget(1.0, CalibrationMethod.THEORY))
    assert info.value.key == "method"
    with pytest.raises(ValueError, match="give a longer fault-free series"):
        calibrate(
            residual(0, (300, 2)),
            Glr(),
            target=CalibrationTarget(1.0, CalibrationMethod.EMPIRICAL),
        )
    with pytest.raises(ValueError, match="no spread"):
        calibrate(np.zeros((1000, 2)), Cusum())


def test_robust_noise_fit_ignores_outliers_and_dropouts() -> None:
    x = residual(6)
    rng = np.random.default_rng(7)
    spikes = rng.random(x.shape) < 0.01
    x[spikes] += 50.0  # 1 % of samples hit by spikes
    x[rng.random(x.shape) < 0.02] = np.nan  # 2 % dropouts
    robust = NoiseModel.fit(x)
    np.testing.assert_allclose(robust.scale, STD, rtol=0.05)
    plain = NoiseModel.fit(x, robust=False)
    assert (np.array(plain.scale) > 2 * STD).all()


def test_too_little_data_for_the_empirical_fit_is_a_config_error_naming_the_detector():
    # 0.5 s of a GLR's input: no tail to fit, no theory to fall back on
    x = np.random.default_rng(3).normal(size=(500, 1, 2))
    with pytest.raises(ConfigError, match=r"glr: cannot be calibrated on 0.5 s of fault-free data"):
        calibrate(x, Glr(), target=CalibrationTarget(1.0))
