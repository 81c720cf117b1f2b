from __future__ import annotations

import math

import numpy as np
import pinocchio as pin
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from fdi.errors import RobotLoadError, UnreachableTarget
from fdi.kinematics import (
    Elbow,
    Planar2R,
    arm_reach,
    fk_2r,
    ik_2r,
    ik_dls,
    jacobian_2r,
    joint_rates_2r,
)
from fdi.robot import Robot

L1, L2 = 0.5, 0.3


# reachable points strictly inside the annulus, away from the two singular circles
reachable = st.tuples(
    st.floats(abs(L1 - L2) + 1e-4, L1 + L2 - 1e-4),
    st.floats(-math.pi, math.pi),
)


@settings(max_examples=200, deadline=None)
@given(reachable, st.sampled_from(list(Elbow)))
def test_ik_fk_round_trip(polar: tuple[float, float], elbow: Elbow) -> None:
    r, phi = polar
    xy = np.array([r * math.cos(phi), r * math.sin(phi)])
    q = ik_2r(xy, L1, L2, elbow)
    np.testing.assert_allclose(fk_2r(q, L1, L2), xy, atol=1e-12)
    # branch sign: DOWN has q2 >= 0, UP has q2 <= 0
    assert (q[1] >= 0) if elbow is Elbow.DOWN else (q[1] <= 0)


@settings(max_examples=50, deadline=None)
@given(st.floats(-math.pi, math.pi), st.floats(0.05, math.pi - 0.05))
def test_fk_ik_recovers_joint_angles(q1: float, q2_abs: float) -> None:
    for elbow, q2 in ((Elbow.DOWN, q2_abs), (Elbow.UP, -q2_abs)):
        xy = fk_2r([q1, q2], L1, L2)
        q = ik_2r(xy, L1, L2, elbow)
        # q1 equal modulo 2 pi, q2 exactly
        assert math.isclose(math.remainder(q[0] - q1, 2 * math.pi), 0.0, abs_tol=1e-9)
        assert q[1] == pytest.approx(q2, abs=1e-9)


def test_ik_corrected_equations_at_the_seed_point() -> None:
    # (0.3, 0): cos a3 = (0.25 + 0.09 - 0.09) / 0.3, q2 = pi - a3 = 146.44 deg
    q = ik_2r([0.3, 0.0], L1, L2, Elbow.DOWN)
    assert math.degrees(q[1]) == pytest.approx(180 - math.degrees(math.acos(0.25 / 0.3)))
    assert math.degrees(q[1]) == pytest.approx(146.4427, abs=1e-4)
    # cos a1 = (0.25 + 0.09 - 0.09) / (2 * 0.3 * 0.5); q1 = a2 - a1 with a2 = 0
    assert q[0] == pytest.approx(-math.acos(0.25 / 0.3))
    up = ik_2r([0.3, 0.0], L1, L2, Elbow.UP)
    np.testing.assert_allclose(up, -q)


def test_ik_vectorised_over_batches() -> None:
    rng = np.random.default_rng(0)
    r = rng.uniform(0.21, 0.79, (4, 5))
    phi = rng.uniform(-np.pi, np.pi, (4, 5))
    xy = np.stack([r * np.cos(phi), r * np.sin(phi)], -1)
    q = ik_2r(xy, L1, L2, Elbow.UP)
    assert q.shape == (4, 5, 2)
    np.testing.assert_allclose(fk_2r(q, L1, L2), xy, atol=1e-12)


def test_boundary_points_are_reachable() -> None:
    # straight and folded arm, exactly (the sines come from Heron's area, not 1 - cos^2)
    np.testing.assert_allclose(ik_2r([0.8, 0.0], L1, L2), [0.0, 0.0], atol=1e-15)
    folded = ik_2r([0.0, -0.2], L1, L2, Elbow.DOWN)
    np.testing.assert_allclose(folded, [-np.pi / 2, np.pi], atol=1e-15)
    for p in ([0.0, 0.2], [-0.8, 0.0], [0.8 * np.cos(1.0), 0.8 * np.sin(1.0)]):
        np.testing.assert_allclose(fk_2r(ik_2r(p, L1, L2), L1, L2), p, atol=1e-15)
    # l1 = l2: the base itself is reachable, folded, with any q1
    np.testing.assert_allclose(fk_2r(ik_2r([0.0, 0.0], 0.4, 0.4), 0.4, 0.4), [0, 0], atol=1e-15)


def test_unreachable_single_point_message() -> None:
    with pytest.raises(UnreachableTarget) as info:
        ik_2r([0.9, 0.0], L1, L2)
    msg = str(info.value)
    assert "target (x, y) = (0.9, 0) m is at r = 0.9 m" in msg
    assert "[|l1 - l2|, l1 + l2] = [0.2, 0.8] m" in msg
    assert isinstance(info.value, ValueError)


def test_unreachable_array_names_first_index_and_time() -> None:
    xy = np.array([[0.5, 0.0], [0.1, 0.0], [0.0, 0.9], [0.05, 0.0]])
    with pytest.raises(UnreachableTarget) as info:
        ik_2r(xy, L1, L2, times=[0.0, 0.001, 0.002, 0.003])
    msg = str(info.value)
    assert "target (x, y) = (0.1, 0) m at index 1 (t = 0.001 s) is at r = 0.1 m" in msg
    assert "3 of 4 targets are unreachable" in msg


def test_jacobian_and_rates_against_finite_differences() -> None:
    q = np.array([0.4, 1.1])
    h = 1e-6
    num = np.stack(
        [(fk_2r(q + h * e, L1, L2) - fk_2r(q - h * e, L1, L2)) / (2 * h) for e in np.eye(2)], -1
    )
    np.testing.assert_allclose(jacobian_2r(q, L1, L2), num, atol=1e-9)
    assert np.linalg.det(jacobian_2r(q, L1, L2)) == pytest.approx(L1 * L2 * math.sin(1.1))
    # a joint motion q(t) = q + w t + alpha t^2 / 2 gives the tip's xd, xdd; invert it
    w, alpha = np.array([0.3, -0.7]), np.array([1.5, 0.2])

    def tip(t: float) -> np.ndarray:
        return fk_2r(q + w * t + alpha * t * t / 2, L1, L2)

    h = 1e-4
    xd = (tip(h) - tip(-h)) / (2 * h)
    xdd = (tip(h) - 2 * tip(0) + tip(-h)) / h**2
    qd, qdd = joint_rates_2r(q, xd, xdd, L1, L2)
    np.testing.assert_allclose(qd, w, atol=1e-7)
    np.testing.assert_allclose(qdd, alpha, atol=1e-5)


def test_rates_raise_at_the_elbow_singularity() -> None:
    with pytest.raises(UnreachableTarget, match="elbow singularity"):
        joint_rates_2r([0.2, 0.0], [0.0, 0.1], [0.0, 0.0], L1, L2)


def test_planar_2r_read_from_arm2dof(arm2dof: Robot) -> None:
    arm = Planar2R.from_robot(arm2dof)
    assert arm.l1 == pytest.approx(0.5, abs=1e-12)
    assert arm.l2 == pytest.approx(0.3, abs=1e-12)
    np.testing.assert_allclose(arm.origin, 0.0, atol=1e-12)
    np.testing.assert_allclose(arm.x_axis, [1, 0, 0], atol=1e-12)
    # plane y is world +z: positive angles turn from +x toward +z
    np.testing.assert_allclose(arm.y_axis, [0, 0, 1], atol=1e-12)
    assert arm.elbow_offset == pytest.approx(0.0, abs=1e-12)
    rng = np.random.default_rng(1)
    q = rng.uniform(-2.0, 2.0, (20, 2))
    np.testing.assert_allclose(arm.fk(q), arm2dof.end_effector_position(q), atol=1e-12)
    p = arm2dof.end_effector_position(q)
    for elbow in Elbow:
        np.testing.assert_allclose(arm2dof.end_effector_position(arm.ik(p, elbow)), p, atol=1e-12)


def test_planar_2r_off_plane_target(arm2dof: Robot) -> None:
    arm = Planar2R.from_robot(arm2dof)
    with pytest.raises(UnreachableTarget, match=r"is -0\.1 m off the plane of the planar 2R"):
        arm.ik([0.5, 0.1, 0.0])


def test_ur5_is_not_a_planar_2r(ur5: Robot) -> None:
    assert Planar2R.of(ur5) is None
    with pytest.raises(RobotLoadError, match="is not a planar 2R: it has nq = 6"):
        Planar2R.from_robot(ur5)


@pytest.mark.parametrize(
    "q_true", [[0.3, -1.2, 1.5, -0.4, -1.4, 0.2], [-0.8, -1.8, 1.0, 0.6, 1.2, -0.5]]
)
def test_ik_dls_ur5_reaches_fk_points(ur5: Robot, q_true: list[float]) -> None:
    target = ur5.end_effector_position(np.array(q_true))
    q = ik_dls(ur5, target, np.zeros(6), tol=1e-10)
    assert np.linalg.norm(ur5.end_effector_position(q) - target) <= 1e-10
    assert np.all(q >= ur5.q_min) and np.all(q <= ur5.q_max)


def test_ik_dls_arm2dof_matches_analytic_branch(arm2dof: Robot) -> None:
    target = np.array([0.6, 0.0, 0.3])
    arm = Planar2R.from_robot(arm2dof)
    # warm starts on either side of the straight arm converge to the two branches
    q_down = ik_dls(arm2dof, target, [0.1, 0.5])
    q_up = ik_dls(arm2dof, target, [0.1, -0.5])
    np.testing.assert_allclose(q_down, arm.ik(target, Elbow.DOWN), atol=1e-9)
    np.testing.assert_allclose(q_up, arm.ik(target, Elbow.UP), atol=1e-9)


def test_ik_dls_out_of_reach_message(ur5: Robot) -> None:
    base, reach = arm_reach(ur5)
    assert reach == pytest.approx(1.2405, abs=1e-3)  # upper bound of the UR5's 0.85 m reach
    with pytest.raises(UnreachableTarget) as info:
        ik_dls(ur5, [2.0, 0.0, 0.0], np.zeros(6))
    msg = str(info.value)
    assert msg.startswith("ik_dls: target (2, 0, 0) m not reached by 'ur5' (frame 'tool0'): ")
    assert "residual" in msg and f"the arm reaches at most {reach:.4g} m" in msg
    assert f"from the first joint at ({base[0]:.6g}, {base[1]:.6g}, {base[2]:.6g})" in msg


def test_ik_dls_respects_joint_limits(arm2dof: Robot) -> None:
    # r = 0.5385 m needs |q2| = 100.5 deg > the 90 deg elbow limit: stuck at the limit
    with pytest.raises(UnreachableTarget, match="joints at a limit: elbow"):
        ik_dls(arm2dof, [0.5, 0.0, 0.2], [0.1, 0.5])


def test_planar_2r_with_offset_elbow_and_flipped_axis() -> None:
    # a 2R whose forearm is bent 0.3 rad at q = 0 and whose elbow axis is reversed
    model = pin.Model()
    j1 = model.addJoint(0, pin.JointModelRZ(), pin.SE3(np.eye(3), np.array([0.1, 0.2, 0.3])), "j1")
    rot = pin.utils.rotate("x", math.pi)  # elbow axis along -z
    j2 = model.addJoint(j1, pin.JointModelRZ(), pin.SE3(rot, np.array([0.4, 0.0, 0.0])), "j2")
    tip = pin.SE3(np.eye(3), np.array([0.25 * math.cos(0.3), -0.25 * math.sin(0.3), 0.05]))
    model.addFrame(pin.Frame("tip", j2, 0, tip, pin.FrameType.OP_FRAME))
    for j in (j1, j2):
        model.appendBodyToJoint(j, pin.Inertia.FromBox(1.0, 0.3, 0.05, 0.05), pin.SE3.Identity())
    model.lowerPositionLimit = np.full(2, -math.pi)
    model.upperPositionLimit = np.full(2, math.pi)
    arm = Planar2R.from_robot(Robot(model, ee_frame="tip", name="bent"))
    assert (arm.l1, arm.l2, arm.sign2) == pytest.approx((0.4, 0.25, -1.0))
    assert arm.elbow_offset == pytest.approx(0.3)
    data = model.createData()
    for q in ([0.2, 0.4], [-1.0, 1.3], [2.0, -0.7]):
        pin.framesForwardKinematics(model, data, np.array(q))
        p = data.oMf[model.getFrameId("tip")].translation
        np.testing.assert_allclose(arm.fk(q), p, atol=1e-12)
        branch = Elbow.DOWN if arm.to_geometric(q)[1] % (2 * math.pi) < math.pi else Elbow.UP
        q_ik = arm.ik(p, branch)
        assert math.remainder(q_ik[1] - q[1], 2 * math.pi) == pytest.approx(0.0, abs=1e-9)
