"""The UR5 default's calibration motions: the task's joint ranges, and slow velocity reversals."""

from __future__ import annotations

import numpy as np
import pytest

import fdi
from fdi.sim.plan import plan_reference
from fdi.sim.prepare import RobotCache
from fdi.sim.training import training_motions

pytestmark = pytest.mark.slow  # plans four 10 s UR5 references by inverse kinematics

#: Joints of the UR5, in joint-space order.
ELBOW, SHOULDER_LIFT, WRIST_3 = 2, 1, 5


def _references(s: fdi.Scenario) -> dict[str, np.ndarray]:
    """Each calibration motion's planned joint reference: positions, velocities, accelerations."""
    robots = RobotCache()
    out = {}
    for name, m in training_motions(s, robots).items():
        ref = m.plan or plan_reference(m.scenario, robots(s.robot, options=s.robot_options))
        out[name] = (ref.q, ref.qd, ref.qdd)
    return out


def _slowest_reversal(v: np.ndarray, a: np.ndarray, after: int) -> float:
    """The smallest |q̈| at a sign change of ``v`` from sample ``after`` on, rad/s² (inf: none)."""
    k = np.nonzero(np.diff(np.sign(v[after:])) != 0)[0] + after
    return float(np.min(np.abs(a[k]))) if k.size else float("inf")


@pytest.fixture(scope="module")
def ur5() -> tuple[fdi.Scenario, dict[str, np.ndarray]]:
    s = fdi.Scenario.load("ur5-nominal")
    return s, _references(s)


def test_the_thresholds_are_calibrated_on_three_task_derived_motions(ur5):
    s, refs = ur5
    assert s.diagnosis.calibration_motions == "training"
    assert list(refs) == ["task", "speed", "rest_to_rest"]  # no Fourier excitation
    assert s.diagnosis.training.speed == 0.5


def test_calibration_motions_stay_within_the_task_joint_ranges(ur5):
    # every motion follows the task's path: within 1 mrad of the task's range on every joint,
    # and wrist 3, which the task never turns, is not turned (the excitation turns it 0.8 rad)
    _, refs = ur5
    q_task = refs["task"][0]
    lo, hi = q_task.min(axis=0), q_task.max(axis=0)
    for name, (q, _, _) in refs.items():
        assert np.all(q.min(axis=0) >= lo - 1e-3), name
        assert np.all(q.max(axis=0) <= hi + 1e-3), name
        assert np.ptp(q[:, WRIST_3]) < 1e-3, name
    # and together they cover it: the half-rate copy covers at least 60 % of each moving joint's
    # range, the rest-to-rest copy 95 %
    moving = np.ptp(q_task, axis=0) > 0.01
    for name, share in (("speed", 0.6), ("rest_to_rest", 0.95)):
        q = refs[name][0]
        assert np.all(np.ptp(q, axis=0)[moving] >= share * np.ptp(q_task, axis=0)[moving]), name


def test_the_half_rate_copy_reverses_elbow_and_shoulder_slower_than_the_task(ur5):
    # once the detectors watch (1 s), the task reverses its elbow at 0.20 rad/s² at the
    # slowest; the `region` family at 0.108; the half-rate copy at 0.051 (0.25 x the task's
    # 0.203 at the reversal it keeps), and the shoulder lift at 0.037 (task 0.145)
    s, refs = ur5
    watch = int(round(s.diagnosis.adaptation.settle / s.dt))
    _, v_task, a_task = refs["task"]
    _, v_half, a_half = refs["speed"]
    assert _slowest_reversal(v_task[:, ELBOW], a_task[:, ELBOW], watch) == pytest.approx(
        0.203, abs=0.005
    )
    assert _slowest_reversal(v_half[:, ELBOW], a_half[:, ELBOW], watch) == pytest.approx(
        0.051, abs=0.003
    )
    assert _slowest_reversal(
        v_half[:, SHOULDER_LIFT], a_half[:, SHOULDER_LIFT], watch
    ) == pytest.approx(0.037, abs=0.003)
