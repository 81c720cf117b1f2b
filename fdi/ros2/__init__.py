"""Read ROS 2 (rosbag2) recordings of an arm for diagnosis.

``read_recording`` turns the ``sensor_msgs/msg/JointState`` topic of a bag
(and optionally a commanded-effort topic) into a :class:`Recording` on a
uniform grid of its header stamps, joints matched to the URDF by name.
"""

from __future__ import annotations

from fdi.errors import RecordingError
from fdi.ros2.read import EFFORT_SOURCE_TYPES, read_recording
from fdi.ros2.recording import Recording, RecordingCounts

__all__ = [
    "EFFORT_SOURCE_TYPES",
    "Recording",
    "RecordingCounts",
    "RecordingError",
    "read_recording",
]
