"""Whether fault-free time can support a false-alarm target (fdi.detect.rates)."""

from __future__ import annotations

import math

import pytest
from scipy import stats

from fdi.detect.rates import budget_warning, hours_to_show


def test_hours_to_show_is_the_zero_count_upper_bound() -> None:
    # no alarm in T hours: the 95 % two-sided upper end is χ²(0.975; 2) / (2T) = -ln(0.025) / T
    assert hours_to_show(1.0) == pytest.approx(-math.log(0.025))
    assert hours_to_show(0.5) == pytest.approx(stats.chi2.ppf(0.975, 2) / 2 / 0.5)


def test_budget_warning_states_the_time_and_what_would_do() -> None:
    # the UR5 campaign: 4 healthy runs of 3 s = 12 s = 1/300 h
    text = budget_warning(1.0, 4, 3.0, what="campaign c: its healthy runs")
    assert text is not None
    assert "(4 x 3 s = 12 s of fault-free time)" in text
    assert "one alarm there reads as 300/h" in text
    upper = -math.log(0.025) * 300  # 1107/h
    assert f"below {upper:.3g}/h" in text
    need = math.ceil(-math.log(0.025) * 3600 / 3.0)  # 4427 runs of 3 s
    assert f"[nominal] runs >= {need} of 3 s" in text
    assert budget_warning(1.0, need, 3.0, what="x") is None
    assert budget_warning(1.0, need - 1, 3.0, what="x") is not None


@pytest.mark.parametrize("count", [1, 2, 7, 40, 199, 200, 201, 500])
def test_the_poisson_interval_matches_scipys_chi2_quantiles(count: int) -> None:
    # Garwood: [χ²(α/2; 2k) / 2T, χ²(1 - α/2; 2k + 2) / 2T]; the series below 200, scipy above
    from fdi.detect.rates import poisson_interval

    for level in (0.95, 0.99):
        a = 1.0 - level
        lo, hi = poisson_interval(count, 3.0, level=level)
        assert lo == pytest.approx(stats.chi2.ppf(a / 2, 2 * count) / 6.0, rel=1e-9)
        assert hi == pytest.approx(stats.chi2.ppf(1 - a / 2, 2 * count + 2) / 6.0, rel=1e-9)
