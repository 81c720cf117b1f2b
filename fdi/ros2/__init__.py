"""ROS 2 (rosbag2) recordings of an arm: read them for diagnosis, write runs as them.

``read_recording`` turns the ``sensor_msgs/msg/JointState`` topic of a bag
(and optionally a commanded-effort topic) into a :class:`Recording` on a
uniform grid of its header stamps, joints matched to the URDF by name.
``export_run`` writes a run as the bag the arm's ROS 2 drivers would have
recorded (joint states, commands, ``/tf``, the URDF, diagnostics).
:func:`fdi.ros2.diagnose.diagnose` runs the loop's observers, detectors and
isolator on a recording (``fdi diagnose``), and
:func:`fdi.ros2.diagnosis_log.write_outputs` writes its run log and events.
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Literal

from fdi._lazy import lazy_names
from fdi.errors import ExportError, RecordingError

if TYPE_CHECKING:
    from fdi.ros2.export import TOPICS, export_run
    from fdi.ros2.read import EFFORT_SOURCE_TYPES, read_recording
    from fdi.ros2.recording import Recording, RecordingCounts

# `fdi --help` builds the export command's parser (fdi.ros2.cli) without the readers
_LAZY = {
    **dict.fromkeys(("TOPICS", "export_run"), "fdi.ros2.export"),
    **dict.fromkeys(("EFFORT_SOURCE_TYPES", "read_recording"), "fdi.ros2.read"),
    **dict.fromkeys(("Recording", "RecordingCounts"), "fdi.ros2.recording"),
}

#: ROS 2 distribution -> (rosbag2 metadata version, ``rosbags`` message store name) an
#: exported bag is written for. Humble's ``ros2 bag`` reads metadata up to version 8,
#: whose QoS profiles are one YAML string; Jazzy writes version 9 (QoS profiles as a
#: list) and reads both.
DISTROS: dict[str, tuple[Literal[8, 9], str]] = {
    "humble": (8, "ROS2_HUMBLE"),
    "jazzy": (9, "ROS2_JAZZY"),
}
#: The distribution a bag is written for unless told: Humble's bags Jazzy reads too.
DEFAULT_DISTRO = "humble"

__all__ = [
    "DEFAULT_DISTRO",
    "DISTROS",
    "EFFORT_SOURCE_TYPES",
    "TOPICS",
    "ExportError",
    "Recording",
    "RecordingCounts",
    "RecordingError",
    "export_run",
    "read_recording",
]

__getattr__, __dir__ = lazy_names(__name__, _LAZY, __all__)
