from __future__ import annotations

import math

import numpy as np
import pytest
from paper_path import (
    FEASIBLE_CENTER,
    PAPER_ELBOW,
    PAPER_OMEGA,
    paper_ellipse,
    paper_feasible_ellipse,
    paper_timing,
)

from fdi.errors import ConfigError, LimitViolation
from fdi.kinematics import Elbow
from fdi.robot import Robot
from fdi.trajectory import (
    JointReference,
    LimitKind,
    check_limits,
    plan_joint_reference,
    require_within_limits,
)


@pytest.fixture(scope="module")
def seed_ref(arm2dof: Robot) -> JointReference:
    return plan_joint_reference(arm2dof, paper_ellipse(), paper_timing(), elbow=Elbow.UP)


@pytest.fixture(scope="module")
def feasible_ref(arm2dof: Robot) -> JointReference:
    return plan_joint_reference(
        arm2dof, paper_feasible_ellipse(), paper_timing(), elbow=PAPER_ELBOW
    )


def test_arm2dof_limits_are_the_papers(arm2dof: Robot) -> None:
    np.testing.assert_allclose(np.degrees(arm2dof.q_max), [120.0, 90.0], atol=1e-4)
    np.testing.assert_allclose(np.degrees(arm2dof.q_min), [-120.0, -90.0], atol=1e-4)
    np.testing.assert_allclose(np.degrees(arm2dof.v_max), [30.0, 30.0], atol=1e-4)


def test_seed_ellipse_needs_what_the_notes_predict(seed_ref: JointReference) -> None:
    q, qd = np.degrees(seed_ref.q), np.degrees(seed_ref.qd)
    # elbow to 146.44 deg (cos q2 = -0.8333 at the point (0.3, 0), r = 0.3 m)
    assert np.max(np.abs(q[:, 1])) == pytest.approx(180 - math.degrees(math.acos(0.25 / 0.3)))
    assert np.max(np.abs(q[:, 1])) == pytest.approx(146.0, abs=0.5)
    # shoulder through a full turn
    assert np.ptp(q[:, 0]) == pytest.approx(360.0, abs=1e-6)
    # peak speeds 108 deg/s and 62 deg/s (to 0.5 deg/s)
    assert np.max(np.abs(qd[:, 0])) == pytest.approx(108.0, abs=0.5)
    assert np.max(np.abs(qd[:, 1])) == pytest.approx(62.0, abs=0.5)


def test_seed_ellipse_violations(arm2dof: Robot, seed_ref: JointReference) -> None:
    records = check_limits(arm2dof, seed_ref)
    found = {(r.joint, r.kind) for r in records}
    assert found == {
        (1, LimitKind.POSITION),
        (2, LimitKind.POSITION),
        (1, LimitKind.VELOCITY),
        (2, LimitKind.VELOCITY),
    }
    by = {(r.name, r.kind.value): r for r in records}
    elbow = by["elbow", "position"]
    # elbow up: q2 <= 0; out of [-90, 90] deg from the start (the point (0.3, 0))
    assert elbow.t_start == 0.0
    assert math.degrees(elbow.limit) == pytest.approx(-90.0, abs=1e-4)
    assert math.degrees(elbow.peak) == pytest.approx(-146.4427, abs=1e-3)
    assert math.degrees(elbow.excess) == pytest.approx(56.4427, abs=1e-3)
    assert elbow.excess == pytest.approx(abs(elbow.peak - elbow.limit), abs=1e-15)
    # it is back inside near (0, +-0.7) and out again near (-0.3, 0): 2 stretches plus the
    # one that closes the period
    assert elbow.intervals == 3
    shoulder = by["shoulder", "position"]
    assert math.degrees(shoulder.limit) == pytest.approx(120.0, abs=1e-4)
    assert math.degrees(shoulder.peak) == pytest.approx(33.5573 + 360.0, abs=1e-3)
    # q1 = 120 deg is first passed where the arm's direction crosses it
    assert 0.0 < shoulder.t_start < 4.0 and shoulder.t_end == pytest.approx(8.0)
    k = int(round(shoulder.t_start / 1e-3))
    assert seed_ref.q[k - 1, 0] <= arm2dof.q_max[0] < seed_ref.q[k, 0]
    speed = by["shoulder", "velocity"]
    assert math.degrees(abs(speed.peak)) == pytest.approx(108.28, abs=0.01)
    assert math.degrees(speed.excess) == pytest.approx(108.28 - 30.0, abs=0.01)
    assert math.degrees(abs(by["elbow", "velocity"].peak)) == pytest.approx(61.63, abs=0.01)


def test_require_within_limits_message(arm2dof: Robot, seed_ref: JointReference) -> None:
    with pytest.raises(LimitViolation) as info:
        require_within_limits(arm2dof, seed_ref)
    err = info.value
    assert isinstance(err, ValueError)
    assert len(err.violations) == 4
    msg = str(err)
    assert msg.startswith("the reference for 'arm2dof' leaves 4 joint limit(s):")
    assert ("joint elbow leaves its position limit from t = 0 s to t = 8 s in 3 stretches") in msg
    assert "peak -146.44 deg against the limit -90.00 deg, exceeding it by 56.44 deg" in msg
    assert "joint shoulder leaves its velocity limit" in msg
    assert "exceeding it by 78.28 deg/s (1.366 rad/s)" in msg


def test_check_options(arm2dof: Robot, seed_ref: JointReference) -> None:
    kinds = {r.kind for r in check_limits(arm2dof, seed_ref, velocity=False)}
    assert kinds == {LimitKind.POSITION}
    assert check_limits(arm2dof, seed_ref, position=False, velocity_fraction=4.0) == []
    with pytest.raises(ConfigError, match="velocity_fraction must be positive"):
        check_limits(arm2dof, seed_ref, velocity_fraction=0.0)


def test_feasible_variant_keeps_the_papers_character(feasible_ref: JointReference) -> None:
    path = paper_feasible_ellipse()
    assert (path.a, path.b) == pytest.approx((0.075, 0.175))
    assert path.a / path.b == pytest.approx(0.3 / 0.7)
    assert path.center == pytest.approx((FEASIBLE_CENTER[0], 0.0, FEASIBLE_CENTER[1]))
    assert feasible_ref.t[-1] == pytest.approx(2 * math.pi / PAPER_OMEGA)
    r = np.linalg.norm(feasible_ref.x, axis=1)
    assert r.min() == pytest.approx(0.625) and r.max() == pytest.approx(0.775)


def test_feasible_variant_within_limits_with_margin(
    arm2dof: Robot, feasible_ref: JointReference
) -> None:
    # 80 % of the speed limit and 5 deg clear of every position limit
    require_within_limits(
        arm2dof, feasible_ref, velocity_fraction=0.8, position_margin=math.radians(5.0)
    )
    q, qd = np.degrees(feasible_ref.q), np.degrees(np.abs(feasible_ref.qd))
    np.testing.assert_allclose(q.min(0), [3.50, -80.28], atol=0.01)
    np.testing.assert_allclose(q.max(0), [36.75, -29.69], atol=0.01)
    np.testing.assert_allclose(qd.max(0), [13.87, 19.94], atol=0.01)
