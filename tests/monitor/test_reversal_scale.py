"""The motion normalisation's reversal term: closed forms, the fit, and its options."""

from __future__ import annotations

import math

import numpy as np
import pytest

from fdi._config import to_dict
from fdi.errors import ConfigError
from fdi.monitor.normalise import (
    MotionScale,
    NormalisationSpec,
    fit_normalisation,
    motion_scale_series,
)

DT, KDT = 1e-3, 0.1


def test_reversal_term_at_rest_and_at_constant_velocity_is_the_closed_form():
    # at rest v_f = 0: s = sqrt(1 + c_r² sech²(0)) = sqrt(1 + c_r²) = sqrt(1 + 1.5²) = 1.8028
    c_r, v_r = 1.5, 0.2
    spec = NormalisationSpec("motion", (0.0,), (0.0,), (c_r,), v_r)
    rest = MotionScale(spec, 1, dt=DT, kdt=KDT, batch=1)
    assert float(rest.update(np.zeros((1, 1)))[0, 0]) == pytest.approx(1.8027756377, rel=1e-10)
    # v_k = V from k = 0: v_f,k = V (1 - (1 - K dt)^(k+1)), a = 0, so
    # s_k = sqrt(1 + c_v² v_f,k² + c_r² (1 - tanh²(v_f,k / v_r)))
    c_v, speed = 2.0, 0.2
    moving = MotionScale(
        NormalisationSpec("motion", (c_v,), (5.0,), (c_r,), v_r), 1, dt=DT, kdt=KDT, batch=1
    )
    got = [float(moving.update(np.array([[speed]]))[0, 0]) for _ in range(200)]
    v_f = speed * (1.0 - (1.0 - KDT) ** (np.arange(200) + 1))
    want = np.sqrt(1.0 + (c_v * v_f) ** 2 + c_r**2 * (1.0 - np.tanh(v_f / v_r) ** 2))
    np.testing.assert_allclose(got, want, rtol=1e-12)
    # converged at V = v_r: sech²(1) = 0.419974, s = sqrt(1 + 0.16 + 2.25 * 0.419974) = 1.450842
    assert got[-1] == pytest.approx(1.450842, rel=1e-6)


def test_fit_gives_back_the_reversal_coefficient_of_an_exact_squared_residual():
    # r² = σ0² (1 + c_v² v_f² + c_a² a_f² + c_r² sech²(v_f / v_r)) exactly: the least-squares
    # fit on (1, v_f², a_f², sech²) is exact, so every coefficient comes back to round-off
    t = np.arange(6000) * DT
    v = np.empty((6000, 3, 2))
    for b in range(3):  # two tones per joint and run, both joints reversing
        v[:, b, 0] = 0.5 * np.sin((2.0 + b) * t) + 0.3 * np.sin(7.3 * t + b)
        v[:, b, 1] = 0.8 * np.sin(1.3 * t + 1.0) + 0.2 * np.sin((9.1 - b) * t)
    truth = NormalisationSpec("motion", (1.4, 0.6), (1.9, 1.0), (1.5, 0.7), 0.2)
    r = 0.02 * motion_scale_series(truth, v, dt=DT, kdt=KDT)
    got = fit_normalisation(
        [r[:, b] for b in range(3)],
        [v[:, b] for b in range(3)],
        dt=DT,
        kdt=KDT,
        skip=50,
        reversal_velocity=0.2,
    )
    assert got.reversal_velocity == 0.2
    np.testing.assert_allclose(got.velocity, (1.4, 0.6), rtol=1e-6)
    np.testing.assert_allclose(got.acceleration, (1.9, 1.0), rtol=1e-6)
    np.testing.assert_allclose(got.reversal, (1.5, 0.7), rtol=1e-6)
    # without v_r the same fit has no reversal term
    plain = fit_normalisation([r[:, 0]], [v[:, 0]], dt=DT, kdt=KDT, skip=50)
    assert plain.reversal == () and plain.reversal_velocity == 0.0


def test_reversal_options_are_checked_and_left_out_of_records_when_off():
    with pytest.raises(ConfigError, match="reversal_velocity > 0"):
        NormalisationSpec("motion", (1.0,), (1.0,), (1.5,))
    with pytest.raises(ConfigError, match="leave all three out"):
        NormalisationSpec("motion", (1.0,), (1.0,), (), 0.2)
    with pytest.raises(ConfigError, match=r"reversal_velocity.*>= 0 rad/s") as e:
        NormalisationSpec("motion", reversal_velocity=-0.1)
    assert "-0.1" in str(e.value)
    with pytest.raises(ConfigError, match=r"reversal\[0\]"):
        NormalisationSpec("motion", (1.0,), (1.0,), (-1.0,), 0.2)
    with pytest.raises(ConfigError, match="one per joint"):
        NormalisationSpec("motion", (1.0,), (1.0,), (1.0, 2.0, 3.0), 0.2).reversal_coefficients(2)
    # none of the three lists: fitted, the reversal term with it
    assert NormalisationSpec("motion", reversal_velocity=0.2).to_fit
    assert not NormalisationSpec("motion", (), (), (1.0,), 0.2).to_fit
    # off, the new keys are not in the record (a fit's fingerprint and seeds stay as they were)
    assert set(to_dict(NormalisationSpec("motion", (1.0,), (2.0,)))) == {
        "kind",
        "velocity",
        "acceleration",
    }
    assert not math.isnan(NormalisationSpec("motion", reversal_velocity=0.2).reversal_velocity)
