"""Scoring rules pinned by hand-worked numbers: each would survive a shape-only test.

AUROC orientation, the delay CDF's denominator, the active window's cap at the
run's end, the deadline, re-basing, blind time, the tail fit's Poisson guard, and
the intervals' textbook values against scipy's closed forms.
"""

from __future__ import annotations

import math

import numpy as np
import pandas as pd
import pytest
from scipy import stats

from fdi.analysis import evaluation as ev
from fdi.analysis.intervals import poisson_interval, wilson_interval
from fdi.analysis.scoring import DEADLINE_S, diagnosis_metrics
from fdi.analysis.settling import SETTLE_LONGEST_S, settle_margins
from fdi.detect.base import DetectionEvent
from fdi.detect.rates import poisson_interval as rate_interval
from fdi.detect.tail import fit_channel
from fdi.errors import LogFormatError
from fdi.faults import FaultClass, validate_faults

DT = 1e-3


def _det(time: float, joint: int = 1) -> DetectionEvent:
    return DetectionEvent(time=time, joint=joint, statistic=9.0, threshold=5.0, detector="cusum")


def _score(arm, specs, dets, duration=10.0, **kw):
    fs = validate_faults(list(specs), arm, duration=duration, dt=DT)
    t = np.arange(int(round(duration / DT))) * DT
    isolations = kw.pop("isolations", ())
    return diagnosis_metrics(
        fs, dets, isolations, t=t, dt=DT, duration=duration, joint_names=arm.joint_names, **kw
    )


# -- evaluation tables ----------------------------------------------------------------------
def test_auroc_ranks_the_faulty_runs_above_the_fault_free_ones() -> None:
    # faulty scores [3, 4] against fault-free [1, 2]: every pair ordered, AUROC 1.0
    runs = pd.DataFrame(
        dict(
            detector="cusum", factor=1.0, run=["a", "b", "c", "d"],
            faulty=[True, True, False, False], category=["actuator_bias"] * 2 + ["fault-free"] * 2,
            score=[3.0, 4.0, 1.0, 2.0],
        )
    )  # fmt: skip
    got = ev.auroc(runs).set_index("category")["auroc"]
    assert got["actuator_bias"] == 1.0 and got["mean"] == 1.0
    # faulty [1.5, 4] against fault-free [1, 3.5]: 1.5 > 1, 4 > 1, 4 > 3.5, not 1.5 > 3.5
    runs.loc[0, "score"] = 1.5
    runs.loc[3, "score"] = 3.5
    got = ev.auroc(runs).set_index("category")["auroc"]
    assert got["actuator_bias"] == 0.75
    metrics = pytest.importorskip("sklearn.metrics")
    want = metrics.roc_auc_score([1, 1, 0, 0], runs["score"])
    assert got["actuator_bias"] == pytest.approx(want)


def test_the_delay_cdf_is_over_every_fault_not_the_detected_ones() -> None:
    # four faults, two found at 0.1 and 0.3 s: the CDF is 1/4 then 2/4
    faults = pd.DataFrame(
        dict(
            detector="cusum", type="actuator_bias", detected=[True, False, True, False],
            delay=[0.3, math.nan, 0.1, math.nan],
        )
    )  # fmt: skip
    cdf = ev.delay_cdf(faults)
    assert cdf["delay"].tolist() == [0.1, 0.3] and cdf["cdf"].tolist() == [0.25, 0.5]


def test_detection_probability_counts_within_the_deadline_and_at_all() -> None:
    faults = pd.DataFrame(
        dict(
            detector="cusum", type="actuator_bias", joint=1, size=1.0,
            detected=[True] * 19 + [False], in_time=[True] * 18 + [False, False],
        )
    )  # fmt: skip
    p = ev.detection_probability(faults).iloc[0]
    assert (p["n"], p["in_time"], p["detected"]) == (20, 18, 19)
    assert p["probability"] == 0.9 and p["probability_any"] == 0.95
    lo, hi = wilson_interval(18, 20)
    assert (p["lower"], p["upper"]) == (lo, hi)


# -- one run's scores -----------------------------------------------------------------------
def test_the_active_window_stops_at_the_runs_end(arm2dof) -> None:
    # onset 0.98 s, 10 ms long, short window 0.05 s: ta = min(max(0.99, 1.03), T = 1.0)
    out = _score(
        arm2dof, ["actuator_bias:joint=1,t=0.98,duration=0.01,size=5"], [], duration=1.0,
        grace=0.2, short_window=0.05,
    )  # fmt: skip
    assert out["diagnosis"][0]["active_end"] == 1.0
    # fault-free time: 1.0 s less [0.98, 1.0): 0.98 s
    assert out["false_alarms"]["fault_free_s"] == pytest.approx(0.98, abs=1e-12)


def test_the_deadline_marks_in_time_and_detected_at_all_apart(arm2dof) -> None:
    specs = ["actuator_bias:joint=1,t=1.0,duration=2.0,size=5"]
    late = _score(arm2dof, specs, [_det(1.25)])["diagnosis"][0]
    assert late["detected"] and not late["in_time"]  # 250 ms > 200 ms
    edge = _score(arm2dof, specs, [_det(1.2)])["diagnosis"][0]
    assert edge["in_time"] and DEADLINE_S == 0.2  # 200 ms exactly is in time
    wide = _score(arm2dof, specs, [_det(1.25)], deadline=0.3)["diagnosis"][0]
    assert wide["in_time"]


def test_a_rebase_ends_a_permanent_faults_window(arm2dof) -> None:
    # payload-like permanent bias at 2 s, re-based at 2.5 s; grace 0.2 s
    specs = ["actuator_bias:joint=1,t=2.0,size=5"]
    dets = [_det(2.05), _det(2.6), _det(4.0), _det(6.0)]
    blind = _score(arm2dof, specs, dets, grace=0.2)
    assert blind["false_alarms"]["count"] == 0  # nothing after a permanent onset counts
    assert blind["false_alarms"]["fault_free_s"] == pytest.approx(2.0)
    out = _score(arm2dof, specs, dets, grace=0.2, rebases=[2.5])
    e = out["diagnosis"][0]
    assert e["detected"] and e["active_end"] == 2.5 and e["n_detections"] == 1
    # 2.6 is in the margin [2.5, 2.7): late; 4.0 and 6.0 are false alarms of the new state
    assert out["late_alarms"]["times"] == [2.6]
    assert out["false_alarms"]["times"] == [4.0, 6.0]
    # fault-free: 10 s less [2.0, 2.7): 9.3 s
    assert out["false_alarms"]["fault_free_s"] == pytest.approx(9.3)


def test_blind_time_is_the_time_in_alarm_from_onset_to_the_rebase(arm2dof) -> None:
    t = np.arange(10_000) * DT
    specs = ["actuator_bias:joint=1,t=1.0,size=5"]
    # in alarm from 1.0 s to 1.4 s, re-based at 1.4 s: 0.4 s
    held = (t >= 1.0 - 1e-9) & (t < 1.4 - 1e-9)
    out = _score(arm2dof, specs, [_det(1.0)], in_alarm=held, rebases=[1.4])
    e = out["diagnosis"][0]
    assert e["blind_s"] == pytest.approx(0.4, abs=1e-9) and out["blind_s"] == e["blind_s"]
    assert e["blind_share"] == pytest.approx(1.0)  # the whole span [1.0, 1.4) in alarm
    # in alarm from 2.03 s to 7 s after an onset at 2 s, isolated at 2.08 s: the span starts at
    # the onset whatever the isolation, 7.0 - 2.03 = 4.97 s of [2, 10) (share 4.97 / 8)
    alarm = (t >= 2.03 - 1e-9) & (t < 7.0 - 1e-9)
    specs = ["actuator_bias:joint=1,t=2.0,size=5"]
    iso = [dict(time=2.08, joint=1, fault_class=FaultClass.ACTUATOR, confidence=0.9)]
    out = _score(arm2dof, specs, [_det(2.03)], in_alarm=alarm, isolations=iso)
    assert out["diagnosis"][0]["blind_s"] == pytest.approx(4.97, abs=1e-9)
    assert out["diagnosis"][0]["blind_share"] == pytest.approx(4.97 / 8.0)
    # re-based at 3 s: the span ends there, 3.0 - 2.03 = 0.97 s
    rebased = _score(arm2dof, specs, [_det(2.03)], in_alarm=alarm, rebases=[3.0])
    assert rebased["diagnosis"][0]["blind_s"] == pytest.approx(0.97, abs=1e-9)
    # a 1 s fault, not re-based: [2, 3.2) with the 0.2 s margin, 3.2 - 2.03 = 1.17 s
    short = _score(arm2dof, ["actuator_bias:joint=1,t=2.0,duration=1,size=5"], [], in_alarm=alarm)
    assert short["diagnosis"][0]["blind_s"] == pytest.approx(1.17, abs=1e-9)
    assert short["blind_s"] == pytest.approx(1.17, abs=1e-9)


def test_a_rebased_fault_that_ends_later_has_a_release_window(arm2dof) -> None:
    # a payload-like bias from 3 s to 7 s, re-based at 3.2 s and again at 7.25 s; grace 0.2 s
    specs = ["actuator_bias:joint=1,t=3.0,duration=4.0,size=5"]
    dets = [_det(3.02), _det(5.0), _det(7.03), _det(7.3), _det(7.5), _det(9.0)]
    t = np.arange(10_000) * DT
    alarm = ((t >= 3.02) & (t < 3.2)) | ((t >= 7.03) & (t < 7.25))
    out = _score(arm2dof, specs, dets, grace=0.2, rebases=[3.2, 7.25], in_alarm=alarm)
    e = out["diagnosis"][0]
    # release window [7.0, 7.25) and its margin [7.25, 7.45): 7.03 and 7.3 are late alarms
    assert e["active_end"] == pytest.approx(3.2) and e["release_end"] == pytest.approx(7.45)
    assert out["late_alarms"]["times"] == [7.03, 7.3] and e["n_late"] == 2
    # 5.0 (the re-based state), 7.5 and 9.0 are false alarms
    assert out["false_alarms"]["times"] == [5.0, 7.5, 9.0]
    # fault-free: 10 s less [3.0, 3.4) and [7.0, 7.45): 9.15 s
    assert out["false_alarms"]["fault_free_s"] == pytest.approx(9.15)
    # blind: [3.0, 3.2) and [7.0, 7.25) in alarm from 3.02 and 7.03: 0.18 + 0.22 = 0.4 s
    assert e["blind_s"] == pytest.approx(0.4, abs=1.5 * DT)
    assert e["blind_share"] == pytest.approx(0.4 / 0.45, abs=2e-3)
    # not re-based after the end: the release window is the margin [7.0, 7.2) alone
    once = _score(arm2dof, specs, dets, grace=0.2, rebases=[3.2], in_alarm=alarm)
    assert once["diagnosis"][0]["release_end"] == pytest.approx(7.2)
    assert once["false_alarms"]["times"] == [5.0, 7.3, 7.5, 9.0]
    # a fault that ends before its re-base, or never re-based, has none
    plain = _score(arm2dof, specs, dets, grace=0.2)
    assert plain["diagnosis"][0]["release_end"] is None


# -- the tail fit's Poisson guard -----------------------------------------------------------
def test_the_tail_fit_never_sets_a_level_the_data_reject() -> None:
    # 100 one-sample excursions in 1 h: 4 at 10, 16 at 1.01, 80 at 1.0; target 0.5 / h
    # m = 20 largest peaks above u2 = 1.0: beta = (4 * 9 + 16 * 0.01) / 20 = 1.808
    # the fit's level u2 + beta ln(20 / 0.5) = 7.67 leaves 4 peaks above it, but a
    # Poisson count of mean 0.5 reaches at most 3 with 99 %: the level goes above the
    # 4th peak, 10, and the rate predicted there is 20 exp(-9 / 1.808) = 0.138 / h
    row = np.zeros(5000)
    values = [10.0] * 4 + [1.01] * 16 + [1.0] * 80
    row[np.arange(100) * 50 + 25] = values
    assert stats.poisson.ppf(0.99, 0.5) == 3
    fit = fit_channel(row[None, :], 1.0, 0.5, tail_quantile=0.99, min_count=5)
    assert fit.tail_level == 1.0 and fit.tail_scale == pytest.approx(1.808)
    assert fit.level > 10.0 and fit.level == pytest.approx(10.0, rel=1e-8)
    assert fit.rate == pytest.approx(20 * math.exp(-9 / 1.808), rel=1e-6)


# -- intervals against scipy's closed forms --------------------------------------------------
def test_the_rate_and_proportion_intervals_have_their_textbook_values() -> None:
    # exact Poisson: 0 events in 1 h, upper 3.689 / h; 5 in 1 h, [1.62, 11.67] / h
    lo, hi = poisson_interval([0, 5], 1.0)
    np.testing.assert_allclose(hi, [3.68888, 11.66833], atol=1e-5)
    np.testing.assert_allclose(lo, [0.0, 1.62349], atol=1e-5)
    # -ln(0.025) is the k = 0 upper limit in closed form
    assert hi[0] == pytest.approx(-math.log(0.025), rel=1e-12)
    for i, k in enumerate((0, 5)):
        assert rate_interval(k, 1.0) == pytest.approx((lo[i], hi[i]), rel=1e-12)
    # Wilson: 19/20 at 95 %, [0.764, 0.991], and its closed form with z = Φ⁻¹(0.975)
    wl, wh = wilson_interval(19, 20)
    z, p, n = stats.norm.ppf(0.975), 0.95, 20
    centre = (p + z * z / (2 * n)) / (1 + z * z / n)
    half = z * math.sqrt(p * (1 - p) / n + z * z / (4 * n * n)) / (1 + z * z / n)
    assert (wl, wh) == (pytest.approx(centre - half), pytest.approx(centre + half))
    assert (round(float(wl), 3), round(float(wh), 3)) == (0.764, 0.991)


# -- the settling margin follows the residuals' return ---------------------------------------
def test_the_settling_margin_lasts_until_the_residuals_are_back_in_band() -> None:
    t = np.arange(3000) * DT
    z = np.zeros((3000, 2))
    z[(t >= 1.0) & (t < 1.5), 1] = 6.0  # channel 2 out of the 4 σ band until 1.5 s
    z[(t >= 1.52) & (t < 1.54), 0] = 5.0  # a 20 ms excursion: shorter than the 50 ms hold
    got = settle_margins(t, z, [1.0, 2.0, 1.0], floor=0.2)
    # back at 1.5, out again at 1.52, back for good at 1.54: margin 0.54 s after ta = 1.0
    assert got[0] == pytest.approx(0.54, abs=1e-9)
    assert got[1] == 0.2  # already in band at ta = 2.0: the floor
    z[t >= 1.0, 1] = 6.0  # never back: the longest margin
    assert settle_margins(t, z, [1.0], floor=0.2) == [SETTLE_LONGEST_S]
    with pytest.raises(LogFormatError, match="expected"):
        settle_margins(t, z[:10], [1.0], floor=0.2)


def test_an_alarm_before_the_residuals_return_is_late_not_false(arm2dof) -> None:
    t = np.arange(10_000) * DT
    z = np.zeros((10_000, 2))
    z[(t >= 1.3) & (t < 1.8), 0] = 9.0  # a dropout's reading snapping back
    specs = ["sensor_dropout:joint=1,t=1.0,duration=0.3"]
    fixed = _score(arm2dof, specs, [_det(1.05), _det(1.6)], grace=0.2)
    assert fixed["false_alarms"]["times"] == [1.6]  # 1.6 > 1.3 + 0.2
    out = _score(arm2dof, specs, [_det(1.05), _det(1.6)], grace=0.2, settle_z=z)
    e = out["diagnosis"][0]
    assert e["settle_end"] == pytest.approx(1.8) and e["n_late"] == 1
    assert out["false_alarms"]["count"] == 0
    # fault-free time: 10 s less [1.0, 1.8)
    assert out["false_alarms"]["fault_free_s"] == pytest.approx(9.2)
