"""Cartesian paths, timing laws, joint-reference planning and limit checks."""

from __future__ import annotations

from fdi.trajectory.arclength import ArcLengthTable
from fdi.trajectory.limits import (
    LimitKind,
    LimitViolationRecord,
    check_limits,
    require_within_limits,
)
from fdi.trajectory.paths import Circle, Ellipse, Line, Path, Polyline
from fdi.trajectory.profiles import (
    Profile,
    SCurve,
    Trapezoidal,
    interpolation_count,
    sample_times,
)
from fdi.trajectory.reference import (
    CartesianOffset,
    JointReference,
    finite_difference,
    plan_joint_reference,
    reference_from_cartesian,
)
from fdi.trajectory.timing import CartesianSamples, NativeTiming, ProfileTiming, Timing

__all__ = [
    "ArcLengthTable",
    "CartesianOffset",
    "CartesianSamples",
    "Circle",
    "Ellipse",
    "JointReference",
    "LimitKind",
    "LimitViolationRecord",
    "Line",
    "NativeTiming",
    "Path",
    "Polyline",
    "Profile",
    "ProfileTiming",
    "SCurve",
    "Timing",
    "Trapezoidal",
    "check_limits",
    "finite_difference",
    "interpolation_count",
    "plan_joint_reference",
    "reference_from_cartesian",
    "require_within_limits",
    "sample_times",
]
