"""The error raised on a recording that cannot be read as asked."""

from __future__ import annotations

from fdi.errors import FdiError

__all__ = ["RecordingError"]


class RecordingError(FdiError, ValueError):
    """A ROS 2 recording is unreadable, lacks a topic or joint, or has an unsupported type."""
