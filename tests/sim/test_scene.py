"""Every run log carries the 3D scene: /tf as foxglove.FrameTransforms and the URDF."""

from __future__ import annotations

import numpy as np
import pinocchio as pin
import pytest
from factories import chain_pose
from mcap.reader import make_reader
from mcap_protobuf.decoder import DecoderFactory as ProtobufDecoder
from mcap_ros2.decoder import DecoderFactory as Ros2Decoder

import fdi
from fdi.errors import RobotLoadError
from fdi.io import load_run
from fdi.io.encode import EPOCH_NS
from fdi.kinematics.frames import edge_transforms, frame_edges
from fdi.sim.scene import TF_RATE_HZ, frame_transforms, scene_batches


@pytest.fixture(scope="module")
def logged(tmp_path_factory):
    folder = tmp_path_factory.mktemp("scene")
    scenario = fdi.Scenario.load("ur5-nominal").ideal().replace(duration=0.2)
    run = fdi.simulate(scenario, log_dir=folder)
    return run, run.path


def _messages(path):
    out: dict[str, list] = {}
    schemas = {}
    with open(path, "rb") as f:
        reader = make_reader(f, decoder_factories=[ProtobufDecoder(), Ros2Decoder()])
        for schema, channel, message, decoded in reader.iter_decoded_messages(
            topics=["/tf", "/robot_description"]
        ):
            schemas[channel.topic] = (schema.name, schema.encoding, channel.message_encoding)
            out.setdefault(channel.topic, []).append((message.log_time, decoded))
    return schemas, out


def _compose(msg, frame: str) -> pin.SE3:
    tf = {}
    for f in msg.transforms:
        r = f.rotation
        rot = pin.Quaternion(r.w, r.x, r.y, r.z).toRotationMatrix()
        p = np.array([f.translation.x, f.translation.y, f.translation.z])
        tf[f.child_frame_id] = (f.parent_frame_id, pin.SE3(rot, p))
    return chain_pose(tf, frame)


def test_tf_reproduces_the_tool_frame_of_the_true_arm(logged, ur5):
    run, path = logged
    schemas, msgs = _messages(path)
    assert schemas["/tf"] == ("foxglove.FrameTransforms", "protobuf", "protobuf")
    assert schemas["/robot_description"] == ("std_msgs/msg/String", "ros2msg", "cdr")
    tf = msgs["/tf"]
    every = round(1.0 / (1e-3 * TF_RATE_HZ))
    assert len(tf) == len(run.t) // every
    data = ur5.model.createData()
    worst = 0.0
    for k, (log_time, msg) in enumerate(tf):
        i = k * every
        assert log_time == EPOCH_NS + round(run.t[i] * 1e9)
        stamp = msg.transforms[0].timestamp
        assert stamp.seconds * 10**9 + stamp.nanos == log_time
        pin.framesForwardKinematics(ur5.model, data, run.q[i])
        pose = _compose(msg, ur5.ee_frame)
        worst = max(
            worst, float(np.abs(pose.translation - data.oMf[ur5.ee_frame_id].translation).max())
        )
    assert worst < 1e-9
    ((_, desc),) = msgs["/robot_description"]
    assert desc.data == ur5.urdf_path.read_text()


def test_the_run_reads_back_unchanged_beside_the_scene(logged):
    run, path = logged
    back = load_run(path)
    np.testing.assert_array_equal(back.q, run.q)
    np.testing.assert_array_equal(back.tau_cmd, run.tau_cmd)
    assert back.events == run.events


def test_bulk_encoding_equals_the_protobuf_runtime(ur5):
    from foxglove_schemas_protobuf.FrameTransforms_pb2 import FrameTransforms

    edges = frame_edges(ur5)
    q = np.random.default_rng(5).uniform(-3, 3, size=(30, ur5.nv))
    trans, quat = edge_transforms(ur5, q, edges)
    # stamps whose varints take 1 to 5 bytes in the nanoseconds
    stamps = EPOCH_NS + np.array([0, 1, 200, 40_000, 9_000_000, 999_999_999] * 5)
    stamps = stamps + np.repeat(np.arange(5), 6) * 1_000_000_000
    payloads = frame_transforms(stamps, edges, trans, quat)
    for i, data in enumerate(payloads):
        msg = FrameTransforms()
        for k, e in enumerate(edges):
            f = msg.transforms.add()
            f.timestamp.seconds, f.timestamp.nanos = divmod(int(stamps[i]), 10**9)
            f.parent_frame_id, f.child_frame_id = e.parent, e.child
            f.translation.x, f.translation.y, f.translation.z = trans[i, k]
            f.rotation.x, f.rotation.y, f.rotation.z, f.rotation.w = quat[i, k]
        assert FrameTransforms.FromString(data) == msg


def test_a_robot_built_in_code_gets_no_scene_and_a_run_without_one_is_refused(make_run, ur5):
    run = make_run(np.arange(3) * 1e-3, 6)
    assert scene_batches(run, fdi.Robot(ur5.model, ee_frame="tool0")) == ()
    with pytest.raises(RobotLoadError, match="names no robot"):
        scene_batches(run)


def test_varint_lengths_at_every_byte_boundary():
    from fdi.io.encode import varint
    from fdi.io.foreign import varint_columns, varint_lengths

    edges = [(1 << (7 * k)) + d for k in range(1, 10) for d in (-1, 0)]
    values = np.array([0, 1, *edges, (1 << 64) - 1], dtype=np.uint64)
    lengths = varint_lengths(values)
    assert lengths.tolist() == [len(varint(int(v))) for v in values]
    for v, n in zip(values, lengths, strict=True):
        assert varint_columns(np.array([v]), int(n))[0].tobytes() == varint(int(v))
