"""Commanded effort read beside the joint states: JointTrajectoryControllerState,
DynamicJointState and a second JointState topic (bags written with mcap-ros2-support)."""

from __future__ import annotations

import numpy as np
import pytest
import ros2_bag_writer
from ros2_bag_writer import (
    GRIPPER,
    JOINTS,
    PERIOD_NS,
    STAMP0,
    Topic,
    arm_states,
    arm_trajectory,
    dynamic_joint_state,
    joint_state,
    jtc_state,
    write_mcap,
)

from fdi.ros2 import RecordingError, read_recording


def _cmd_grid_stamps(n: int) -> np.ndarray:
    # the controller publishes 0.3 ms after the broadcaster
    return STAMP0 + PERIOD_NS * np.arange(n) + 300_000


@pytest.mark.parametrize("embed", [True, False], ids=["embedded-schema", "shipped-definition"])
def test_jtc_state_output_effort(tmp_path, embed):
    n = 200
    msgs, q, _, _ = arm_states(n)
    cmd = np.random.default_rng(5).normal(size=(n, 6))
    cstamps = _cmd_grid_stamps(n)
    names = [JOINTS[i] for i in (2, 0, 1, 5, 4, 3)]
    jtc = [
        (
            int(s),
            jtc_state(int(s), names, cmd[k, [2, 0, 1, 5, 4, 3]], reference_effort=np.full(6, 7.0)),
        )
        for k, s in enumerate(cstamps)
        if k != 50  # one command lost
    ]
    topic = "/joint_trajectory_controller/controller_state"
    bag = write_mcap(
        tmp_path / "jtc.mcap",
        [
            Topic("/joint_states", "sensor_msgs/msg/JointState", msgs),
            Topic(
                topic, "control_msgs/msg/JointTrajectoryControllerState", jtc, embed_schema=embed
            ),
        ],
    )
    rec = read_recording(bag, joints=JOINTS, effort_source=topic)
    assert rec.effort_topic == topic and rec.effort_cmd is not None
    ok = np.arange(n) != 50
    np.testing.assert_array_equal(rec.effort_cmd[ok], cmd[ok])
    assert np.isnan(rec.effort_cmd[50]).all()
    assert rec.counts.cmd_samples_read == n - 1 and rec.counts.cmd_lost_points == 1
    np.testing.assert_array_equal(rec.q, q)  # the measured state is unaffected


def test_dynamic_joint_states_effort_interface(tmp_path):
    n = 150
    msgs, _, _, _ = arm_states(n)
    tau = np.random.default_rng(9).normal(size=(n, 6))
    dyn = []
    for k in range(n):
        s = int(STAMP0 + PERIOD_NS * k)
        ifaces = []
        for i, _ in enumerate(JOINTS):
            # interface order differs per joint, as hardware interfaces declare them
            pairs = [("position", 1.0 * i), ("effort", tau[k, i]), ("velocity", -1.0)]
            ifaces.append(dict(pairs[i % 3 :] + pairs[: i % 3]))
        ifaces.append({"position": 0.04})  # the gripper has no effort interface
        dyn.append((s, dynamic_joint_state(s, [*JOINTS, GRIPPER], ifaces)))
    bag = write_mcap(
        tmp_path / "dyn.mcap",
        [
            Topic("/joint_states", "sensor_msgs/msg/JointState", msgs),
            Topic("/dynamic_joint_states", "control_msgs/msg/DynamicJointState", dyn),
        ],
    )
    rec = read_recording(bag, joints=JOINTS, effort_source="/dynamic_joint_states")
    np.testing.assert_array_equal(rec.effort_cmd, tau)
    assert rec.counts.cmd_lost_points == 0


def test_second_joint_state_topic_as_command(tmp_path):
    n = 80
    msgs, _, _, _ = arm_states(n)
    desired, _, tau_d = (x[:, ::-1] for x in arm_trajectory(n, 6, seed=4))
    dmsgs = [
        (
            STAMP0 + k * PERIOD_NS,
            joint_state(STAMP0 + k * PERIOD_NS, JOINTS[::-1], desired[k], (), tau_d[k]),
        )
        for k in range(n)
    ]
    bag = write_mcap(
        tmp_path / "franka.mcap",
        [
            Topic("/joint_states", "sensor_msgs/msg/JointState", msgs),
            Topic("/franka/desired_joint_states", "sensor_msgs/msg/JointState", dmsgs),
        ],
    )
    rec = read_recording(bag, joints=JOINTS, effort_source="/franka/desired_joint_states")
    np.testing.assert_array_equal(rec.effort_cmd, tau_d[:, ::-1])


def test_unsupported_effort_source_type(tmp_path):
    msgs, _, _, _ = arm_states(10)
    bag = write_mcap(
        tmp_path / "arm.mcap",
        [
            Topic("/joint_states", "sensor_msgs/msg/JointState", msgs),
            Topic("/chatter", "std_msgs/msg/String", [(STAMP0, {"data": "x"})]),
        ],
    )
    with pytest.raises(
        RecordingError, match=r"'/chatter' has type 'std_msgs/msg/String'.*DynamicJointState"
    ):
        read_recording(bag, joints=JOINTS, effort_source="/chatter")


def test_jtc_state_without_output_field_is_refused(tmp_path):
    from ros2_bag_writer import HEADER, JTP, SEP, TIME

    old = (
        "std_msgs/Header header\nstring[] joint_names\n"
        "trajectory_msgs/JointTrajectoryPoint desired\n"
        "trajectory_msgs/JointTrajectoryPoint actual\n"
        "trajectory_msgs/JointTrajectoryPoint error\n"
        f"{SEP}MSG: std_msgs/Header\n{HEADER}{SEP}MSG: builtin_interfaces/Time\n{TIME}"
        f"{SEP}MSG: trajectory_msgs/JointTrajectoryPoint\n{JTP}"
        f"{SEP}MSG: builtin_interfaces/Duration\n{TIME}"
    )
    from mcap_ros2.writer import Writer

    msgs, _, _, _ = arm_states(5)
    path = tmp_path / "old.mcap"
    point = {
        "positions": [],
        "velocities": [],
        "accelerations": [],
        "effort": [1.0] * 6,
        "time_from_start": {"sec": 0, "nanosec": 0},
    }
    with path.open("wb") as f:
        w = Writer(f)
        js = w.register_msgdef("sensor_msgs/msg/JointState", ros2_bag_writer.JOINT_STATE)
        jtc = w.register_msgdef("control_msgs/msg/JointTrajectoryControllerState", old)
        for lt, m in msgs:
            w.write_message("/joint_states", js, m, log_time=lt)
            w.write_message(
                "/state",
                jtc,
                {
                    "header": m["header"],
                    "joint_names": JOINTS,
                    "desired": point,
                    "actual": point,
                    "error": point,
                },
                log_time=lt,
            )
        w.finish()
    with pytest.raises(RecordingError, match=r"'/state'.*no 'output' field.*desired, actual"):
        read_recording(path, joints=JOINTS, effort_source="/state")
