"""A run exported as a ROS 2 bag reads back through both ROS 2 libraries and our reader."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pinocchio as pin
import pytest
from factories import chain_pose
from mcap.reader import make_reader
from mcap_ros2.decoder import DecoderFactory

import fdi
from fdi.errors import ExportError
from fdi.io.encode import EPOCH_NS
from fdi.kinematics.frames import frame_edges
from fdi.records import NO_JOINT, Event
from fdi.ros2 import read_recording
from fdi.ros2.export import TOPICS, export_run


@pytest.fixture(scope="module")
def faulty_run() -> fdi.Run:
    scenario = (
        fdi.Scenario.load("arm2dof-nominal")
        .ideal()
        .replace(
            duration=1.0,
            faults=(fdi.parse_fault("actuator_bias:t=0.4,size=0.05,joint=2,duration=0.3"),),
        )
    )
    return fdi.simulate(scenario)


def _rosbags_messages(path: Path) -> dict[str, list]:
    from rosbags.highlevel import AnyReader

    out: dict[str, list] = {}
    with AnyReader([path]) as reader:
        for conn, stamp, raw in reader.messages():
            out.setdefault(conn.topic, []).append((stamp, reader.deserialize(raw, conn.msgtype)))
    return out


def _mcap_messages(path: Path) -> tuple[str, dict[str, list], set[tuple[str, str]]]:
    out: dict[str, list] = {}
    encodings = set()
    with path.open("rb") as f:
        reader = make_reader(f, decoder_factories=[DecoderFactory()])
        profile = reader.get_header().profile
        for schema, channel, message, decoded in reader.iter_decoded_messages():
            encodings.add((schema.encoding, channel.message_encoding))
            out.setdefault(channel.topic, []).append((message.log_time, decoded))
    return profile, out, encodings


def test_bag_folder_reads_back_through_rosbags_with_every_topic(faulty_run, tmp_path):
    bag = export_run(faulty_run, tmp_path / "bag")
    assert (bag / "metadata.yaml").is_file() and (bag / "bag.mcap").is_file()
    msgs = _rosbags_messages(bag)
    assert set(msgs) == set(TOPICS)
    n = len(faulty_run.t)
    js = msgs["/joint_states"]
    assert len(js) == n
    stamp, first = js[0]
    assert stamp == EPOCH_NS
    assert list(first.name) == ["shoulder", "elbow"]
    q = np.array([m.position for _, m in js])
    v = np.array([m.velocity for _, m in js])
    eff = np.array([m.effort for _, m in js])
    np.testing.assert_array_equal(q, faulty_run.q_meas)
    np.testing.assert_array_equal(v, faulty_run.v_meas)
    np.testing.assert_array_equal(eff, faulty_run.tau_applied)
    # header stamps are the log times, t after the epoch
    k = 123
    h = js[k][1].header.stamp
    assert h.sec * 10**9 + h.nanosec == js[k][0] == EPOCH_NS + round(faulty_run.t[k] * 1e9)
    cmd = np.array([m.effort for _, m in msgs["/joint_commands"]])
    np.testing.assert_array_equal(cmd, faulty_run.tau_cmd)
    # /tf at 100 Hz from a 1 kHz run: every 10th step
    assert len(msgs["/tf"]) == n // 10
    assert len(msgs["/tf_static"]) == len(msgs["/robot_description"]) == 1


def test_single_mcap_file_reads_through_mcap_ros2_support(faulty_run, tmp_path):
    path = export_run(faulty_run, tmp_path / "run.mcap")
    profile, msgs, encodings = _mcap_messages(path)
    assert profile == "ros2"
    assert encodings == {("ros2msg", "cdr")}
    q = np.array([m.position for _, m in msgs["/joint_states"]])
    np.testing.assert_array_equal(q, faulty_run.q_meas)
    assert msgs["/joint_states"][0][1].name == ["shoulder", "elbow"]
    assert not list(tmp_path.glob("fdi-export-*"))


def test_ground_truth_marks_the_fault_window_on_its_own_topic(faulty_run, tmp_path):
    msgs = _rosbags_messages(export_run(faulty_run, tmp_path / "bag"))
    truth = msgs["/fdi/ground_truth"]
    labels = [
        (stamp, [(s.name, s.level, s.message) for s in m.status])
        for stamp, m in truth
        if m.status[0].name.startswith("fdi/fault/")
    ]
    # healthy at the start, the elbow faulty from 0.4 s, healthy again from 0.7 s
    times = [round((stamp - EPOCH_NS) * 1e-9, 6) for stamp, _ in labels]
    assert times == [0.0, 0.4, 0.7]
    assert labels[0][1] == [("fdi/fault/shoulder", 0, "healthy"), ("fdi/fault/elbow", 0, "healthy")]
    assert labels[1][1][1] == ("fdi/fault/elbow", 2, "actuator_bias")
    assert labels[1][1][0][1] == 0
    truth_events = [m.status[0] for _, m in truth if m.status[0].name.startswith("fdi/event/")]
    assert [s.name for s in truth_events] == ["fdi/event/fault_onset", "fdi/event/fault_end"]
    assert {kv.key: kv.value for kv in truth_events[0].values}["joint"] == "elbow"
    # the diagnosis topic carries no ground truth: its events are the diagnosis'
    diag_events = [
        m.status[0] for _, m in msgs["/diagnostics"] if m.status[0].name.startswith("fdi/event/")
    ]
    expected = [e for e in faulty_run.events if e.kind not in ("fault_onset", "fault_end")]
    assert [s.name for s in diag_events] == [f"fdi/event/{e.kind}" for e in expected]
    assert not any(m.status[0].name.startswith("fdi/fault/") for _, m in msgs["/diagnostics"])


def test_diagnostics_state_at_1_hz_with_the_worst_level_of_each_period(make_run, tmp_path):
    # 3 s at 1 kHz; a detection at 0.5 s and its isolation on the elbow at 0.6 s, then quiet
    t = np.arange(3000) * 1e-3
    events = [
        Event(0.5, "detection", "elbow", 9.0, "cusum: statistic above threshold"),
        Event(0.6, "isolation", "elbow", 0.9, "actuator_bias on joint 2 (confidence 0.90)"),
    ]
    run = make_run(
        t, 2, events=events, metadata={"robot": "arm2dof", "joint_names": ["shoulder", "elbow"]}
    )
    msgs = _rosbags_messages(export_run(run, tmp_path / "bag"))
    states = [
        (round((stamp - EPOCH_NS) * 1e-9, 6), m.status)
        for stamp, m in msgs["/diagnostics"]
        if m.status[0].name == "fdi/diagnosis"
    ]
    # every second and at the last step, never more than a second apart
    assert [time for time, _ in states] == [0.0, 1.0, 2.0, 2.999]
    levels = [[(s.name, s.level) for s in status] for _, status in states]
    ok = [("fdi/diagnosis", 0), ("fdi/joint/shoulder", 0), ("fdi/joint/elbow", 0)]
    assert levels[0] == ok
    # the period (0, 1] held the alarm and its isolation: ERROR on the elbow, with its text
    assert levels[1] == [("fdi/diagnosis", 2), ("fdi/joint/shoulder", 0), ("fdi/joint/elbow", 2)]
    assert states[1][1][0].message == events[1].message
    assert [(kv.key, kv.value) for kv in states[1][1][0].values] == [("joint", "elbow")]
    assert [(kv.key, kv.value) for kv in states[0][1][0].values] == [("joint", "none")]
    assert levels[2] == levels[3] == ok
    diag_events = [
        (s.name, s.level)
        for _, m in msgs["/diagnostics"]
        for s in m.status
        if s.name.startswith("fdi/event/")
    ]
    assert diag_events == [("fdi/event/detection", 1), ("fdi/event/isolation", 2)]


def test_an_isolation_to_no_joint_stays_a_warning(make_run, tmp_path):
    t = np.arange(1000) * 1e-3
    events = [
        Event(0.5, "detection", "elbow", 9.0, "cusum: statistic above threshold"),
        Event(0.6, "isolation", None, 0.3, "none on no single joint (confidence 0.30)"),
    ]
    run = make_run(
        t, 2, events=events, metadata={"robot": "arm2dof", "joint_names": ["shoulder", "elbow"]}
    )
    msgs = _rosbags_messages(export_run(run, tmp_path / "bag"))
    last = [m.status for _, m in msgs["/diagnostics"] if m.status[0].name == "fdi/diagnosis"][-1]
    assert [(s.name, s.level) for s in last] == [
        ("fdi/diagnosis", 1),
        ("fdi/joint/shoulder", 0),
        ("fdi/joint/elbow", 0),
    ]
    iso = [s for _, m in msgs["/diagnostics"] for s in m.status if s.name == "fdi/event/isolation"]
    assert [s.level for s in iso] == [1]
    # no single joint: the key "joint" says so, in the events' convention (NO_JOINT)
    assert [{kv.key: kv.value for kv in s.values}["joint"] for s in iso] == [NO_JOINT]
    assert {kv.key: kv.value for kv in last[0].values}["joint"] == NO_JOINT


def test_an_alarm_without_isolation_is_a_warning(make_run, tmp_path):
    t = np.arange(1500) * 1e-3
    run = make_run(
        t,
        2,
        events=[Event(1.2, "detection", "shoulder", 9.0, "cusum: statistic above threshold")],
        metadata={"robot": "arm2dof", "joint_names": ["shoulder", "elbow"]},
    )
    msgs = _rosbags_messages(export_run(run, tmp_path / "bag", diagnostics_rate_hz=2.0))
    states = [
        (round((stamp - EPOCH_NS) * 1e-9, 6), m.status[0].level, m.status[0].message)
        for stamp, m in msgs["/diagnostics"]
        if m.status[0].name == "fdi/diagnosis"
    ]
    assert states == [
        (0.0, 0, "no alarm"),
        (0.5, 0, "no alarm"),
        (1.0, 0, "no alarm"),
        (1.499, 1, "alarm, not isolated"),
    ]


@pytest.mark.parametrize(("distro", "version"), [("humble", 8), ("jazzy", 9)])
def test_bag_format_follows_the_distribution(faulty_run, tmp_path, distro, version):
    import yaml
    from rosbags.rosbag2 import Reader

    bag = export_run(faulty_run, tmp_path / "bag", distro=distro)
    info = yaml.safe_load((bag / "metadata.yaml").read_text())["rosbag2_bagfile_information"]
    assert info["version"] == version
    assert info["ros_distro"] == distro
    qos = info["topics_with_message_count"][0]["topic_metadata"]["offered_qos_profiles"]
    # version 8 holds the QoS profiles as one YAML string, version 9 as a list
    assert isinstance(qos, str) if version == 8 else isinstance(qos, list)
    with Reader(bag) as reader:
        assert reader.ros_distro == distro
        assert reader.message_count == info["message_count"] > 0
    # the storage file's own copy of the metadata names the distribution too
    with (bag / "bag.mcap").open("rb") as f:
        records = {m.name: m.metadata for m in make_reader(f).iter_metadata()}
    own = yaml.safe_load(records["rosbag2"]["serialized_metadata"])
    assert (own["version"], own["ros_distro"]) == (version, distro)


def test_unknown_distribution_is_refused_with_the_known_ones(faulty_run, tmp_path):
    with pytest.raises(ExportError, match=r"distro 'iron' is not one of \['humble', 'jazzy'\]"):
        export_run(faulty_run, tmp_path / "bag", distro="iron")
    assert not (tmp_path / "bag").exists()


def _transforms(msg) -> dict[str, tuple[str, pin.SE3]]:
    out = {}
    for ts in msg.transforms:
        tr, r = ts.transform.translation, ts.transform.rotation
        rot = pin.Quaternion(r.w, r.x, r.y, r.z).toRotationMatrix()
        out[ts.child_frame_id] = (ts.header.frame_id, pin.SE3(rot, np.array([tr.x, tr.y, tr.z])))
    return out


@pytest.mark.parametrize("robot_name", ["arm2dof", "ur5"])
def test_tf_chain_reproduces_pinocchio_forward_kinematics(robot_name, tmp_path, make_run):
    robot = fdi.Robot.load(robot_name)
    rng = np.random.default_rng(3)
    n = 40
    q = rng.uniform(-2.0, 2.0, size=(n, robot.nv))
    t = np.arange(n) * 1e-3
    run = make_run(
        t, robot.nv, q_meas=q, metadata={"robot": robot_name, "joint_names": robot.joint_names}
    )
    msgs = _rosbags_messages(export_run(run, tmp_path / "bag", tf_rate_hz=1000.0))
    static = _transforms(msgs["/tf_static"][0][1])
    assert len(msgs["/tf"]) == n
    moving = {e.child for e in frame_edges(robot) if e.moving}
    data = robot.model.createData()
    worst = 0.0
    for i, (_, msg) in enumerate(msgs["/tf"]):
        dynamic = _transforms(msg)
        assert set(dynamic) == moving
        pose = chain_pose({**static, **dynamic}, robot.ee_frame)
        pin.framesForwardKinematics(robot.model, data, q[i])
        ref = data.oMf[robot.ee_frame_id]
        worst = max(worst, float(np.max(np.abs(pose.translation - ref.translation))))
        np.testing.assert_allclose(pose.rotation, ref.rotation, atol=1e-12)
    assert worst < 1e-9


def test_robot_description_parses_to_the_same_joints(faulty_run, tmp_path):
    import yourdfpy

    msgs = _rosbags_messages(export_run(faulty_run, tmp_path / "bag"))
    text = msgs["/robot_description"][0][1].data
    path = tmp_path / "described.urdf"
    path.write_text(text)
    urdf = yourdfpy.URDF.load(str(path), load_meshes=False, build_scene_graph=False)
    assert urdf.actuated_joint_names == ["shoulder", "elbow"]


def test_exported_bag_is_a_recording_with_the_command_as_effort_source(faulty_run, tmp_path):
    bag = export_run(faulty_run, tmp_path / "bag")
    rec = read_recording(bag, joints=("shoulder", "elbow"), effort_source="/joint_commands")
    assert rec.rate_hz == 1000.0
    assert rec.counts.lost_points == 0 and rec.counts.duplicates_dropped == 0
    np.testing.assert_array_equal(rec.q, faulty_run.q_meas)
    np.testing.assert_array_equal(rec.effort, faulty_run.tau_applied)
    assert rec.effort_cmd is not None
    np.testing.assert_array_equal(rec.effort_cmd, faulty_run.tau_cmd)
    np.testing.assert_allclose(rec.t, faulty_run.t, atol=1e-12)


def test_refusals_name_the_target_and_the_joints(faulty_run, tmp_path, make_run):
    (tmp_path / "taken").mkdir()
    with pytest.raises(ExportError, match="taken: exists already"):
        export_run(faulty_run, tmp_path / "taken")
    with pytest.raises(ExportError, match="tf_rate_hz must be > 0"):
        export_run(faulty_run, tmp_path / "x", tf_rate_hz=0.0)
    other = make_run(
        np.arange(3) * 1e-3, 2, metadata={"robot": "arm2dof", "joint_names": ["a", "b"]}
    )
    with pytest.raises(ExportError, match=r"joints \['a', 'b'\], robot 'arm2dof' has"):
        export_run(other, tmp_path / "y")
    nameless = make_run(np.arange(3) * 1e-3, 2, events=[Event(0.0, "x")])
    with pytest.raises(ExportError, match="names no robot"):
        export_run(nameless, tmp_path / "z")
