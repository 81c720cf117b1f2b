"""Check a planned joint reference against the arm's position and velocity limits.

A violation is reported, never clipped: :func:`check_limits` lists every joint and
kind of limit that the reference leaves, with when and by how much;
:func:`require_within_limits` raises :class:`fdi.errors.LimitViolation` naming them.
"""

from __future__ import annotations

import enum
import math
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

from fdi.errors import ConfigError, LimitViolation

if TYPE_CHECKING:
    from fdi.robot import Robot
    from fdi.trajectory.reference import JointReference

__all__ = ["LimitKind", "LimitViolationRecord", "check_limits", "require_within_limits"]


class LimitKind(str, enum.Enum):
    """Which limit a reference leaves."""

    POSITION = "position"
    VELOCITY = "velocity"


@dataclass(frozen=True)
class LimitViolationRecord:
    """One joint leaving one kind of limit.

    Attributes:
        joint: Joint index from 1.
        name: Joint name.
        kind: Position or velocity.
        t_start: First sample time outside the limit, s.
        t_end: Last sample time outside the limit, s.
        peak: Value furthest outside (signed), rad or rad/s.
        limit: The bound it exceeds (signed, on the side of ``peak``), rad or rad/s.
        excess: ``|peak - limit|``, rad or rad/s.
        intervals: Number of separate stretches outside the limit.
        time_outside: Total time outside the limit, s (samples times the mean step).
    """

    joint: int
    name: str
    kind: LimitKind
    t_start: float
    t_end: float
    peak: float
    limit: float
    excess: float
    intervals: int = 1
    time_outside: float = 0.0

    def describe(self) -> str:
        """One-line description with the values in degrees (and SI in brackets)."""
        unit, si = ("deg", "rad") if self.kind is LimitKind.POSITION else ("deg/s", "rad/s")
        span = f"from t = {self.t_start:.4g} s to t = {self.t_end:.4g} s"
        if self.intervals > 1:
            span += f" in {self.intervals} stretches, {self.time_outside:.4g} s in all"
        return (
            f"joint {self.name} leaves its {self.kind.value} limit "
            f"{span}: peak {math.degrees(self.peak):.2f} {unit} against the limit "
            f"{math.degrees(self.limit):.2f} {unit}, exceeding it by "
            f"{math.degrees(self.excess):.2f} {unit} ({self.excess:.4g} {si})"
        )


def _records(
    t: np.ndarray,
    values: np.ndarray,
    lower: np.ndarray,
    upper: np.ndarray,
    kind: LimitKind,
    names: tuple[str, ...],
) -> list[LimitViolationRecord]:
    out = []
    step = float(np.mean(np.diff(t))) if len(t) > 1 else 0.0
    for j in range(values.shape[1]):
        v = values[:, j]
        # excess = max(v - upper, lower - v), positive outside
        above, below = v - upper[j], lower[j] - v
        excess = np.maximum(np.nan_to_num(above, nan=-np.inf), np.nan_to_num(below, nan=-np.inf))
        outside = excess > 0.0
        if not np.any(outside):
            continue
        idx = np.flatnonzero(outside)
        k = int(np.argmax(excess))
        limit = upper[j] if above[k] >= below[k] else lower[j]
        starts = int(outside[0]) + int(np.count_nonzero(np.diff(outside.astype(np.int8)) == 1))
        out.append(
            LimitViolationRecord(
                joint=j + 1,
                name=names[j],
                kind=kind,
                t_start=float(t[idx[0]]),
                t_end=float(t[idx[-1]]),
                peak=float(v[k]),
                limit=float(limit),
                excess=float(excess[k]),
                intervals=starts,
                time_outside=len(idx) * step,
            )
        )
    return out


def check_limits(
    robot: Robot,
    reference: JointReference,
    *,
    position: bool = True,
    velocity: bool = True,
    velocity_fraction: float = 1.0,
    position_margin: float = 0.0,
) -> list[LimitViolationRecord]:
    """List the joint limits that ``reference`` leaves (``[]`` when within all).

    Args:
        robot: The arm (``q_min``, ``q_max``, ``v_max``, ``joint_names``); unbounded
            (infinite) limits are skipped.
        reference: The planned reference.
        position: Check ``q_min <= q <= q_max``.
        velocity: Check ``|qd| <= v_max``.
        velocity_fraction: Check against ``velocity_fraction * v_max`` instead (e.g. 0.8 for
            a 20 % margin).
        position_margin: Shrink the position range by this much on each side, rad.

    Returns:
        Position records first, then velocity, each in joint order.
    """
    if not (0.0 < velocity_fraction and math.isfinite(velocity_fraction)):
        raise ConfigError(
            f"velocity_fraction must be positive, got {velocity_fraction}", key="velocity_fraction"
        )
    if not (math.isfinite(position_margin) and position_margin >= 0.0):
        raise ConfigError(
            f"position_margin must be >= 0 rad, got {position_margin}", key="position_margin"
        )
    names = tuple(robot.joint_names)
    t = np.asarray(reference.t)
    out: list[LimitViolationRecord] = []
    if position:
        lo = np.asarray(robot.q_min, float) + position_margin
        hi = np.asarray(robot.q_max, float) - position_margin
        out += _records(t, np.asarray(reference.q), lo, hi, LimitKind.POSITION, names)
    if velocity:
        vmax = velocity_fraction * np.asarray(robot.v_max, float)
        qd = np.asarray(reference.qd)
        records = _records(t, qd, -vmax, vmax, LimitKind.VELOCITY, names)
        out += records
    return out


def require_within_limits(
    robot: Robot,
    reference: JointReference,
    *,
    position: bool = True,
    velocity: bool = True,
    velocity_fraction: float = 1.0,
    position_margin: float = 0.0,
) -> None:
    """Raise unless ``reference`` stays within the limits (arguments as :func:`check_limits`).

    Raises:
        LimitViolation: One line per violated limit (joint, kind, time, excess);
            ``violations`` holds the :class:`LimitViolationRecord` list.
    """
    records = check_limits(
        robot,
        reference,
        position=position,
        velocity=velocity,
        velocity_fraction=velocity_fraction,
        position_margin=position_margin,
    )
    if records:
        lines = "\n  ".join(r.describe() for r in records)
        raise LimitViolation(
            f"the reference for {robot.name!r} leaves {len(records)} joint limit(s):\n  {lines}",
            records,
        )
