"""Per-channel threshold sanity (fdi.monitor.threshold_sanity) on real calibrations."""

from __future__ import annotations

import numpy as np
import pytest

from fdi.detect.cusum import Cusum
from fdi.detect.fitting import calibrate
from fdi.errors import ConfigError, FdiError, ThresholdOutlierError
from fdi.monitor.threshold_sanity import check_thresholds, threshold_outliers

JOINTS = ("j1", "j2", "j3", "j4", "j5", "j6")


def _cusum(series: np.ndarray):
    """A CUSUM calibrated on ``series`` (n, 6), channels named after JOINTS."""
    return calibrate(series, Cusum(shift=4.0), dt=1e-3, joint_names=JOINTS)


def _series(bump: float, seed: int = 0) -> np.ndarray:
    """20 s of white unit noise on six channels, the sixth with two bumps of ``bump`` σ.

    The bumps (Gaussian, 0.15 s half-width, at 5 and 15 s) stand for a model error that one
    motion makes on one joint against a small noise scale (the UR5's elbow at a slow
    velocity reversal, the Stribeck friction the model lacks): its CUSUM climbs far above
    the reference k = 2 σ while the robust noise scale stays the white noise's.
    """
    rng = np.random.default_rng(seed)
    x = rng.standard_normal((20_000, 6))
    t = np.arange(20_000) * 1e-3
    x[:, 5] += bump * np.exp(-((((t % 10.0) - 5.0) / 0.15) ** 2))
    return x


def test_a_bumped_channel_is_flagged_and_refused_with_its_name():
    cal = _cusum(_series(3.0))
    h = np.asarray(cal.detector.threshold, dtype=float)
    ratio = h[5] / np.median(h)
    assert ratio > 10.0  # the precondition: a ≥ 10x outlier from a real calibration
    found = threshold_outliers({"cusum": cal})
    assert [(o.detector, o.channel) for o in found] == [("cusum", "j6")]
    assert found[0].ratio == pytest.approx(ratio)
    assert found[0].median == pytest.approx(float(np.median(h)))
    with pytest.raises(ThresholdOutlierError) as err:
        check_thresholds({"cusum": cal}, source="ur5-nominal")
    msg = str(err.value)
    assert msg.startswith("ur5-nominal: cusum threshold on j6 is ")
    assert f"{ratio:.1f}x the median" in msg and "at most 10x is accepted" in msg
    assert isinstance(err.value, FdiError) and isinstance(err.value, ValueError)
    assert err.value.outliers == found


def test_white_channels_pass_and_the_factor_decides():
    white = _cusum(_series(0.0))
    assert threshold_outliers({"cusum": white}) == ()
    check_thresholds({"cusum": white})  # does not raise
    cal = _cusum(_series(3.0))
    h = np.asarray(cal.detector.threshold, dtype=float)
    ratio = h[5] / np.median(h)
    assert [o.channel for o in threshold_outliers({"cusum": cal}, factor=0.99 * ratio)] == ["j6"]
    assert threshold_outliers({"cusum": cal}, factor=1.01 * ratio) == ()


def test_outputs_are_compared_within_themselves():
    # a consistency output whose thresholds are all 10x the residual's is not an outlier
    res = _cusum(_series(0.0))
    names = JOINTS + tuple(f"{j}/consistency" for j in JOINTS)
    both = calibrate(
        np.hstack([_series(0.0, 1), 10.0 * _series(0.0, 2)]),
        Cusum(shift=4.0),
        dt=1e-3,
        joint_names=names,
    )
    assert threshold_outliers({"cusum": res, "cusum2": both}) == ()


@pytest.mark.parametrize("factor", [1.0, 0.5, float("nan"), float("inf"), True])
def test_a_factor_not_above_one_is_refused(factor):
    cal = _cusum(_series(0.0))
    with pytest.raises(ConfigError, match="factor: must be a finite ratio > 1"):
        threshold_outliers({"cusum": cal}, factor=factor)


def _ur5(tmp_path, monkeypatch, **diag):
    """The UR5 on its URDF, plain residual, calibrated on 2 fault-free copies of 2 s."""
    import dataclasses

    import fdi

    monkeypatch.setenv("FDI_CACHE_DIR", str(tmp_path / "cache"))
    s = fdi.Scenario.load("ur5-nominal").ideal().replace(duration=2.0)
    plain = s.diagnosis.plain()
    return s.replace(
        diagnosis=dataclasses.replace(plain, model="nominal", calibration_runs=2, **diag)
    )


@pytest.mark.slow
def test_the_fit_warns_about_an_outlier_channel_and_refuses_it_when_asked(tmp_path, monkeypatch):
    import dataclasses
    import warnings

    import fdi
    from fdi import _toml
    from fdi.sim.fit import calibrate_scenario

    base = _ur5(tmp_path, monkeypatch)
    table = _toml.loads(calibrate_scenario(base).save(tmp_path / "fit.toml").read_text())
    cusum = table["detectors"]["cusum"]
    names = cusum["joint_names"]
    levels = [float(x) for x in cusum["detector"]["threshold"]]
    elbow = names.index("elbow_joint")
    levels[elbow] *= 50.0  # the constructed outlier: the elbow's level 50 x its fitted one
    cusum["detector"]["threshold"] = levels
    path = tmp_path / "cal.toml"
    path.write_text(_toml.dumps(table))
    median = float(np.median(levels[:6]))  # the residual's six channels, elbow included
    ratio = levels[elbow] / median
    assert ratio > 10.0
    expected = (
        f"{base.name}: cusum threshold on elbow_joint is {levels[elbow]:.4g}, {ratio:.1f}x the "
        f"median {median:.4g} of its output's channels (at most 10x is accepted): its "
        "fault-free statistic was unlike the other joints' (a calibration motion that moves "
        "the joint where the task does not, one excursion dominating the tail fit, or a noise "
        "scale near zero); calibrate on motions that cover the task's joint ranges"
    )

    def on_file(check: str) -> fdi.Scenario:
        diag = dataclasses.replace(base.diagnosis, calibration=str(path), threshold_check=check)
        return base.replace(diagnosis=diag)

    with pytest.warns(RuntimeWarning) as seen:
        fitted = fdi.fit(on_file("warn"), cache=False)
    assert [str(w.message) for w in seen] == [
        expected + ' (diagnosis.threshold_check = "refuse" refuses it)'
    ]
    assert fitted.calibration is not None  # a warning only: the fit is returned
    with pytest.raises(ThresholdOutlierError) as err:
        fdi.fit(on_file("refuse"), cache=False)
    assert str(err.value) == expected
    assert [o.channel for o in err.value.outliers] == ["elbow_joint"]
    with warnings.catch_warnings():
        warnings.simplefilter("error", RuntimeWarning)
        fdi.fit(on_file("off"), cache=False)


@pytest.mark.slow
def test_a_normal_fit_passes_the_check_even_refusing(tmp_path, monkeypatch):
    import warnings

    import fdi

    with warnings.catch_warnings():
        warnings.simplefilter("error", RuntimeWarning)
        fitted = fdi.fit(_ur5(tmp_path, monkeypatch, threshold_check="refuse"), cache=False)
    assert fitted.calibration is not None
    levels = np.asarray(fitted.calibration.detectors["cusum"].detector.threshold, dtype=float)
    assert levels.shape == (12,) and levels.max() / levels.min() > 1.5  # fitted per channel
    assert threshold_outliers(fitted.calibration) == ()


def test_an_unknown_threshold_check_is_refused():
    from fdi.monitor.spec import DiagnosisSpec

    with pytest.raises(ConfigError, match=r"threshold_check.*'loud'.*valid: warn, refuse, off"):
        DiagnosisSpec(threshold_check="loud")
