"""Evaluation tables: intervals against scipy, AUROC, the MDF crossing, and scored runs."""

from __future__ import annotations

import dataclasses
import itertools

import numpy as np
import pandas as pd
import pytest
from scipy import stats

import fdi
from fdi.analysis import evaluation as ev
from fdi.analysis.intervals import auroc, poisson_interval, size_at, size_text, wilson_interval
from fdi.records import Run


@pytest.mark.parametrize(("k", "n"), [(0, 10), (3, 10), (10, 10), (17, 40), (1, 1000)])
def test_wilson_interval_equals_scipys(k, n) -> None:
    want = stats.binomtest(k, n).proportion_ci(0.95, method="wilson")
    lo, hi = wilson_interval(k, n)
    assert lo == pytest.approx(want.low, abs=1e-12) and hi == pytest.approx(want.high, abs=1e-12)


def test_poisson_interval_is_the_exact_one() -> None:
    k = np.array([0, 1, 10, 50])
    lo, hi = poisson_interval(k, 2.0)
    # Garwood's limits as gamma quantiles: lower Γ⁻¹(α/2; k), upper Γ⁻¹(1-α/2; k+1)
    want_lo = np.where(k > 0, stats.gamma.ppf(0.025, np.maximum(k, 1)), 0.0) / 2.0
    want_hi = stats.gamma.ppf(0.975, k + 1) / 2.0
    np.testing.assert_allclose(lo, want_lo, rtol=1e-12)
    np.testing.assert_allclose(hi, want_hi, rtol=1e-12)
    # the textbook values for 0 and 10 events in one unit of exposure
    lo1, hi1 = poisson_interval([0, 10], 1.0)
    np.testing.assert_allclose(hi1, [3.6889, 18.3904], atol=1e-4)
    np.testing.assert_allclose(lo1, [0.0, 4.7954], atol=1e-4)


def test_auroc_counts_the_pairs_ties_half() -> None:
    pos, neg = [0.9, 0.5, 0.5, 0.2], [0.5, 0.1, 0.3]
    pairs = [1.0 if p > q else 0.5 if p == q else 0.0 for p, q in itertools.product(pos, neg)]
    assert auroc(pos, neg) == pytest.approx(sum(pairs) / 12)  # 8.5 / 12
    assert auroc([2, 3], [0, 1]) == 1.0 and auroc([0], [1]) == 0.0
    assert np.isnan(auroc([], [1.0]))


def test_auroc_equals_sklearns() -> None:
    metrics = pytest.importorskip("sklearn.metrics")
    rng = np.random.default_rng(3)
    pos, neg = rng.normal(1, 1, 40).round(1), rng.normal(0, 1, 60).round(1)
    y = np.r_[np.ones(40), np.zeros(60)]
    assert auroc(pos, neg) == pytest.approx(metrics.roc_auc_score(y, np.r_[pos, neg]))


def test_the_mdf_interpolates_in_log_size_on_the_grid() -> None:
    # shoulder: p = size / 10 on sizes 2, 4, ..., 10
    sizes = np.arange(2, 11, 2.0)
    det = pd.DataFrame(
        dict(
            detector="cusum",
            type="actuator_bias",
            joint="shoulder",
            size=sizes,
            probability=sizes / 10,
        )
    )
    # elbow: p = min(1, size / 4): 0.5 already at the smallest size
    det = pd.concat([det, det.assign(joint="elbow", probability=np.minimum(1, sizes / 4))])
    mdf = ev.minimum_detectable_fault(det, sigma={("actuator_bias", "shoulder"): 0.5})
    one = mdf[mdf["joint"] == "shoulder"].iloc[0]
    # 50 %: halfway between 4 (0.4) and 6 (0.6) in log size, sqrt(4 * 6)
    assert one["size_50"] == pytest.approx(24**0.5) and one["size_50_where"] == "interpolated"
    # 95 %: 3/4 of the way from 8 (0.8) to 10 (1.0), 8 * 1.25^0.75
    assert one["size_95"] == pytest.approx(9.45742, rel=1e-5) and one["size_95_text"] == "9.46"
    assert one["size_50_sigma"] == pytest.approx(24**0.5 / 0.5)
    two = mdf[mdf["joint"] == "elbow"].iloc[0]
    assert two["size_50"] == 2.0 and two["size_50_where"] == "below_grid"
    assert two["size_50_text"] == "≤ 2"
    assert two["size_95"] == pytest.approx(2 * 2**0.9)  # 0.9 of the way from 2 (0.5) to 4 (1)


def test_the_mdf_counts_a_probability_equal_to_the_level_as_reached() -> None:
    # 19/20 = 0.95 exactly at the largest size: reached there, not "never"
    assert size_at([1.0, 2.0], [10 / 20, 19 / 20], 0.95) == (2.0, "interpolated")
    assert size_at([1.0, 2.0], [19 / 20, 20 / 20], 0.95) == (1.0, "below_grid")
    assert size_at([1.0, 2.0], [0.5, 18 / 20], 0.95) == (None, "above_grid")
    assert size_text(None, "above_grid") == "—" and size_text(0.0123, "below_grid") == "≤ 0.0123"
    det = pd.DataFrame(dict(detector="cusum", type="actuator_bias", joint=1, size=[1.0, 2.0]))
    det["probability"] = [10 / 20, 19 / 20]
    row = ev.minimum_detectable_fault(det).iloc[0]
    assert row["size_95"] == 2.0 and row["size_95_text"] == "2"
    det["probability"] = [10 / 20, 18 / 20]
    row = ev.minimum_detectable_fault(det).iloc[0]
    assert np.isnan(row["size_95"]) and row["size_95_text"] == "—"


@pytest.fixture(scope="module")
def dataset(tmp_path_factory: pytest.TempPathFactory) -> list[Run]:
    base = fdi.Scenario.load("arm2dof-nominal").ideal().replace(duration=1.5)
    scenarios = [base.replace(name=f"free-{i}", seed=20 + i) for i in range(3)]
    for i, (kind, size) in enumerate([("actuator_bias", 3), ("actuator_bias", 8)] * 2):
        fault = fdi.parse_fault(f"{kind}:joint={1 + i % 2},t=0.7,size={size}")
        scenarios.append(base.replace(name=f"{kind}-{i}", seed=30 + i, faults=(fault,)))
    drift = fdi.parse_fault("sensor_drift:joint=1,t=0.7,size=2")
    scenarios.append(base.replace(name="drift", seed=40, faults=(drift,)))
    runs = fdi.simulate(scenarios, log_dir=tmp_path_factory.mktemp("eval"))
    return [fdi.load_run(r.path) for r in runs]


def test_scores_at_the_calibrated_threshold_are_the_runs_own(dataset) -> None:
    scores = ev.score_runs(dataset)
    for det in dataset[0].detectors:
        rows = scores.faults[scores.faults["detector"] == det]
        online = [x for r in dataset for x in r.metrics["detectors"][det]["detected"]]
        assert rows["detected"].tolist() == online
        fa = scores.runs[scores.runs["detector"] == det]["false_alarms"].tolist()
        assert fa == [r.metrics["detectors"][det]["false_alarms"] for r in dataset]
    # the decision (primary + validity check) is scored as the runs score themselves
    rows = scores.faults[scores.faults["detector"] == ev.DECISION]
    own = [e for r in dataset for e in r.metrics["diagnosis"]]
    assert rows["detected"].tolist() == [e["detected"] for e in own]
    assert rows["in_time"].tolist() == [bool(e["detected"] and e["delay"] <= 0.2) for e in own]
    np.testing.assert_allclose(
        rows["delay"], [np.nan if e["delay"] is None else e["delay"] for e in own]
    )
    fa = scores.runs[scores.runs["detector"] == ev.DECISION]["false_alarms"].tolist()
    assert fa == [r.metrics["false_alarms"]["count"] for r in dataset]
    p = ev.detection_probability(scores.faults)
    assert set(p.columns) >= {"n", "in_time", "detected", "probability", "lower", "upper"}
    assert (p["lower"] <= p["probability"]).all() and (p["probability"] <= p["upper"]).all()
    assert (p["probability"] <= p["probability_any"]).all()
    assert p["n"].sum() == 5 * (len(dataset[0].detectors) + 1)
    d = ev.delays(scores.faults)
    assert (d["median"] <= d["p90"]).all() and (d["median"] > 0).all()
    cdf = ev.delay_cdf(scores.faults)
    assert cdf.groupby(["detector", "type"])["cdf"].is_monotonic_increasing.all()
    fa = ev.false_alarm_rate(scores.runs)
    np.testing.assert_allclose(fa["hours"], 3 * 1.5 / 3600)
    assert (fa["upper"] > 0).all() and (fa["lower"] <= fa["rate_per_hour"]).all()


def test_roc_over_a_sweep_and_auroc_per_category(dataset) -> None:
    scores = ev.score_runs(dataset, detectors=["cusum"], factors=[0.25, 1.0, 4.0])
    curve = ev.roc(scores)
    for _, grp in curve.groupby(["detector", "fault_class"]):
        # a lower threshold detects no less and alarms no less
        assert grp["probability"].is_monotonic_decreasing
        assert grp["false_alarms_per_hour"].is_monotonic_decreasing
    a = ev.auroc(scores.runs)
    assert set(a["category"]) == {"actuator_bias", "sensor_drift", "mean"}
    cats = a[a["category"] != "mean"]
    assert a[a["category"] == "mean"]["auroc"].iloc[0] == pytest.approx(cats["auroc"].mean())
    assert (cats["n_free"] == 3).all() and cats["auroc"].between(0, 1).all()


def test_confusion_counts_every_fault_and_marks_the_indistinguishable(dataset) -> None:
    by_class = ev.confusion(dataset, "class")
    assert by_class["count"].sum() == 5
    tied = by_class[(by_class["true"] == "actuator") & (by_class["isolated"] == "external")]
    assert tied["non_isolable"].all()
    assert not by_class[by_class["true"] == by_class["isolated"]]["non_isolable"].any()
    by_joint = ev.confusion(dataset, "joint")
    names = dataset[0].joint_names
    assert by_joint["count"].sum() == 5 and set(by_joint["true"]) == set(names)
    assert set(by_joint["isolated"]) <= {*names, "none"}
    with pytest.raises(ValueError, match="axis"):
        ev.confusion(dataset, "size")
    assert dataclasses.is_dataclass(ev.score_runs(dataset[:1]))


def test_residual_sigma_is_the_fault_free_spread_after_the_warm_up(dataset) -> None:
    sigma = ev.residual_sigma(dataset)
    free = [r for r in dataset if not r.metrics["diagnosis"]]
    k0 = free[0].metadata["diagnosis"]["warmup_steps"]
    x = np.concatenate([r.residual[k0:] for r in free])
    assert list(sigma) == ["shoulder", "elbow"]  # by URDF name, in joint order
    np.testing.assert_allclose(list(sigma.values()), x.std(axis=0, ddof=1), rtol=1e-9)
