"""Isolation confidence: the margin over the nearest rival, low confidence, grouped scoring."""

from __future__ import annotations

import math

import numpy as np
import pytest

from fdi.analysis.confusion import same_group
from fdi.analysis.scoring_report import diagnosis_rows
from fdi.errors import ConfigError
from fdi.faults import FaultClass
from fdi.isolate import Isolator, IsolatorConfig, ResidualWindow, inconsistency
from fdi.isolate.confidence import MIN_MARGIN, margin, rivals
from fdi.observers import SensorNoise
from fdi.robot import Robot

DT = 0.001
S_Q, S_V = 2e-5, 1e-3  # rad, rad/s
NOISE = SensorNoise(position_std=S_Q, velocity_std=S_V)
A, S, E, M = (FaultClass.ACTUATOR, FaultClass.SENSOR, FaultClass.EXTERNAL, FaultClass.MODEL_CHANGE)


def test_rivals_leave_out_the_tied_pair_only() -> None:
    assert set(rivals(A)) == {S, M}
    assert set(rivals(E)) == {S, M}
    assert set(rivals(S)) == {A, E, M}
    assert set(rivals(M)) == {A, E, S}


def test_margin_of_the_worked_examples() -> None:
    # the module docstring's: the tie is no rival; a sensor against an actuator is
    assert margin({S: 0.1, A: 0.4, E: 0.4, M: 0.1}, A) == pytest.approx(0.3, abs=1e-12)
    assert margin({S: 0.45, A: 0.3, E: 0.15, M: 0.1}, S) == pytest.approx(0.15, abs=1e-12)
    assert margin({S: 0.45, A: 0.3, E: 0.15, M: 0.1}, S) < MIN_MARGIN


def _sensor_step_window(step: float, split: int = 100, n: int = 200) -> ResidualWindow:
    """An arm at rest, a position step on joint 2 from sample ``split + 1``, no residual."""
    q = np.tile([0.3, 0.5], (n, 1))
    q[split + 1 :, 1] += step
    z = np.zeros((n, 2))
    return ResidualWindow(residual=z, q=q, v=z, tau=z, split=split)


def test_sensor_signature_gives_the_hand_computed_confidence(arm2dof: Robot) -> None:
    # At rest and without residual, c_k = q_k - q_0 is the step from k = 101 on; its
    # smallest standard deviation is there: std = sqrt(2 s_q² + 100 dt² s_v²)
    # (w = 1: k - 1 + w² + (1 - w)² = k), so z_inc = step / std.
    split = 100
    std = math.sqrt(2 * S_Q**2 + (split + 1) * DT**2 * S_V**2)
    z = 12.0
    result = Isolator(arm2dof, DT, NOISE).isolate(_sensor_step_window(z * std, split))
    assert result.features["z_inconsistency"] == pytest.approx(z, rel=1e-9)
    # s_sens = (z / 8)^4 / (1 + (z / 8)^4); no torque (s_torq = 0): the rest 1 - s_sens
    # spread evenly, sensor = s_sens + (1 - s_sens) / 4, each other class (1 - s_sens) / 4
    s_sens = (z / 8.0) ** 4 / (1.0 + (z / 8.0) ** 4)  # 0.8351
    assert result.fault_class is S and result.joint == 2
    assert result.confidence == pytest.approx(s_sens + (1 - s_sens) / 4, abs=1e-9)  # 0.8763
    assert result.scores[A] == pytest.approx((1 - s_sens) / 4, abs=1e-9)
    assert result.margin == pytest.approx(s_sens, abs=1e-9)
    assert not result.low_confidence


def test_ambiguous_signature_is_reported_low_confidence(arm2dof: Robot) -> None:
    # A modest position step and, at once, a constant torque on the same joint: the
    # sensor and the torque explanations share the score.
    split, n = 100, 250
    rng = np.random.default_rng(5)
    std = math.sqrt(2 * S_Q**2 + (split + 1) * DT**2 * S_V**2)
    window = _sensor_step_window(7.0 * std, split, n)
    r = rng.normal(0.0, 0.05, (n, 2))
    r[split + 1 :, 1] += 0.5  # N·m, 10 sigma
    window = ResidualWindow(window.residual + r, window.q, window.v, window.tau, split=split)
    result = Isolator(arm2dof, DT, NOISE).isolate(window)
    best = result.fault_class
    assert best is not None
    rival = max(result.scores[c] for c in rivals(best))
    assert result.margin == pytest.approx(result.scores[best] - rival, abs=1e-12)
    assert result.margin < MIN_MARGIN
    assert result.low_confidence
    assert result.explanation.startswith("low confidence (margin ")
    # the same window with a level of 0 is a sure decision
    sure = Isolator(arm2dof, DT, NOISE, IsolatorConfig(min_margin=0.0)).isolate(window)
    assert (sure.fault_class, sure.margin, sure.low_confidence) == (best, result.margin, False)


def test_trapezoid_inconsistency_is_zero_on_a_continuous_plant() -> None:
    # q_k = q_{k-1} + dt (v_k + v_{k-1}) / 2, the trapezoid: w = 1/2 leaves nothing,
    # w = 1 leaves c_k = dt (v_k - v_0) / 2
    rng = np.random.default_rng(6)
    v = np.cumsum(rng.normal(0.0, 0.05, (100, 2)), axis=0)
    q = np.zeros((100, 2))
    for k in range(1, 100):
        q[k] = q[k - 1] + DT * 0.5 * (v[k] + v[k - 1])
    var_q, var_v = np.full(2, 1e-10), np.full(2, 1e-6)
    c, std = inconsistency(q, v, DT, var_q, var_v, velocity_weight=0.5)
    np.testing.assert_allclose(c, 0.0, atol=1e-14)
    # var = 2 var_q + dt² var_v ((k - 1) + 1/4 + 1/4) at k = 10
    np.testing.assert_allclose(std[10], math.sqrt(2e-10 + 9.5 * DT**2 * 1e-6))
    c1, _ = inconsistency(q, v, DT, var_q, var_v)
    np.testing.assert_allclose(c1, -0.5 * DT * (v - v[0]), atol=1e-14)


def test_continuous_plant_torque_step_is_no_sensor_fault_with_its_weight(arm2dof: Robot) -> None:
    # A constant torque on the elbow accelerates it: on a continuous (trapezoid) plant the
    # Euler inconsistency grows by dt dv / 2 and reads as a sensor fault; with w = 1/2 not.
    split, n = 100, 250
    rng = np.random.default_rng(7)
    acc = np.zeros((n, 2))
    acc[split + 1 :, 1] = 40.0  # rad/s², from the step
    v = np.cumsum(acc, axis=0) * DT
    q = np.zeros((n, 2))
    q[0] = [0.3, 0.5]
    for k in range(1, n):
        q[k] = q[k - 1] + DT * 0.5 * (v[k] + v[k - 1])
    q = q + rng.normal(0.0, S_Q, q.shape)
    vm = v + rng.normal(0.0, S_V, v.shape)
    r = rng.normal(0.0, 0.05, (n, 2))
    r[split + 1 :, 1] += 2.0  # N·m
    window = ResidualWindow(r, q, vm, np.zeros((n, 2)), split=split)
    euler = Isolator(arm2dof, DT, NOISE).isolate(window)
    trapezoid = Isolator(arm2dof, DT, NOISE, velocity_weight=0.5).isolate(window)
    assert euler.fault_class is S  # dt dv / 2 = 3 mrad of inconsistency at dv = 6 rad/s
    assert trapezoid.fault_class in (A, E) and trapezoid.joint == 2
    assert trapezoid.features["z_inconsistency"] < 4.0
    assert not trapezoid.low_confidence


def test_grouped_scoring_counts_the_tied_pairs_only() -> None:
    assert same_group("actuator", "external") and same_group("external", "actuator")
    assert same_group("external", "model_change")
    assert same_group("sensor", "sensor")
    assert not same_group("sensor", "actuator") and not same_group("actuator", "sensor")
    assert not same_group("actuator", "model_change")
    assert not same_group("actuator", None)


class _Run:
    joint_names = ("shoulder", "elbow")

    def __init__(self, low: bool) -> None:
        entry = dict(
            type="external_step", joint="elbow", onset=1.0, detected=True, in_time=True,
            delay=0.01, detector="cusum", isolated_class="actuator", isolated_joint="elbow",
            confidence=0.4321, low_confidence=low, class_correct=False, joint_correct=True,
        )  # fmt: skip
        self.metrics = {"diagnosis": [entry], "false_alarms": {"count": 0}}


def test_run_table_shows_low_confidence() -> None:
    (row,) = diagnosis_rows({"a": _Run(True)})
    assert row["confidence"] == "low 0.43"
    (row,) = diagnosis_rows({"a": _Run(False)})
    assert row["confidence"] == "0.43"


def test_bad_level() -> None:
    with pytest.raises(ConfigError, match="min_margin"):
        IsolatorConfig(min_margin=1.5)
    with pytest.raises(ConfigError, match="velocity_weight"):
        Isolator(Robot.load("arm2dof"), DT, NOISE, velocity_weight=2.0)
