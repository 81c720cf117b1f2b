"""A scenario's [robot] table: the tool frame and locked joints reach every model of the run."""

from __future__ import annotations

import re

import numpy as np
import pinocchio as pin
import pytest

import fdi
from fdi.errors import ConfigError, RobotLoadError
from fdi.identify import identify
from fdi.scenario import RobotOptions

TABLE = {"name": "ur5", "tool_frame": "wrist_3_link", "locked": {"wrist_3_joint": 0.5}}


def _scenario(robot, duration: float = 0.2) -> fdi.Scenario:
    d = fdi.Scenario.load("ur5-nominal").ideal().to_dict()
    d.update(robot=robot, duration=duration)
    d.setdefault("diagnosis", {})["enabled"] = False
    return fdi.Scenario.from_dict(d)


def test_robot_table_round_trips_through_toml():
    s = _scenario(TABLE)
    assert s.robot == "ur5"
    assert s.robot_options == RobotOptions("wrist_3_link", (("wrist_3_joint", 0.5),))
    back = fdi.Scenario.from_toml(s.to_toml())
    assert back == s and back.to_dict()["robot"] == TABLE
    assert fdi.Scenario.load("ur5-nominal").to_dict()["robot"] == "ur5"


@pytest.mark.parametrize(
    ("table", "message"),
    [
        (
            {"name": "ur5", "tool": "x"},
            "robot.tool: unknown key 'tool'; valid: name, tool_frame, locked",
        ),
        ({"tool_frame": "x"}, "robot.name: the [robot] table needs a name"),
        (
            {"name": "ur5", "locked": {"wrist_3_joint": "up"}},
            "robot.locked.wrist_3_joint: expected a position",
        ),
        ({"name": "ur5", "locked": [1]}, "robot.locked: expected a table of joint = position"),
        (
            {"name": "ur5", "locked": {"j": float("nan")}},
            "robot.locked.j: must be a finite position",
        ),
    ],
)
def test_bad_robot_tables_name_the_key(table, message):
    with pytest.raises(ConfigError, match=re.escape(message)):
        _scenario(table)


def test_locked_joints_leave_the_model_at_their_position(ur5):
    robot = fdi.Robot.load("ur5", ee_frame="wrist_3_link", locked={"wrist_3_joint": 0.5})
    assert robot.nv == 5 and "wrist_3_joint" not in robot.joint_names
    full = ur5.model
    q0 = pin.neutral(full)
    q0[5] = 0.5
    ref = pin.buildReducedModel(full, [full.getJointId("wrist_3_joint")], q0)
    q = np.array([0.1, -1.2, 1.0, -0.4, 0.3])
    np.testing.assert_allclose(robot.mass_matrix(q), pin.crba(ref, ref.createData(), q), atol=1e-12)
    with pytest.raises(
        RobotLoadError,
        match="cannot lock joint 'gripper': it is not a moving joint; moving joints: shoulder_pan",
    ):
        fdi.Robot.load("ur5", locked={"gripper": 0.0})
    with pytest.raises(
        RobotLoadError, match=r"joint 'elbow' locked at 3, outside its limits \[-1.5708, 1.5708\]"
    ):
        fdi.Robot.load("arm2dof", locked={"elbow": 3.0})


def test_a_run_uses_the_tool_frame_and_the_reduced_arm(tmp_path):
    run = fdi.simulate(_scenario(TABLE), log_dir=tmp_path)
    assert run.q.shape == (200, 5)
    assert run.metadata["joint_names"] == [
        "shoulder_pan_joint",
        "shoulder_lift_joint",
        "elbow_joint",
        "wrist_1_joint",
        "wrist_2_joint",
    ]
    robot = fdi.Robot.load("ur5", ee_frame="wrist_3_link", locked={"wrist_3_joint": 0.5})
    np.testing.assert_array_equal(robot.end_effector_position(run.q), run.ee_pos)
    assert run.metrics["rmse_m"] < 1e-3
    # the log's scene is the reduced arm too: its /tf has no wrist-3 joint
    from fdi.robot_of_run import run_robot

    assert run_robot(fdi.load_run(run.path)).joint_names == robot.joint_names


def test_identify_fits_the_locked_arm_of_its_runs(tmp_path):
    run = fdi.simulate(_scenario(TABLE, duration=0.6), log_dir=tmp_path)  # 0.2 s margins
    model = identify([fdi.load_run(run.path)])
    from fdi.robot_of_run import run_robot

    arm = run_robot(fdi.load_run(run.path))
    assert model.joint_names == arm.joint_names and len(model.inertial) == 5
    assert model.to_robot(arm).nv == 5
    with pytest.raises(ConfigError, match="pass base=, the robot the model was fitted on"):
        model.to_robot()
