"""Exceptions raised by pin-fdi.

Every error the toolkit raises on bad input derives from :class:`FdiError`;
subclasses also derive from the built-in exception that fits, so callers may
catch either. Messages name the file, key, joint or value at fault and what
would be valid.
"""

from __future__ import annotations

__all__ = [
    "ConfigError",
    "ConfigTypeError",
    "ConformanceError",
    "ExportError",
    "FdiError",
    "IdentificationError",
    "LimitViolation",
    "LogFormatError",
    "OutputError",
    "PluginError",
    "RecordingError",
    "RobotLoadError",
    "ShortDataError",
    "ThresholdOutlierError",
    "UnreachableTarget",
]


class FdiError(Exception):
    """Base class of every error raised by pin-fdi."""


class ConfigError(FdiError, ValueError):
    """A scenario, rule base or other configuration file is invalid.

    Attributes:
        detail: The message without the source and key prefix.
        key: Dotted key path of the offending entry (``""`` when the file itself is at fault).
        source: File or name the configuration came from.
    """

    def __init__(self, message: str, *, key: str = "", source: str = "") -> None:
        prefix = ""
        if source:
            prefix += f"{source}: "
        if key:
            prefix += f"{key}: "
        super().__init__(prefix + message)
        self.detail = message
        self.key = key
        self.source = source


class ConfigTypeError(ConfigError, TypeError):
    """A configuration value of the wrong type (a string for a number, a number for a table).

    Also a :class:`ConfigError` (and ``ValueError``), so callers of the TOML reader
    catch it as before, and a ``TypeError``, as Python callers expect of a wrong type.
    """


class ShortDataError(ConfigError):
    """Fault-free data too short for a fit (a detector's threshold, the observer warm-up).

    Raised where more of the same data would succeed: a caller that makes the data
    (fdi.sim.calibration) may retry on longer fault-free copies.
    """


class RobotLoadError(FdiError, ValueError):
    """A robot description cannot be loaded or is unfit for dynamics."""


class UnreachableTarget(FdiError, ValueError):
    """An inverse-kinematics target lies outside the arm's workspace."""


class LimitViolation(FdiError, ValueError):
    """A planned reference leaves a joint's position or velocity limit.

    Attributes:
        violations: One entry per violated limit (see :mod:`fdi.trajectory.limits`).
    """

    def __init__(self, message: str, violations: list | None = None) -> None:
        super().__init__(message)
        self.violations = list(violations or [])


class LogFormatError(FdiError, ValueError):
    """A run log is missing, truncated or not written by pin-fdi."""


class ConformanceError(FdiError, AssertionError):
    """A registered plugin breaks a rule of its family (``check_detector``, ``check_observer``)."""


class IdentificationError(FdiError, ValueError):
    """Runs that cannot identify a model: another robot, too few usable samples, no excitation."""


class ThresholdOutlierError(FdiError, ValueError):
    """A calibrated threshold far above its output's other channels (threshold sanity).

    Attributes:
        outliers: The flagged channels (:class:`~fdi.monitor.threshold_sanity.ThresholdOutlier`).
    """

    def __init__(self, message: str, *, outliers: tuple[object, ...] = ()) -> None:
        super().__init__(message)
        self.outliers = outliers


class RecordingError(FdiError, ValueError):
    """A ROS 2 recording is unreadable, lacks a topic or joint, or has an unsupported type."""


class ExportError(FdiError, ValueError):
    """A run cannot be exported: the target exists, or the run lacks what the format needs."""


class OutputError(FdiError, OSError):
    """An output file or folder cannot be written: the message names the path and the cause.

    Attributes:
        errno: The ``errno`` of the underlying ``OSError`` (0 when none).
        path: The output path (``""`` when the message names it alone).
        cause: The cause as the message says it (``"no space left on the device"``).
    """

    def __init__(self, message: str, *, errno: int = 0, path: str = "", cause: str = "") -> None:
        super().__init__(message)
        self.errno = errno
        self.path = path
        self.cause = cause


class PluginError(ConfigError, ImportError):
    """A plugin that does not load or register: an ``fdi.*`` entry point, or an entry refused.

    A :class:`ConfigError` (a ``ValueError``) for a refused entry (a name taken, a
    missing method, a wrong signature), and an ``ImportError`` for an entry point
    that does not import.
    """
