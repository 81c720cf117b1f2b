"""A ROS 2 node running :class:`fdi.Monitor` on a live arm (an example; not run here).

It needs ``rclpy`` and the ``sensor_msgs`` and ``diagnostic_msgs`` packages of a
sourced ROS 2 installation, which this project does not install or test: the
project's tests only compile this file. Usage::

    python examples/ros2_monitor_node.py NOMINAL_BAG ROBOT

``NOMINAL_BAG`` is a fault-free recording of the same arm (as ``fdi diagnose
--nominal`` takes it), recorded at the rate the arm publishes ``/joint_states``;
``ROBOT`` a robot name or URDF. The node subscribes to ``/joint_states``
(``sensor_msgs/msg/JointState``: position, velocity and the measured effort, the
torque the diagnosis was fitted on) and publishes each detection and isolation on
``/diagnostics`` (``diagnostic_msgs/msg/DiagnosticArray``: a detection WARN, an
isolation ERROR), the monitor's missed and late counts as key-values.
"""

from __future__ import annotations

import sys

import numpy as np
import rclpy
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from rclpy.node import Node
from sensor_msgs.msg import JointState

import fdi


class MonitorNode(Node):
    """``/joint_states`` in, ``/diagnostics`` out, one :meth:`fdi.Monitor.step` per message."""

    def __init__(self, monitor: fdi.Monitor, joints: tuple[str, ...]) -> None:
        super().__init__("fdi_monitor")
        self.monitor, self.joints = monitor, joints
        self.pub = self.create_publisher(DiagnosticArray, "/diagnostics", 10)
        self.create_subscription(JointState, "/joint_states", self.on_state, 100)

    def on_state(self, msg: JointState) -> None:
        """Step the monitor on one message; publish what it raised."""
        order = [list(msg.name).index(j) for j in self.joints]  # the URDF's joint order
        t = msg.header.stamp.sec + 1e-9 * msg.header.stamp.nanosec
        q, v, tau = (
            np.asarray(a, dtype=float)[order] for a in (msg.position, msg.velocity, msg.effort)
        )
        events = self.monitor.step(t, q, v, tau)
        if events:
            out = DiagnosticArray(header=msg.header)
            for e in events:
                event = e.to_event()  # the run log's form: kind, joint, value, message
                level = (
                    DiagnosticStatus.ERROR if event.kind == "isolation" else DiagnosticStatus.WARN
                )
                joint = self.joints[event.joint - 1] if event.joint else "all"
                values = [
                    KeyValue(key="joint", value=joint),
                    KeyValue(key="missed", value=str(self.monitor.missed)),
                    KeyValue(key="late", value=str(self.monitor.late)),
                ]
                status = DiagnosticStatus(
                    level=level, name=f"fdi/{event.kind}", message=event.message, values=values
                )
                out.status.append(status)
            self.pub.publish(out)


def main() -> None:
    """Fit on the nominal bag, then spin the node."""
    nominal, robot = sys.argv[1], sys.argv[2]
    monitor = fdi.Monitor.from_recording(nominal, robot)
    rclpy.init()
    node = MonitorNode(monitor, monitor.fit.robot.joint_names)
    try:
        rclpy.spin(node)
    finally:
        node.destroy_node()
        rclpy.shutdown()


if __name__ == "__main__":
    main()
