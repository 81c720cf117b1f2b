"""Fault-free reports joined by training draw (benchmarks/operation_draws.py)."""

from __future__ import annotations

import importlib.util
import math
import sys
from pathlib import Path
from typing import Any

import pytest
from scipy import stats

_PATH = Path(__file__).resolve().parents[2] / "benchmarks" / "operation_draws.py"


@pytest.fixture(scope="module")
def dr():  # noqa: ANN201
    spec = importlib.util.spec_from_file_location("operation_draws_benchmark", _PATH)
    assert spec is not None and spec.loader is not None
    module = importlib.util.module_from_spec(spec)
    sys.modules[spec.name] = module
    spec.loader.exec_module(module)
    return module


def test_two_equal_exposures_give_the_two_sided_binomial_test(dr) -> None:  # noqa: ANN001
    got = dr.dispersion([0, 6], [3.5, 3.5])
    # X² = sum (n - 3)² / 3 = 6; outcomes as extreme: (0, 6) and (6, 0), each 0.5^6
    assert got["statistic"] == pytest.approx(6.0)
    assert got["p_exact"] == pytest.approx(2 * 0.5**6)
    assert got["p_chi2"] == pytest.approx(stats.chi2.sf(6.0, 1))
    assert dr.dispersion([3, 3], [1.0, 1.0])["p_exact"] == pytest.approx(1.0)


def test_unequal_exposures_weight_the_cells_by_their_hours(dr) -> None:  # noqa: ANN001
    # one event, exposures 1 h and 3 h: p = (0.25, 0.75); (1, 0) has X² = 3, (0, 1) 1/3
    got = dr.dispersion([1, 0], [1.0, 3.0])
    assert got["statistic"] == pytest.approx(3.0)
    assert got["p_exact"] == pytest.approx(0.25)
    # three equal cells, all 4 events in one: only the 3 such outcomes are as extreme
    three = dr.dispersion([4, 0, 0], [2.0, 2.0, 2.0])
    assert three["df"] == 2 and three["p_exact"] == pytest.approx(3 / 81)
    assert dr.dispersion([0, 0, 0], [1.0, 2.0, 3.0])["p_exact"] == 1.0


def test_the_test_rejects_what_it_cannot_score(dr) -> None:  # noqa: ANN001
    from fdi.errors import ConfigError

    with pytest.raises(ConfigError, match="needs >= 2 groups"):
        dr.dispersion([1], [1.0])
    with pytest.raises(ConfigError, match=r"must be integers >= 0, got \[1, -1\]"):
        dr.dispersion([1, -1], [1.0, 1.0])
    with pytest.raises(ConfigError, match="must be finite and > 0 h"):
        dr.dispersion([1, 1], [1.0, 0.0])


def _report(seed: int, thresholds: dict[str, float], count: int, hours: float, **kw: Any):  # noqa: ANN202
    training = kw.pop("training_seed", None)
    return {
        "robot": "arm2dof",
        "commit": kw.pop("commit", "abc1234"),
        "command": "python benchmarks/operation.py --fault-free-only",
        "fault_free_only": kw.pop("fault_free_only", True),
        "seed": seed,
        "diagnosis_overrides": {"training": {"seed": training}} if training is not None else {},
        "fit": {"thresholds": thresholds},
        "families": {n: {} for n in kw.pop("families", ("region", "slow"))},
        "fault_free_pooled": {"primary": {"hours": hours, "false_alarms": count}},
    }


def test_reports_join_by_their_thresholds_and_pool_with_the_exact_interval(dr) -> None:  # noqa: ANN001
    a = {"shoulder": 124.3, "elbow": 152.9}
    b = {"shoulder": 101.0, "elbow": 140.2}
    reps = [
        _report(1800, a, 2, 10.5),
        _report(1900, a, 0, 10.5, commit="def5678"),
        _report(2100, b, 5, 3.5, training_seed=1),
    ]
    got = dr.draws(reps)
    first, second = got["draws"]
    assert first["seeds"] == [1800, 1900] and first["commits"] == ["abc1234", "def5678"]
    assert first["training_seed"] == 0 and first["hours"] == 21.0 and first["false_alarms"] == 2
    assert second["training_seed"] == 1 and second["thresholds"] == b
    pool = got["pooled"]
    assert pool["false_alarms"] == 7 and pool["hours"] == 24.5
    # Garwood: chi2 quantiles of 2n and 2n + 2 degrees of freedom, halved, over the hours
    lo, hi = stats.chi2.ppf(0.025, 14) / 2 / 24.5, stats.chi2.ppf(0.975, 16) / 2 / 24.5
    assert pool["per_hour_95"] == pytest.approx([lo, hi], abs=1e-4)
    assert pool["mean_rate"] == pytest.approx((2 / 21 + 5 / 3.5) / 2, abs=1e-4)
    assert got["dispersion"]["p_exact"] == pytest.approx(
        dr.dispersion([2, 5], [21.0, 3.5])["p_exact"]
    )
    assert math.isclose(
        got["dispersion"]["statistic"], dr.dispersion([2, 5], [21, 3.5])["statistic"]
    )


def test_the_same_runs_twice_or_a_faulty_report_are_refused(dr) -> None:  # noqa: ANN001
    a = {"shoulder": 124.3}
    with pytest.raises(SystemExit, match="seed 1800: the same runs in two reports"):
        dr.draws([_report(1800, a, 1, 1.0), _report(1800, a, 0, 1.0, families=("slow",))])
    # the same seed on other families is the rest of one measurement
    joined = dr.draws([_report(1800, a, 1, 1.0), _report(1800, a, 0, 1.0, families=("lap",))])
    assert joined["draws"][0]["hours"] == 2.0 and joined["dispersion"] is None
    with pytest.raises(SystemExit, match="not a --fault-free-only report"):
        dr.draws([_report(1800, a, 1, 1.0, fault_free_only=False)])


def test_the_page_gets_the_section_between_its_markers(dr, tmp_path: Path) -> None:  # noqa: ANN001
    page = tmp_path / "p.md"
    page.write_text(f"head\n{dr.BEGIN}\nstale text\n{dr.END}\ntail\n", encoding="utf-8")
    got = dr.draws(
        [_report(1800, {"shoulder": 124.3}, 0, 3.5), _report(2100, {"shoulder": 99.0}, 6, 3.5)]
    )
    dr.write_between(page, dr.BEGIN, dr.END, dr.markdown(got, "cmd"))
    text = page.read_text(encoding="utf-8")
    assert text.startswith("head\n") and text.endswith(f"{dr.END}\ntail\n") and "stale" not in text
    assert "| **pooled** (2 draws) | | | | 7 | 6 | 0.857 [0.315, 1.87] |" in text
    assert "exact conditional p = 0.031" in text


def test_a_named_marker_writes_its_own_section_and_leaves_the_others(dr, tmp_path: Path) -> None:  # noqa: ANN001
    from fdi.errors import ConfigError

    begin, end = dr.markers("operation-draws-ur5")
    assert (begin, end) == (
        "<!-- operation-draws-ur5:begin -->",
        "<!-- operation-draws-ur5:end -->",
    )
    assert dr.markers("operation-draws") == (dr.BEGIN, dr.END)
    page = tmp_path / "p.md"
    page.write_text(
        f"{dr.BEGIN}\narm2dof\n{dr.END}\n{begin}\nstale text\n{end}\n", encoding="utf-8"
    )
    ur5 = {"elbow_joint": 30.13, "wrist_3_joint": 40.0}
    got = dr.draws(
        [
            _report(3100, ur5, 0, 2.1),
            _report(3200, {**ur5, "elbow_joint": 17.05}, 9, 2.1, training_seed=1),
        ]
    )
    dr.write_between(page, begin, end, dr.markdown(got, "cmd"))
    text = page.read_text(encoding="utf-8")
    assert f"{dr.BEGIN}\narm2dof\n{dr.END}" in text and "stale" not in text
    assert "(elbow_joint, wrist_3_joint)" in text and "1 | 17.05 / 40 | 3200 |" in text
    assert "| **pooled** (2 draws) | | | | 4.2 | 9 | 2.14 [0.98, 4.07] |" in text
    for bad in ("", "UR5", "draws--ur5", "-draws", "draws ur5"):
        with pytest.raises(ConfigError, match="lower-case letters and digits joined by single"):
            dr.markers(bad)
