"""The shipped detectors through the detector protocol: fit, update, run, get_params.

The stated series: ``z = N(0, 1)`` of seed 7, 3000 samples of 3 runs on 2 channels,
shifted by +3 from sample 2000 on, with sample 1000 of run 0, channel 0 lost (NaN).
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest
from scipy import stats

import fdi
from fdi.detect import DETECTORS, detector_config_from_dict, detector_config_to_dict
from fdi.detect.arl import cusum_threshold_for_arl
from fdi.detect.chi2 import Chi2, Chi2Detector
from fdi.detect.cusum import Cusum, CusumDetector
from fdi.detect.glr import Glr, GlrDetector
from fdi.detect.threshold import Threshold, ThresholdDetector

N, B, C = 3000, 3, 2
DT = 1e-3


def _series() -> np.ndarray:
    z = np.random.default_rng(7).standard_normal((N, B, C))
    z[2000:] += 3.0
    z[1000, 0, 0] = np.nan
    return z


CASES = [
    Threshold(threshold=3.0, debounce=3, hold=5),
    Cusum(shift=2.0, threshold=6.0),
    Glr(window=25, threshold=10.0),
    Chi2(dof=1, window=10, threshold=25.0),
]


def _input(det: fdi.Detector) -> np.ndarray:
    z = _series()
    return z * z if isinstance(det, Chi2) else z  # the χ² test watches a NIS


def _cusum_reference(z: np.ndarray, k: float, h: float) -> np.ndarray:
    """S⁺ = max(0, S⁺ + z - k), S⁻ = max(0, S⁻ - z - k), s = max(S⁺, S⁻), both 0 after s > h."""
    s = np.empty(z.shape)
    for b in range(z.shape[1]):
        for j in range(z.shape[2]):
            sp = sm = 0.0
            for i, zk in enumerate(z[:, b, j].tolist()):
                if not math.isnan(zk):
                    sp = max(0.0, sp + (zk - k))
                    sm = max(0.0, sm - (zk + k))
                s[i, b, j] = max(sp, sm)
                if s[i, b, j] > h:
                    sp = sm = 0.0
    return s


def test_the_shipped_detectors_are_registered_by_their_classes_with_their_engines():
    engines = {Threshold: ThresholdDetector, Cusum: CusumDetector, Glr: GlrDetector}
    engines[Chi2] = Chi2Detector
    for cls, engine in engines.items():
        entry = DETECTORS.get(cls.kind())
        assert (entry.config, entry.detector) == (cls, engine)
        assert issubclass(cls, fdi.Detector) and cls.kind() in DETECTORS.shipped


def test_an_engine_built_without_parameters_runs_its_classes_defaults():
    engines = {Threshold: ThresholdDetector, Cusum: CusumDetector, Glr: GlrDetector}
    engines[Chi2] = Chi2Detector
    for cls, engine in engines.items():
        assert engine.config_type is cls
        assert engine().config == cls() == DETECTORS.get(cls.kind()).config()

    class Orphan(CusumDetector):
        config_type = None

    with pytest.raises(TypeError, match="Orphan needs its config: no class names it"):
        Orphan()


def test_cusum_run_equals_the_recursion_bit_for_bit_on_the_stated_series():
    det = Cusum(shift=2.0, threshold=6.0)
    z = _series()
    trace = det.run(z, dt=DT)
    expected = _cusum_reference(z, 1.0, 6.0)
    assert np.array_equal(trace.statistic, expected)
    assert np.array_equal(trace.alarms, expected > 6.0)
    assert trace.detector == "cusum" and trace.threshold.tolist() == [6.0, 6.0]
    assert not trace.alarms[:2000].any() or trace.alarms[:2000].sum() < trace.alarms[2000:].sum()


@pytest.mark.parametrize("det", CASES, ids=lambda d: d.kind())
def test_update_steps_equal_run_bit_for_bit_with_the_engines_alarms(det):
    x = _input(det)
    trace = det.run(x, dt=DT)
    stepped = det.clone()
    stat = np.empty(x.shape)
    alarms = np.empty(x.shape, dtype=bool)
    for k in range(N):
        stat[k] = stepped.update(x[k])
        alarms[k] = stepped.alarms
    assert np.array_equal(stat, trace.statistic, equal_nan=True)
    assert np.array_equal(alarms, trace.alarms)
    direct = type(det).engine(det, dt=DT).run(x)  # the batched engine the diagnosis runs
    assert np.array_equal(direct.statistic, trace.statistic, equal_nan=True)
    assert not trace.alarms[1000, 0, 0]  # a lost sample raises no alarm


def test_the_threshold_tests_hold_keeps_alarms_the_statistic_alone_does_not():
    det = Threshold(threshold=3.0, debounce=3, hold=5)
    trace = det.run(_series(), dt=DT)
    raw = trace.statistic > 3.0
    assert trace.alarms.sum() > raw.sum() and not (raw & ~trace.alarms).any()


def test_fit_on_white_data_gives_the_closed_form_thresholds():
    z = np.random.default_rng(3).standard_normal((4000, 2, 2))
    lam, nv = 1.0, 2
    c = lam / nv * DT / 3600.0  # alarms per sample and channel
    cusum = Cusum(shift=2.0)
    assert cusum.fit(z, DT, lam) is cusum
    assert cusum.threshold == cusum_threshold_for_arl(1.0 / c, 1.0)
    chi2 = Chi2(dof=1, window=1).fit(z * z, DT, lam)
    assert (chi2.false_alarm_probability, chi2.threshold) == (c, None)
    assert chi2.h == pytest.approx(float(stats.chi2.isf(c, 1)), rel=1e-12)
    single = Threshold(debounce=1).fit(z, DT, lam)
    p = 2.0 * stats.norm.sf(single.threshold)  # (1 - p) p = c
    assert (1.0 - p) * p == pytest.approx(c, rel=1e-9)


@pytest.mark.parametrize("det", CASES, ids=lambda d: d.kind())
def test_get_params_are_the_table_and_the_clone(det):
    params = det.get_params()
    assert type(det)(**params) == det == det.clone() and det.clone() is not det
    table = detector_config_to_dict(det)
    assert table["kind"] == det.kind() and detector_config_from_dict(table) == det
    with pytest.raises(fdi.errors.ConfigError, match=f"{det.kind()}.nosuch: unknown key"):
        detector_config_from_dict({**table, "nosuch": 1}, key=det.kind())


@pytest.mark.slow
def test_a_shipped_detector_object_runs_in_a_simulation_beside_the_scenarios_own():
    scenario = fdi.Scenario.load("arm2dof-nominal")
    diagnosis = dataclasses.replace(
        scenario.diagnosis, detectors=("threshold",), primary="threshold"
    )
    run = fdi.simulate(scenario.replace(diagnosis=diagnosis), detectors=[Cusum(shift=3.0)])
    assert run.statistic("cusum").shape == run.statistic("threshold").shape
    assert np.isfinite(run.threshold("cusum")).all()
