"""The ROS 2 distributions an exported bag can be written for.

Humble's ``ros2 bag`` reads rosbag2 metadata up to version 8, whose QoS
profiles are one YAML string; Jazzy writes version 9 (QoS profiles as a list)
and reads both. A bag for ``humble`` is therefore read by either, and is the
default.
"""

from __future__ import annotations

from typing import Literal

__all__ = ["DEFAULT_DISTRO", "DISTROS"]

#: ROS 2 distribution -> (rosbag2 metadata version, ``rosbags`` message store name).
DISTROS: dict[str, tuple[Literal[8, 9], str]] = {
    "humble": (8, "ROS2_HUMBLE"),
    "jazzy": (9, "ROS2_JAZZY"),
}

#: The distribution a bag is written for unless told.
DEFAULT_DISTRO = "humble"
