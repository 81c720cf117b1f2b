"""The bulk CDR decoder against rosbags' per-message deserializer."""

from __future__ import annotations

import numpy as np
import pytest
from mcap_ros2._dynamic import serialize_dynamic
from ros2_bag_writer import (
    DYNAMIC_JOINT_STATE,
    JOINT_STATE,
    JTC_STATE,
    dynamic_joint_state,
    joint_state,
    jtc_state,
)
from rosbags.typesys import Stores, get_types_from_msg, get_typestore

from fdi.ros2._cdr import decode_payloads
from fdi.ros2._mcap_scan import Payloads
from fdi.ros2.msgdefs import SHIPPED


def _store():
    store = get_typestore(Stores.ROS2_HUMBLE)
    for name, text in SHIPPED.items():
        store.register(get_types_from_msg(text, name))
    return store


def _encode(msgtype: str, text: str, msgs) -> Payloads:
    enc = serialize_dynamic(msgtype, text)[msgtype]
    out = Payloads()
    for m in msgs:
        out.add(bytes(enc(m)))
    return out


def _by_message(store, msgtype, payloads: Payloads):
    """Reference: (names, stamp, field values) of each message through rosbags."""
    data, lengths = payloads.data, payloads.lengths
    starts = np.cumsum(lengths) - lengths
    return [
        store.deserialize_cdr(bytes(data[a : a + n]), msgtype)
        for a, n in zip(starts, lengths, strict=True)
    ]


def test_joint_state_layouts_grouped_and_equal_to_rosbags():
    rng = np.random.default_rng(0)
    msgs = []
    names_a = ["j1", "j2", "j3"]
    names_b = ["j3", "j1", "j2", "gripper_long_name"]
    names_c = ["k1", "k2", "k3"]  # same length as names_a, different bytes
    for k in range(60):
        names = (names_a, names_b, names_c)[k % 3]
        n = len(names)
        msgs.append(
            joint_state(
                10**18 + k * 2_000_000 + 123,
                names,
                rng.normal(size=n),
                rng.normal(size=n) if k % 2 else (),
                rng.normal(size=n),
            )
        )
    store = _store()
    payloads = _encode("sensor_msgs/msg/JointState", JOINT_STATE, msgs)
    groups = decode_payloads(payloads, store, "sensor_msgs/msg/JointState")
    assert all(g.bulk for g in groups)
    assert len(groups) == 6  # 3 name sets x velocity present or not
    ref = _by_message(store, "sensor_msgs/msg/JointState", payloads)
    seen = 0
    for g in groups:
        for row, pos in enumerate(g.order):
            m = ref[pos]
            assert g.names == tuple(m.name)
            assert g.stamps_ns[row] == m.header.stamp.sec * 10**9 + m.header.stamp.nanosec
            np.testing.assert_array_equal(g.fields["position"][row], m.position)
            np.testing.assert_array_equal(g.fields["effort"][row], m.effort)
            if len(m.velocity):
                np.testing.assert_array_equal(g.fields["velocity"][row], m.velocity)
            else:
                assert "velocity" not in g.fields
            seen += 1
    assert seen == 60


def test_jtc_output_effort_bulk():
    rng = np.random.default_rng(1)
    eff = rng.normal(size=(20, 3))
    msgs = [jtc_state(10**18 + k, ["a", "b", "c"], eff[k], np.ones(3)) for k in range(20)]
    t = "control_msgs/msg/JointTrajectoryControllerState"
    groups = decode_payloads(_encode(t, JTC_STATE, msgs), _store(), t)
    assert len(groups) == 1 and groups[0].bulk
    np.testing.assert_array_equal(groups[0].fields["effort"], eff)


def test_dynamic_joint_state_effort_bulk_nan_without_interface():
    rng = np.random.default_rng(2)
    eff = rng.normal(size=(10, 2))
    msgs = [
        dynamic_joint_state(
            10**18 + k,
            ["a", "b", "g"],
            [
                {"effort": eff[k, 0], "position": 1.0},
                {"velocity": 0.0, "effort": eff[k, 1]},
                {"position": 0.0},
            ],
        )
        for k in range(10)
    ]
    t = "control_msgs/msg/DynamicJointState"
    groups = decode_payloads(_encode(t, DYNAMIC_JOINT_STATE, msgs), _store(), t)
    assert len(groups) == 1 and groups[0].bulk
    np.testing.assert_array_equal(groups[0].fields["effort"][:, :2], eff)
    assert np.isnan(groups[0].fields["effort"][:, 2]).all()


@pytest.mark.parametrize("big_endian", [False, True])
def test_byte_order(big_endian):
    store = _store()
    msg = store.types["sensor_msgs/msg/JointState"](
        header=store.types["std_msgs/msg/Header"](
            stamp=store.types["builtin_interfaces/msg/Time"](sec=5, nanosec=7), frame_id="base"
        ),
        name=["x", "y"],
        position=np.array([1.5, -2.25]),
        velocity=np.array([0.5, 0.25]),
        effort=np.array([], dtype=float),
    )
    raw = bytes(
        store.serialize_cdr(msg, "sensor_msgs/msg/JointState", little_endian=not big_endian)
    )
    p = Payloads()
    p.add(raw)
    (g,) = decode_payloads(p, store, "sensor_msgs/msg/JointState")
    assert g.bulk and g.names == ("x", "y") and g.stamps_ns[0] == 5 * 10**9 + 7
    np.testing.assert_array_equal(g.fields["position"][0], [1.5, -2.25])
    assert "effort" not in g.fields
