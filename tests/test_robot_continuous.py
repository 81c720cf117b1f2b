"""Continuous joints load with their angle as coordinate and Pinocchio's own dynamics."""

from __future__ import annotations

import re
from pathlib import Path

import numpy as np
import pinocchio as pin
import pytest

from fdi.errors import RobotLoadError
from fdi.robot import Robot

ARM = Path(__file__).resolve().parents[1] / "urdf" / "arm2dof.urdf"


@pytest.fixture(scope="module")
def kinova() -> Robot:
    return Robot.load("kinova")


def _cos_sin(model: pin.Model, ours: Robot, theta: np.ndarray) -> np.ndarray:
    """Pinocchio's configuration (cos, sin for a continuous joint) of the angles ``theta``."""
    q = np.empty(model.nq)
    for j in range(1, model.njoints):
        i_q, i_v = model.joints[j].idx_q, model.joints[j].idx_v
        angle = theta[ours.joint_names.index(model.names[j])]
        if model.joints[j].nq == 2:
            q[i_q : i_q + 2] = np.cos(angle), np.sin(angle)
        else:
            q[i_q] = angle
        assert i_v == ours.joint_names.index(model.names[j])
    return q


def test_kinova_has_three_continuous_joints_without_position_limits(kinova):
    assert kinova.nq == kinova.nv == 6
    assert kinova.ee_frame == "j2s6s200_end_effector"
    unlimited = [
        n
        for n, lo, hi in zip(kinova.joint_names, kinova.q_min, kinova.q_max, strict=True)
        if lo == -np.inf and hi == np.inf
    ]
    assert unlimited == ["j2s6s200_joint_1", "j2s6s200_joint_4", "j2s6s200_joint_6"]
    assert np.all(np.isfinite(kinova.q_min[[1, 2, 4]]))
    np.testing.assert_array_equal(kinova.effort_max, [40, 80, 40, 20, 20, 20])


def test_dynamics_equal_pinocchios_cos_sin_model(kinova):
    ref = pin.buildModelFromUrdf(str(kinova.urdf_path))
    assert ref.nq == 9 and ref.nv == 6
    data = ref.createData()
    rng = np.random.default_rng(4)
    for _ in range(5):
        # angles beyond one turn too: the coordinate is not wrapped
        theta = rng.uniform(-7.0, 7.0, 6)
        v, a, tau = rng.normal(size=(3, 6))
        q = _cos_sin(ref, kinova, theta)
        np.testing.assert_allclose(kinova.mass_matrix(theta), pin.crba(ref, data, q), atol=1e-12)
        np.testing.assert_allclose(
            kinova.inverse_dynamics(theta, v, a), pin.rnea(ref, data, q, v, a), atol=1e-10
        )
        np.testing.assert_allclose(
            kinova.forward_dynamics(theta, v, tau),
            pin.aba(ref, data, q, v, tau),
            rtol=1e-9,
            atol=1e-9,
        )
        pin.framesForwardKinematics(ref, data, q)
        tip = data.oMf[ref.getFrameId("j2s6s200_end_effector")].translation
        np.testing.assert_allclose(kinova.end_effector_position(theta), tip, atol=1e-12)


def test_a_continuous_joint_needs_effort_and_velocity_but_no_range(tmp_path):
    text = ARM.read_text()
    cont = text.replace(
        '<joint name="elbow" type="revolute">', '<joint name="elbow" type="continuous">'
    )
    path = tmp_path / "cont.urdf"
    path.write_text(cont)
    robot = Robot.load(path)
    assert robot.q_min[1] == -np.inf and robot.q_max[1] == np.inf
    assert robot.q_min[0] == pytest.approx(-2.094395)
    bad = cont.replace(
        '<limit lower="-1.570796" upper="1.570796" velocity="0.5235988" effort="90.59"/>',
        '<limit velocity="0.5235988"/>',
    )
    path.write_text(bad)
    with pytest.raises(
        RobotLoadError,
        match=re.escape("continuous joint 'elbow' needs <limit effort velocity>; missing: effort"),
    ):
        Robot.load(path)
