"""read_recording on bags written with mcap-ros2-support (the reader decodes with rosbags)."""

from __future__ import annotations

import numpy as np
import pytest
import ros2_bag_writer
from ros2_bag_writer import (
    STAMP0,
    Topic,
    arm_trajectory,
    dynamic_joint_state,
    joint_state,
    jtc_state,
    write_bag_folder,
    write_mcap,
)

from fdi.errors import FdiError
from fdi.ros2 import RecordingError, read_recording

JOINTS = [f"arm_joint_{i}" for i in range(1, 7)]
GRIPPER = "gripper_finger_joint"
PERIOD_NS = 2_000_000  # 500 Hz


def _states(n: int, *, stamps=None, order=None, seed: int = 0, log_offset_ns: int = 0):
    """JointState messages of the 6 joints plus a gripper, names in ``order``."""
    q, v, tau = arm_trajectory(n, len(JOINTS), seed)
    stamps = STAMP0 + PERIOD_NS * np.arange(n) if stamps is None else stamps
    order = order if order is not None else [GRIPPER, *JOINTS[::-1]]
    msgs = []
    for k in range(n):
        vals = {j: (q[k, i], v[k, i], tau[k, i]) for i, j in enumerate(JOINTS)}
        vals[GRIPPER] = (0.04, 0.0, 1.0)
        rows = [vals[j] for j in order]
        msg = joint_state(int(stamps[k]), order, *zip(*rows, strict=True))
        msgs.append((int(stamps[k]) + log_offset_ns, msg))
    return msgs, q, v, tau


def test_shuffled_names_and_gripper_read_by_name(tmp_path):
    n = 400
    msgs, q, v, tau = _states(n)
    # the second half publishes the joints in yet another order
    rng = np.random.default_rng(3)
    order2 = list(rng.permutation([GRIPPER, *JOINTS]))
    msgs2, _, _, _ = _states(n, order=order2)
    msgs[n // 2 :] = msgs2[n // 2 :]
    bag = write_mcap(
        tmp_path / "arm.mcap", [Topic("/joint_states", "sensor_msgs/msg/JointState", msgs)]
    )
    rec = read_recording(bag, joints=JOINTS)
    assert rec.joints == tuple(JOINTS)
    assert rec.rate_hz == 500.0
    assert rec.stamp0_ns == STAMP0
    np.testing.assert_array_equal(rec.t, np.arange(n) / 500.0)
    np.testing.assert_array_equal(rec.q, q)
    np.testing.assert_array_equal(rec.v, v)
    np.testing.assert_array_equal(rec.effort, tau)
    assert not rec.lost.any()
    assert rec.counts.as_dict() == {
        "samples_read": n,
        "duplicates_dropped": 0,
        "gaps": 0,
        "lost_points": 0,
        "cmd_samples_read": 0,
        "cmd_duplicates_dropped": 0,
        "cmd_lost_points": 0,
    }
    assert rec.effort_cmd is None and not rec.effort_missing and not rec.velocity_missing


def test_jitter_and_dropped_samples_are_lost_not_interpolated(tmp_path):
    n = 5000
    rng = np.random.default_rng(7)
    jitter = rng.uniform(-150e3, 150e3, size=n).astype(np.int64)  # ±150 µs
    stamps = STAMP0 + PERIOD_NS * np.arange(n) + jitter
    msgs, q, _, _ = _states(n, stamps=stamps)
    dropped = np.sort(rng.choice(np.arange(1, n // 2 - 1), size=n // 100, replace=False) * 2)
    kept = np.setdiff1d(np.arange(n), dropped)  # 1 % dropped, never two in a row
    msgs = [msgs[k] for k in kept]
    bag = write_mcap(
        tmp_path / "jitter.mcap", [Topic("/joint_states", "sensor_msgs/msg/JointState", msgs)]
    )
    rec = read_recording(bag, joints=JOINTS)
    assert rec.rate_hz == 500.0
    assert rec.stamp0_ns == int(stamps[0])
    assert rec.n == n
    np.testing.assert_array_equal(rec.q[kept], q[kept])  # exact copies, no resampling blend
    assert np.isnan(rec.q[dropped]).all() and np.isnan(rec.v[dropped]).all()
    assert np.isnan(rec.effort[dropped]).all()
    np.testing.assert_array_equal(np.flatnonzero(rec.lost.any(axis=1)), dropped)
    assert rec.lost[dropped].all()
    assert rec.counts.samples_read == len(kept)
    assert rec.counts.lost_points == len(dropped) == n // 100
    assert rec.counts.gaps == len(dropped)
    assert rec.counts.duplicates_dropped == 0


def test_one_percent_dropped(tmp_path):
    n = 2000
    msgs, q, _, _ = _states(n)
    dropped = np.arange(5, n - 5, 100)  # 20 of 2000: 1 %
    kept = np.setdiff1d(np.arange(n), dropped)
    bag = write_mcap(
        tmp_path / "drop.mcap",
        [Topic("/joint_states", "sensor_msgs/msg/JointState", [msgs[k] for k in kept])],
    )
    rec = read_recording(bag, joints=JOINTS)
    assert rec.counts.lost_points == 20 and rec.counts.gaps == 20
    np.testing.assert_array_equal(np.flatnonzero(rec.lost[:, 0]), dropped)
    np.testing.assert_array_equal(rec.q[kept], q[kept])


def test_duplicate_stamp_keeps_the_first_in_the_file(tmp_path):
    n = 100
    msgs, q, _, _ = _states(n)
    dup_stamp = STAMP0 + 40 * PERIOD_NS
    dup = joint_state(dup_stamp, JOINTS, np.full(6, 99.0), np.zeros(6), np.zeros(6))
    msgs.insert(41, (msgs[40][0] + 500, dup))  # recorded after the original
    bag = write_mcap(
        tmp_path / "dup.mcap", [Topic("/joint_states", "sensor_msgs/msg/JointState", msgs)]
    )
    rec = read_recording(bag, joints=JOINTS)
    assert rec.counts.duplicates_dropped == 1
    assert rec.counts.samples_read == n + 1
    np.testing.assert_array_equal(rec.q, q)


def test_header_stamps_not_log_times(tmp_path):
    n = 300
    stamps = STAMP0 + PERIOD_NS * np.arange(n)
    msgs, q, _, _ = _states(n, stamps=stamps)
    rng = np.random.default_rng(1)
    # the recorder logs 30 ms late with 0..8 ms of scheduling noise, out of stamp order
    msgs = [(lt + 30_000_000 + int(rng.integers(0, 8_000_000)), m) for lt, m in msgs]
    bag = write_mcap(
        tmp_path / "late.mcap", [Topic("/joint_states", "sensor_msgs/msg/JointState", msgs)]
    )
    rec = read_recording(bag, joints=JOINTS)
    assert rec.stamp0_ns == STAMP0
    assert rec.rate_hz == 500.0
    np.testing.assert_array_equal(rec.q, q)
    assert rec.counts.lost_points == 0 and rec.counts.gaps == 0


def test_missing_effort_is_flagged_nan(tmp_path):
    n = 50
    q, v, _ = arm_trajectory(n, 6)
    msgs = [
        (STAMP0 + k * PERIOD_NS, joint_state(STAMP0 + k * PERIOD_NS, JOINTS, q[k], v[k], ()))
        for k in range(n)
    ]
    bag = write_mcap(
        tmp_path / "noeff.mcap", [Topic("/joint_states", "sensor_msgs/msg/JointState", msgs)]
    )
    rec = read_recording(bag, joints=JOINTS)
    assert rec.effort_missing and not rec.velocity_missing
    assert np.isnan(rec.effort).all()
    np.testing.assert_array_equal(rec.q, q)
    assert not rec.lost.any()


def test_unknown_type_on_topic_names_topic_and_type(tmp_path):
    msgs = [(STAMP0, {"data": "hello"})]
    bag = write_mcap(tmp_path / "str.mcap", [Topic("/joint_states", "std_msgs/msg/String", msgs)])
    with pytest.raises(RecordingError) as e:
        read_recording(bag, joints=JOINTS)
    text = str(e.value)
    assert "'/joint_states'" in text and "std_msgs/msg/String" in text
    assert "sensor_msgs/msg/JointState" in text
    assert isinstance(e.value, FdiError)


def test_missing_joint_names_topic_joint_and_names_present(tmp_path):
    msgs, _, _, _ = _states(10)
    bag = write_mcap(
        tmp_path / "arm.mcap", [Topic("/joint_states", "sensor_msgs/msg/JointState", msgs)]
    )
    with pytest.raises(RecordingError, match=r"'/joint_states': joint 'arm_joint_7' is missing"):
        read_recording(bag, joints=[*JOINTS, "arm_joint_7"])
    with pytest.raises(RecordingError, match="gripper_finger_joint"):
        read_recording(bag, joints=[*JOINTS, "arm_joint_7"])


def test_missing_topic_lists_the_topics(tmp_path):
    msgs, _, _, _ = _states(10)
    bag = write_mcap(
        tmp_path / "arm.mcap", [Topic("/joint_states", "sensor_msgs/msg/JointState", msgs)]
    )
    with pytest.raises(
        RecordingError,
        match=r"'/franka/joint_states' is not in the bag.*"
        r"/joint_states \(sensor_msgs/msg/JointState\)",
    ):
        read_recording(bag, joints=JOINTS, topic="/franka/joint_states")


def test_joint_map_renames_recorded_names(tmp_path):
    n = 20
    q, v, tau = arm_trajectory(n, 6)
    recorded = [f"ur_{j}" for j in JOINTS]
    msgs = [
        (STAMP0 + k * PERIOD_NS, joint_state(STAMP0 + k * PERIOD_NS, recorded, q[k], v[k], tau[k]))
        for k in range(n)
    ]
    bag = write_mcap(
        tmp_path / "ur.mcap", [Topic("/joint_states", "sensor_msgs/msg/JointState", msgs)]
    )
    rec = read_recording(
        bag, joints=JOINTS[::-1], joint_map=dict(zip(recorded, JOINTS, strict=True))
    )
    np.testing.assert_array_equal(rec.q, q[:, ::-1])


def test_bag_folder_with_metadata_yaml(tmp_path):
    n = 120
    msgs, q, _, _ = _states(n)
    folder = write_bag_folder(
        tmp_path / "rosbag2_2026_12_17-10_00_00",
        [Topic("/joint_states", "sensor_msgs/msg/JointState", msgs)],
    )
    assert (folder / "metadata.yaml").exists()
    rec = read_recording(folder, joints=JOINTS)
    np.testing.assert_array_equal(rec.q, q)
    assert rec.source == str(folder)


def test_current_to_torque(tmp_path):
    n = 30
    msgs, _, _, amps = _states(n)
    bag = write_mcap(
        tmp_path / "ur.mcap", [Topic("/joint_states", "sensor_msgs/msg/JointState", msgs)]
    )
    k_t = {j: 0.1 * (i + 1) * 101 for i, j in enumerate(JOINTS)}  # N·m/A with a 101:1 gear
    rec = read_recording(bag, joints=JOINTS, torque_constants=k_t)
    np.testing.assert_allclose(rec.effort, amps * np.array(list(k_t.values())), rtol=0, atol=0)
    assert rec.torque_constants == tuple(k_t.values())
    with pytest.raises(RecordingError, match=r"missing: \['arm_joint_6'\]"):
        read_recording(bag, joints=JOINTS, torque_constants={j: 1.0 for j in JOINTS[:5]})


def test_rate_given_takes_every_other_sample(tmp_path):
    n = 101
    msgs, q, _, _ = _states(n)
    bag = write_mcap(
        tmp_path / "arm.mcap", [Topic("/joint_states", "sensor_msgs/msg/JointState", msgs)]
    )
    rec = read_recording(bag, joints=JOINTS, rate_hz=250.0)
    assert rec.n == 51 and rec.rate_hz == 250.0
    np.testing.assert_array_equal(rec.q, q[::2])


def _cmd_grid_stamps(n: int) -> np.ndarray:
    # the controller publishes 0.3 ms after the broadcaster
    return STAMP0 + PERIOD_NS * np.arange(n) + 300_000


@pytest.mark.parametrize("embed", [True, False], ids=["embedded-schema", "shipped-definition"])
def test_jtc_state_output_effort(tmp_path, embed):
    n = 200
    msgs, q, _, _ = _states(n)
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
    msgs, _, _, _ = _states(n)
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
    msgs, _, _, _ = _states(n)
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
    msgs, _, _, _ = _states(10)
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


def test_not_a_bag(tmp_path):
    (tmp_path / "x.txt").write_text("no")
    with pytest.raises(RecordingError, match="not a rosbag2 file"):
        read_recording(tmp_path / "x.txt", joints=JOINTS)
    with pytest.raises(RecordingError, match="no such bag"):
        read_recording(tmp_path / "absent.mcap", joints=JOINTS)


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

    msgs, _, _, _ = _states(5)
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


def test_sqlite3_storage_and_missing_velocity(tmp_path):
    """A .db3 bag (rosbag2's default storage before Iron) goes through rosbags' iterator."""
    from rosbags.rosbag2 import StoragePlugin, Writer
    from rosbags.typesys import Stores, get_typestore

    store = get_typestore(Stores.ROS2_HUMBLE)
    T = store.types
    n = 40
    q, _, tau = arm_trajectory(n, 6)
    folder = tmp_path / "sqlite_bag"
    with Writer(folder, version=8, storage_plugin=StoragePlugin.SQLITE3) as w:
        conn = w.add_connection("/joint_states", "sensor_msgs/msg/JointState", typestore=store)
        for k in range(n):
            s = STAMP0 + k * PERIOD_NS
            msg = T["sensor_msgs/msg/JointState"](
                header=T["std_msgs/msg/Header"](
                    stamp=T["builtin_interfaces/msg/Time"](sec=s // 10**9, nanosec=s % 10**9),
                    frame_id="",
                ),
                name=JOINTS[::-1],
                position=q[k, ::-1].copy(),
                velocity=np.zeros(0),
                effort=tau[k, ::-1].copy(),
            )
            w.write(conn, s, bytes(store.serialize_cdr(msg, "sensor_msgs/msg/JointState")))
    rec = read_recording(folder, joints=JOINTS)
    np.testing.assert_array_equal(rec.q, q)
    np.testing.assert_array_equal(rec.effort, tau)
    assert rec.velocity_missing and np.isnan(rec.v).all()


def test_many_chunks_with_other_topics_between(tmp_path):
    """Small chunks, some holding only a bulky other topic: every joint state is still read."""
    n = 600
    msgs, q, _, _ = _states(n)
    blobs = [(msgs[200][0] + 1000 + i, {"data": "x" * 3000}) for i in range(60)]  # a burst
    bag = write_mcap(
        tmp_path / "chunks.mcap",
        [
            Topic("/joint_states", "sensor_msgs/msg/JointState", msgs),
            Topic("/camera/info", "std_msgs/msg/String", blobs),
        ],
        chunk_size=4096,
    )
    from mcap.reader import make_reader

    with bag.open("rb") as f:
        summary = make_reader(f).get_summary()
    assert summary is not None
    only_other = [c for c in summary.chunk_indexes if set(c.message_index_offsets) == {2}]
    assert len(summary.chunk_indexes) > 20 and only_other  # the skip is exercised
    rec = read_recording(bag, joints=JOINTS)
    np.testing.assert_array_equal(rec.q, q)
    assert rec.counts.samples_read == n
    from rosbags.rosbag2 import Reader

    from fdi.ros2.bag import _wanted_chunks

    with Reader(bag) as r:
        wanted = _wanted_chunks(r.storage, {"/joint_states"})
    assert wanted is not None
    all_offsets = {c.chunk_start_offset for c in summary.chunk_indexes}
    assert wanted == all_offsets - {c.chunk_start_offset for c in only_other}
