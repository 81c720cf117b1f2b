from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from fdi.errors import ConfigError
from fdi.trajectory import Profile, SCurve, Trapezoidal, interpolation_count, sample_times


def test_interpolation_count_eq13() -> None:
    assert interpolation_count(8.0, 1e-3) == 8000
    assert interpolation_count(1.7, 1e-3) == 1700
    assert interpolation_count(0.0105, 1e-3) == 11
    t = sample_times(8.0, 1e-3)
    assert t.shape == (8001,) and t[0] == 0.0 and t[-1] == pytest.approx(8.0, abs=1e-12)
    with pytest.raises(ConfigError, match="dt must be positive"):
        interpolation_count(1.0, 0.0)


def test_trapezoid_closed_form() -> None:
    p = Trapezoidal(1.0, 1.0, 2.0)
    # T = D / v + v / a
    assert p.duration == pytest.approx(1.5)
    assert not p.triangular
    # corrected eq. 14: s3 = 1/2 a ta^2 + v (T - 2 ta) + v tau - 1/2 a tau^2, ta = 0.5
    assert p.s(0.25) == pytest.approx(0.5 * 2 * 0.25**2)
    assert p.s(0.75) == pytest.approx(0.25 + 0.25)
    tau = 0.3
    assert p.s(1.0 + tau) == pytest.approx(0.25 + 1.0 * 0.5 + tau - tau**2)
    assert p.s(1.5) == 1.0 and p.s(7.0) == 1.0 and p.s(-1.0) == 0.0
    assert p.sd(1.2) == pytest.approx(1.0 - 2 * 0.2)
    np.testing.assert_allclose(p.sdd([0.1, 0.7, 1.2]), [2.0, 0.0, -2.0])


def test_trapezoid_triangular_case() -> None:
    p = Trapezoidal(0.2, 1.0, 2.0)
    # D < v^2 / a: ta = sqrt(D / a), T = 2 ta, peak speed a ta < v_max
    assert p.triangular
    assert p.duration == pytest.approx(2 * math.sqrt(0.1))
    assert p.v_peak == pytest.approx(2 * math.sqrt(0.1))
    assert p.s(p.duration / 2) == pytest.approx(0.1)
    assert p.s(p.duration) == 0.2
    # on the boundary D = v^2 / a it just reaches v_max with no cruise
    edge = Trapezoidal(0.5, 1.0, 2.0)
    assert edge.duration == pytest.approx(1.0) and edge.v_peak == 1.0


def test_scurve_paper_case() -> None:
    p = SCurve(1.0, 1.0, 2.0, 10.0)
    assert p.duration == pytest.approx(1.7, abs=1e-12)
    # Tj = a / j = 0.2, Ta = v / a + a / j = 0.7, Tv = D / v - Ta = 0.3
    np.testing.assert_allclose(p.segment_times, [0, 0.2, 0.5, 0.7, 1.0, 1.2, 1.5, 1.7], atol=1e-12)
    assert p.v_peak == 1.0 and p.a_peak == pytest.approx(2.0)
    assert p.s(0.85) == pytest.approx(0.5, abs=1e-12)  # symmetric
    assert p.s(1.7) == 1.0


def test_scurve_acceleration_not_reached() -> None:
    # v j < a^2: Tj = sqrt(v / j), no constant-acceleration phase, T = D / v + 2 sqrt(v / j)
    p = SCurve(1.0, 1.0, 20.0, 10.0)
    assert p.duration == pytest.approx(1.0 + 2 * math.sqrt(0.1))
    assert p.a_peak == pytest.approx(math.sqrt(10.0))


def test_scurve_velocity_not_reached_acceleration_reached() -> None:
    # D < v Ta: vp solves vp^2 / a + vp a / j = D; T = 2 (vp / a + a / j)
    d, a, j = 0.5, 2.0, 10.0
    vp = (a / 2) * (math.sqrt((a / j) ** 2 + 4 * d / a) - a / j)
    p = SCurve(d, 1.0, a, j)
    assert vp >= a * a / j
    assert p.v_peak == pytest.approx(vp)
    assert p.a_peak == pytest.approx(a)
    assert p.duration == pytest.approx(2 * (vp / a + a / j))


def test_scurve_neither_reached() -> None:
    # 2 j Tj^3 = D: Tj = (D / (2 j))^(1/3), T = 4 Tj
    p = SCurve(0.1, 1.0, 2.0, 10.0)
    tj = (0.1 / 20) ** (1 / 3)
    assert p.duration == pytest.approx(4 * tj)
    assert p.v_peak == pytest.approx(10 * tj**2)
    assert p.a_peak == pytest.approx(10 * tj) and p.a_peak < 2.0


def test_zero_distance() -> None:
    for p in (Trapezoidal(0.0, 1.0, 1.0), SCurve(0.0, 1.0, 1.0, 1.0)):
        assert p.duration == 0.0
        np.testing.assert_allclose(p.evaluate([0.0, 1.0]), 0.0)


def _check_profile(p: Profile, v: float, a: float, j: float = 0.0) -> tuple[np.ndarray, ...]:
    t = np.linspace(-0.1, p.duration + 0.1, 20001)
    s, sd, sdd = p.evaluate(t)
    assert p.s(p.duration) == pytest.approx(p.distance, abs=1e-12)
    assert s[0] == 0.0 and s[-1] == p.distance
    assert np.all(sd <= v * (1 + 1e-12)) and np.all(sd >= -1e-12)
    assert np.all(np.abs(sdd) <= a * (1 + 1e-12))
    assert np.all(np.diff(s) >= -1e-15)  # monotone
    # continuity of s and sd: jumps over one step bounded by the next derivative's bound
    dt = t[1] - t[0]
    assert np.max(np.abs(np.diff(s))) <= v * dt * (1 + 1e-9)
    assert np.max(np.abs(np.diff(sd))) <= a * dt * (1 + 1e-9)
    # s is the integral of sd (trapezoid rule) to the rule's accuracy: dt^2 a / 4 at
    # each of the (at most 4) kinks of sd, plus dt^2 T max|sddd| / 12 on smooth pieces
    s_int = np.concatenate([[0.0], np.cumsum((sd[1:] + sd[:-1]) / 2 * dt)])
    bound = a * dt**2 + j * p.duration * dt**2 / 12 + 1e-13
    assert np.max(np.abs(s_int - s)) <= bound
    return t, s, sd, sdd


@settings(max_examples=60, deadline=None)
@given(st.floats(0.001, 5.0), st.floats(0.05, 3.0), st.floats(0.05, 10.0))
def test_trapezoid_properties(d: float, v: float, a: float) -> None:
    p = Trapezoidal(d, v, a)
    expected = 2 * math.sqrt(d / a) if d < v * v / a else d / v + v / a
    assert p.duration == pytest.approx(expected, rel=1e-12)
    _check_profile(p, v, a)


@settings(max_examples=60, deadline=None)
@given(st.floats(0.001, 5.0), st.floats(0.05, 3.0), st.floats(0.05, 10.0), st.floats(0.1, 100.0))
def test_scurve_properties(d: float, v: float, a: float, j: float) -> None:
    p = SCurve(d, v, a, j)
    t, s, sd, sdd = _check_profile(p, v, a, j)
    dt = t[1] - t[0]
    assert np.all(np.abs(p.sddd(t)) <= j * (1 + 1e-12))
    # sdd is continuous for a jerk-limited profile
    assert np.max(np.abs(np.diff(sdd))) <= j * dt * (1 + 1e-9)
    # rest to rest
    assert p.sd(p.duration) == 0.0 and abs(p.sd(p.duration - 1e-12)) < 1e-9
    # the S-curve is never faster than the trapezoid with the same v, a
    assert p.duration >= Trapezoidal(d, v, a).duration - 1e-12


@pytest.mark.parametrize(
    ("args", "key"),
    [((-1.0, 1.0, 1.0), "distance"), ((1.0, 0.0, 1.0), "v_max"), ((1.0, 1.0, math.inf), "a_max")],
)
def test_invalid_trapezoid(args: tuple[float, float, float], key: str) -> None:
    with pytest.raises(ConfigError, match=f"{key}: Trapezoidal: {key} must be finite"):
        Trapezoidal(*args)


def test_invalid_scurve() -> None:
    with pytest.raises(ConfigError, match="j_max must be finite and > 0"):
        SCurve(1.0, 1.0, 1.0, -2.0)
