"""The second isolation attempt's window: a closed form where the first is ambiguous.

A residual ramp ``r_k = a k`` on joint 1 from the detection (sample 0 of the post
window), healthy samples ``±σ`` before it on both joints and ``±σ`` on joint 2 after
it, the arm at rest (no inconsistency): the torque test's ``z_r`` is the ramp's RMS
over the post window against the reference's robust spread ``1.4826 σ``::

    z_r(N) = a sqrt((N - 1)(2N - 1) / 6) / (1.4826 σ)

Something stands out when ``squash(z_r / z_torque) >= 1/2``, i.e. ``z_r >= 2``. With
``z_r = 1.5`` over the first window's ``N = 51`` samples (``isolation_delay`` 50 ms at
1 kHz), the window of twice that time holds ``N = 101``, ``z_r = 2.99``: the first
names no class, the second does.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from fdi.isolate import Isolator, ResidualWindow
from fdi.isolate.retry import SECOND_WINDOW, second_steps
from fdi.observers import SensorNoise
from fdi.robot import Robot

SPLIT = 200
SIGMA = 1.0  # N m, well above the residual floor (1e-3 of the efforts, 0.29 N m)
NOISE = SensorNoise(position_std=2e-5, velocity_std=1e-3, resolution=2 * math.pi / 131072)


def _rms_ramp(n: int) -> float:
    """RMS of ``k = 0 .. n - 1``: ``sqrt((n - 1)(2n - 1) / 6)``."""
    return math.sqrt((n - 1) * (2 * n - 1) / 6)


def _window(n_post: int, slope: float) -> ResidualWindow:
    n = SPLIT + n_post
    alt = SIGMA * (-1.0) ** np.arange(n)
    r = np.stack([alt, alt], axis=1)
    r[SPLIT:, 0] = slope * np.arange(n_post)
    q = np.tile([0.3, -0.5], (n, 1))
    return ResidualWindow(r, q, np.zeros((n, 2)), np.tile([4.0, 1.0], (n, 1)), split=SPLIT)


@pytest.fixture(scope="module")
def isolator(arm2dof: Robot) -> Isolator:
    return Isolator(arm2dof, 1e-3, NOISE)


def test_a_ramp_too_small_for_the_first_window_is_isolated_on_the_second(isolator):
    delay = 50
    n1, n2 = delay + 1, second_steps(delay) + 1  # the windows end at t_det + delay, + 2 delay
    slope = 1.5 * 1.4826 * SIGMA / _rms_ramp(n1)  # z_r = 1.5 on the first
    first = isolator.isolate(_window(n1, slope))
    second = isolator.isolate(_window(n2, slope))
    assert first.features["z_residual"] == pytest.approx(1.5, rel=1e-12)
    assert second.features["z_residual"] == pytest.approx(
        1.5 * _rms_ramp(n2) / _rms_ramp(n1), rel=1e-12
    )
    assert second.features["z_residual"] == pytest.approx(2.9926, abs=1e-4)
    assert first.fault_class is None and first.joint == 0
    assert first.explanation == "no residual feature stands out"
    # the ramp on joint 1 alone: a one-joint torque on joint 1, a sure decision
    assert second.fault_class is not None and second.joint == 1
    assert second.fault_class.value in ("actuator", "external")
    assert not second.low_confidence and second.margin >= 0.2


def test_the_averaged_test_takes_the_mean_shift_against_the_averaged_noise(isolator):
    # the second attempt's torque test: z_j = max(rms_j, |mean_j| sqrt(n K dt / 2)) / sigma_j
    n = 101
    slope = 1.5 * 1.4826 * SIGMA / _rms_ramp(51)
    plain = isolator.isolate(_window(n, slope))
    got = isolator.isolate(_window(n, slope), averaged=True)
    mean = slope * (n - 1) / 2
    z_mean = mean * math.sqrt(n * 100.0 * 1e-3 / 2) / (1.4826 * SIGMA)
    assert got.features["z_mean_shift"] == pytest.approx(z_mean, rel=1e-12)
    assert got.features["z_residual"] == pytest.approx(max(z_mean, 2.9926), rel=1e-4)
    assert "z_mean_shift" not in plain.features
    assert got.fault_class is not None and got.joint == 1 and not got.low_confidence
    # a constant torque whose RMS over the window stays below the bar: its mean does not
    alt = SIGMA * (-1.0) ** np.arange(SPLIT + n)
    r = np.stack([alt, alt], axis=1)
    r[SPLIT:, 0] = 1.5 * 1.4826 * SIGMA  # rms = mean = 1.5 sigma_ref: z_mean = 1.5 sqrt(5.05)
    q = np.tile([0.3, -0.5], (SPLIT + n, 1))
    tau = np.tile([4.0, 1.0], (SPLIT + n, 1))
    w = ResidualWindow(r, q, np.zeros_like(q), tau, split=SPLIT)
    assert isolator.isolate(w).fault_class is None
    step = isolator.isolate(w, averaged=True)
    assert step.features["z_residual"] == pytest.approx(1.5 * math.sqrt(5.05), rel=1e-9)
    assert step.fault_class is not None and step.joint == 1


def test_the_second_window_is_twice_the_first_and_needs_one():
    assert SECOND_WINDOW == 2
    assert [second_steps(d) for d in (1, 50, 73)] == [2, 100, 146]
    with pytest.raises(ValueError, match="needs >= 1 step after the detection, got 0"):
        second_steps(0)
