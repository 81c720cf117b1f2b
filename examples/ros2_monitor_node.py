"""Run fdi.Monitor in a ROS 2 node: /joint_states in, /diagnostics out (needs rclpy).

    python examples/ros2_monitor_node.py healthy.mcap --robot ur5

It needs ``rclpy`` and the ``sensor_msgs`` and ``diagnostic_msgs`` packages of a
sourced ROS 2 installation, which this project does not install: its tests run
only ``--help`` here, never the node. The monitor is fitted on a fault-free
recording of the same arm (as ``fdi diagnose --nominal`` fits it), recorded at
the rate the arm publishes ``/joint_states``. The node subscribes to
``/joint_states`` (position, velocity and the measured effort, the torque the
diagnosis was fitted on), steps the monitor on each message and publishes what
it raises on ``/diagnostics`` (``diagnostic_msgs/msg/DiagnosticArray``: a
detection WARN, an isolation ERROR, the joint's URDF name (``none`` for none)
and the monitor's missed and late counts as key-values).
"""

from __future__ import annotations

import argparse
from typing import Any

import numpy as np

import fdi
from fdi.records import NO_JOINT


def node(monitor: fdi.Monitor) -> Any:
    """The rclpy node stepping ``monitor`` on each ``/joint_states`` message."""
    from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
    from rclpy.node import Node
    from sensor_msgs.msg import JointState

    joints = monitor.joint_names

    class MonitorNode(Node):  # type: ignore[misc]
        def __init__(self) -> None:
            super().__init__("fdi_monitor")
            self.pub = self.create_publisher(DiagnosticArray, "/diagnostics", 10)
            self.create_subscription(JointState, "/joint_states", self.on_state, 100)

        def on_state(self, msg: Any) -> None:
            order = [list(msg.name).index(j) for j in joints]  # the URDF's joint order
            t = msg.header.stamp.sec + 1e-9 * msg.header.stamp.nanosec
            q, v, tau = (
                np.asarray(a, dtype=float)[order] for a in (msg.position, msg.velocity, msg.effort)
            )
            events = [e.to_event(joints) for e in monitor.step(t, q, v, tau)]
            if not events:
                return
            out = DiagnosticArray(header=msg.header)
            for e in events:  # the run log's form: kind, joint, value, message
                level = DiagnosticStatus.ERROR if e.kind == "isolation" else DiagnosticStatus.WARN
                values = [
                    KeyValue(key="joint", value=e.joint or NO_JOINT),
                    KeyValue(key="missed", value=str(monitor.missed)),
                    KeyValue(key="late", value=str(monitor.late)),
                ]
                out.status.append(
                    DiagnosticStatus(
                        level=level, name=f"fdi/{e.kind}", message=e.message, values=values
                    )
                )
            self.pub.publish(out)

    return MonitorNode()


def main() -> None:
    """Fit the monitor on the nominal recording, then spin the node."""
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("nominal", help="a fault-free recording of the arm (bag folder or .mcap)")
    p.add_argument("--robot", default="arm2dof", help="robot name or URDF (default arm2dof)")
    args = p.parse_args()
    monitor = fdi.Monitor.from_recording(args.nominal, args.robot)
    import rclpy

    rclpy.init()
    n = node(monitor)
    try:
        rclpy.spin(n)
    finally:
        n.destroy_node()
        rclpy.shutdown()


if __name__ == "__main__":
    main()
