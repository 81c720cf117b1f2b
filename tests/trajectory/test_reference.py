from __future__ import annotations

import math

import numpy as np
import pinocchio as pin
import pytest
from paper_path import PAPER_OMEGA, PAPER_PERIOD, paper_ellipse, paper_timing

from fdi.errors import ConfigError, UnreachableTarget
from fdi.kinematics import Elbow
from fdi.robot import Robot
from fdi.trajectory import (
    CartesianOffset,
    Ellipse,
    JointReference,
    Line,
    NativeTiming,
    ProfileTiming,
    SCurve,
    Trapezoidal,
    finite_difference,
    plan_joint_reference,
)

DT = 1e-3


@pytest.fixture(scope="module", params=list(Elbow))
def seed_ref(request: pytest.FixtureRequest, arm2dof: Robot) -> JointReference:
    return plan_joint_reference(arm2dof, paper_ellipse(), paper_timing(), elbow=request.param)


def test_seed_reference_samples_eq20(seed_ref: JointReference, arm2dof: Robot) -> None:
    assert PAPER_PERIOD == pytest.approx(8.0)
    assert seed_ref.t.shape == (8001,) and seed_ref.q.shape == (8001, 2)
    assert seed_ref.t[1] - seed_ref.t[0] == pytest.approx(DT)
    t = seed_ref.t
    np.testing.assert_allclose(seed_ref.x[:, 0], 0.3 * np.cos(PAPER_OMEGA * t), atol=1e-15)
    np.testing.assert_allclose(seed_ref.x[:, 2], 0.7 * np.sin(PAPER_OMEGA * t), atol=1e-15)
    # the joints reach the reference: FK(q) = x
    fk = arm2dof.end_effector_position(seed_ref.q)
    np.testing.assert_allclose(fk, seed_ref.x, atol=1e-12)
    assert "planar 2R analytic IK" in seed_ref.notes[0]


def test_seed_reference_is_unwrapped(seed_ref: JointReference) -> None:
    # continuous in time: no 2 pi jumps, the shoulder turns exactly once over the period
    assert np.max(np.abs(np.diff(seed_ref.q, axis=0))) < 2e-3
    np.testing.assert_allclose(seed_ref.q[-1] - seed_ref.q[0], [2 * math.pi, 0.0], atol=1e-9)
    assert np.ptp(seed_ref.q[:, 0]) == pytest.approx(2 * math.pi, abs=1e-9)


def test_seed_rates_against_finite_differences(seed_ref: JointReference, arm2dof: Robot) -> None:
    # analytic qd = J^-1 xd, qdd = J^-1 (xdd - Jdot qd) against 4th-order differences of q
    qd_fd, qdd_fd = finite_difference(seed_ref.q, DT)
    np.testing.assert_allclose(seed_ref.qd, qd_fd, atol=1e-9)
    np.testing.assert_allclose(seed_ref.qdd, qdd_fd, atol=1e-6)
    # and against plain central differences, to their O(dt^2) accuracy
    central = (seed_ref.q[2:] - seed_ref.q[:-2]) / (2 * DT)
    np.testing.assert_allclose(seed_ref.qd[1:-1], central, atol=5e-6)
    # J(q) qd = xd with the robot's own Jacobian
    jac = arm2dof.jacobian(seed_ref.q[::500])[:, :3, :]
    np.testing.assert_allclose(
        np.einsum("bij,bj->bi", jac, seed_ref.qd[::500]), seed_ref.xd[::500], atol=1e-12
    )


def test_branches_mirror_each_other(arm2dof: Robot) -> None:
    up = plan_joint_reference(arm2dof, paper_ellipse(), paper_timing(), elbow=Elbow.UP)
    down = plan_joint_reference(arm2dof, paper_ellipse(), paper_timing(), elbow=Elbow.DOWN)
    assert np.all(up.q[:, 1] <= 0) and np.all(down.q[:, 1] >= 0)
    np.testing.assert_allclose(up.q[:, 1], -down.q[:, 1], atol=1e-12)
    assert up.branch is Elbow.UP and down.branch is Elbow.DOWN


def test_reference_arrays_are_read_only(seed_ref: JointReference) -> None:
    with pytest.raises(ValueError):
        seed_ref.q[0, 0] = 1.0


def test_reference_offset_step_on_x(arm2dof: Robot) -> None:
    nominal = plan_joint_reference(arm2dof, paper_ellipse(), paper_timing(), duration=0.5)
    step = CartesianOffset(t_start=0.15, vector=(0.01, 0.0, 0.0))
    ref = plan_joint_reference(arm2dof, paper_ellipse(), paper_timing(), duration=0.5, offset=step)
    k = 150  # t = 150 ms
    assert ref.t[k] == pytest.approx(0.15)
    np.testing.assert_array_equal(ref.q[:k], nominal.q[:k])
    np.testing.assert_allclose(ref.x[k:] - nominal.x[k:], [[0.01, 0.0, 0.0]] * (ref.n - k))
    np.testing.assert_allclose(ref.x_nominal, nominal.x, atol=1e-15)
    np.testing.assert_allclose(arm2dof.end_effector_position(ref.q), ref.x, atol=1e-12)
    assert np.all(np.abs(ref.q[k] - nominal.q[k]) > 1e-3)  # the joints step
    assert "Cartesian offset (0.01, 0.0, 0.0) m for 0.15 <= t < inf s" in ref.notes
    # a bounded window returns to the nominal reference
    window = CartesianOffset(0.15, 0.25, (0.01, 0, 0))
    pulse = plan_joint_reference(
        arm2dof, paper_ellipse(), paper_timing(), duration=0.5, offset=window
    )
    np.testing.assert_allclose(pulse.q[250:], nominal.q[250:], atol=1e-12)


def test_profile_timing_on_the_ellipse(arm2dof: Robot) -> None:
    path = Ellipse((0.0, 0.0, 0.0), 0.3, 0.7)
    prof = Trapezoidal(path.length, 0.4, 1.0)
    ref = plan_joint_reference(arm2dof, path, ProfileTiming(prof), duration=prof.duration + 0.2)
    assert ref.n == math.ceil((prof.duration + 0.2) / DT - 1e-9) + 1
    # |xd| = sd (unit tangent), back at the start at the end, at rest after T
    np.testing.assert_allclose(np.linalg.norm(ref.xd, axis=1), prof.sd(ref.t), atol=1e-12)
    np.testing.assert_allclose(ref.x[-1], [0.3, 0.0, 0.0], atol=1e-9)
    after = ref.t > prof.duration
    np.testing.assert_allclose(ref.qd[after], 0.0, atol=1e-12)
    # away from the profile's acceleration jumps, qd and qdd match differences of q
    qd_fd, qdd_fd = finite_difference(ref.q, DT)
    kinks = np.array([prof.t_acc, prof.duration - prof.t_acc, prof.duration])
    smooth = np.min(np.abs(ref.t[:, None] - kinks), axis=1) > 3 * DT
    np.testing.assert_allclose(ref.qd[smooth], qd_fd[smooth], atol=1e-9)
    np.testing.assert_allclose(ref.qdd[smooth], qdd_fd[smooth], atol=1e-5)


def test_unreachable_sample_names_its_time(arm2dof: Robot) -> None:
    too_tall = Ellipse((0.0, 0.0, 0.0), 0.3, 0.9)
    with pytest.raises(UnreachableTarget) as info:
        plan_joint_reference(arm2dof, too_tall, NativeTiming(math.pi / 4))
    msg = str(info.value)
    # r = 0.8 first passed at theta with 0.09 cos^2 + 0.81 sin^2 = 0.64
    theta = math.asin(math.sqrt((0.64 - 0.09) / 0.72))
    k = math.ceil(theta / (math.pi / 4) / DT)
    assert f"at index {k} (t = {k * DT:.6g} s)" in msg
    assert "outside the reachable annulus [|l1 - l2|, l1 + l2] = [0.2, 0.8] m" in msg


def test_timing_mismatches() -> None:
    line = Line((0.5, 0.0, 0.0), (0.6, 0.0, 0.1))
    with pytest.raises(ConfigError, match="native timing runs an Ellipse or Circle"):
        NativeTiming(1.0).duration(line)
    with pytest.raises(ConfigError, match="exceeds the length 0.141421 m of the open Line"):
        ProfileTiming(Trapezoidal(1.0, 1.0, 1.0)).duration(line)
    with pytest.raises(ConfigError, match="omega must be finite and nonzero"):
        NativeTiming(0.0)


def test_numeric_ik_reference_on_ur5(ur5: Robot) -> None:
    q_start = np.array([0.0, -1.2, 1.5, -0.3, -1.57, 0.0])
    x0 = ur5.end_effector_position(q_start)
    line = Line(tuple(x0), tuple(x0 + np.array([0.05, 0.08, -0.04])))
    prof = SCurve(line.length, 0.4, 2.0, 20.0)
    ref = plan_joint_reference(ur5, line, ProfileTiming(prof), q0=q_start)
    assert ref.branch is None and "finite differences" in ref.notes[0]
    np.testing.assert_allclose(ref.q[0], q_start, atol=1e-9)
    np.testing.assert_allclose(ur5.end_effector_position(ref.q), ref.x, atol=1e-11)
    # J qd = xd and J qdd + Jdot qd = xdd (Pinocchio's classical frame acceleration), to the
    # accuracy of the 4th-order differences (the last samples' stencils straddle the jerk jump)
    data = ur5.model.createData()
    for k in range(0, ref.n - 3, 37):
        jac = ur5.jacobian(ref.q[k])[:3]
        np.testing.assert_allclose(jac @ ref.qd[k], ref.xd[k], atol=2e-6)
        pin.forwardKinematics(ur5.model, data, ref.q[k], ref.qd[k], ref.qdd[k])
        acc = pin.getFrameClassicalAcceleration(
            ur5.model, data, ur5.ee_frame_id, pin.LOCAL_WORLD_ALIGNED
        ).linear
        np.testing.assert_allclose(acc, ref.xdd[k], atol=1e-5)


def test_numeric_ik_offset_is_differentiated_per_stretch(ur5: Robot) -> None:
    q_start = np.array([0.0, -1.2, 1.5, -0.3, -1.57, 0.0])
    x0 = ur5.end_effector_position(q_start)
    line = Line(tuple(x0), tuple(x0 + np.array([0.0, 0.05, 0.0])))
    prof = Trapezoidal(line.length, 0.2, 1.0)
    step = CartesianOffset(0.1, vector=(0.01, 0.0, 0.0))
    ref = plan_joint_reference(
        ur5, line, ProfileTiming(prof), duration=0.2, offset=step, q0=q_start
    )
    np.testing.assert_allclose(ur5.end_effector_position(ref.q), ref.x, atol=1e-11)
    # no velocity spike at the step: qd stays the resolved rate of xd on each side
    for k in (98, 99, 100, 101, 102):
        jac = ur5.jacobian(ref.q[k])[:3]
        np.testing.assert_allclose(jac @ ref.qd[k], ref.xd[k], atol=1e-6)


def test_numeric_ik_failure_names_the_sample(ur5: Robot) -> None:
    line = Line((0.4, 0.1, 0.4), (1.6, 0.1, 0.4))
    with pytest.raises(UnreachableTarget, match=r"^sample \d+ \(t = [0-9.]+ s\): ik_dls: target"):
        plan_joint_reference(ur5, line, ProfileTiming(Trapezoidal(line.length, 2.0, 20.0)))
