"""Turn a scenario's trajectory into the joint reference the loop tracks."""

from __future__ import annotations

import math
from collections import OrderedDict
from dataclasses import dataclass
from typing import Any

import numpy as np

from fdi.errors import ConfigError
from fdi.kinematics import Elbow
from fdi.records import Event, joint_name
from fdi.robot import Robot
from fdi.scenario import (
    DisturbanceSpec,
    Injection,
    PathKind,
    Scenario,
    TimingKind,
    TrajectorySpec,
)
from fdi.sim.reference_cache import cached_reference
from fdi.trajectory import (
    CartesianOffset,
    Circle,
    Ellipse,
    Line,
    NativeTiming,
    Path,
    Polyline,
    ProfileTiming,
    SCurve,
    Timing,
    Trapezoidal,
    check_limits,
    plan_joint_reference,
    require_within_limits,
)
from fdi.trajectory.limits import LimitViolationRecord

__all__ = ["PlannedReference", "build_path", "build_timing", "plan_reference"]

_UNIT = {"x": (1.0, 0.0, 0.0), "y": (0.0, 1.0, 0.0), "z": (0.0, 0.0, 1.0)}

#: The last few planned references of this process, by robot and by what the plan
#: depends on (a campaign's plan and its sizes plan the same base reference).
_PLANNED: OrderedDict[tuple[Any, ...], PlannedReference] = OrderedDict()
_PLANNED_MAX = 4


@dataclass(frozen=True)
class PlannedReference:
    """The sampled joint reference of a scenario, ``k dt`` for ``k < n_steps``.

    Attributes:
        q: Reference positions ``(n, nv)``, rad (with any reference disturbance).
        qd: Reference velocities ``(n, nv)``, rad/s.
        qdd: Reference accelerations ``(n, nv)``, rad/s².
        x_nominal: Nominal end-effector reference ``(n, 3)``, m (no disturbance).
        violations: Limit violations of the reference (empty unless limits are relaxed).
        events: One ``limit_violation`` event per violation, at its first time.
    """

    q: np.ndarray
    qd: np.ndarray
    qdd: np.ndarray
    x_nominal: np.ndarray
    violations: tuple[LimitViolationRecord, ...]
    events: tuple[Event, ...]


def build_path(spec: TrajectorySpec) -> Path:
    """The Cartesian path of a trajectory spec."""
    u, w = _UNIT[spec.axes[0]], _UNIT[spec.axes[1]]
    phase = math.radians(spec.phase_deg)
    if spec.path is PathKind.ELLIPSE:
        if spec.semi_axes is None:  # checked by TrajectorySpec
            raise ConfigError("an ellipse needs semi_axes", key="trajectory.semi_axes")
        a, b = spec.semi_axes
        return Ellipse(spec.center, a, b, u=u, w=w, phase=phase)
    if spec.path is PathKind.CIRCLE:
        if spec.radius is None:
            raise ConfigError("a circle needs radius", key="trajectory.radius")
        return Circle(spec.center, spec.radius, u=u, w=w, phase=phase)
    if spec.path is PathKind.LINE:
        return Line(spec.points[0], spec.points[1])
    return Polyline(spec.points)


def build_timing(spec: TrajectorySpec) -> Timing:
    """The timing law of a trajectory spec."""
    if spec.timing is TimingKind.NATIVE:
        return NativeTiming(float(spec.omega or 0.0))
    # Profiles need the path length; TrajectorySpec checked the limits exist.
    length = build_path(spec).length
    v, a = float(spec.v_max or 0.0), float(spec.a_max or 0.0)
    if spec.timing is TimingKind.TRAPEZOID:
        return ProfileTiming(Trapezoidal(length, v, a))
    return ProfileTiming(SCurve(length, v, a, float(spec.j_max or 0.0)))


def plan_reference(scenario: Scenario, robot: Robot) -> PlannedReference:
    """Plan and limit-check the joint reference of a scenario on its nominal robot.

    The last few plans of the process are kept and returned again for the same
    robot object, trajectory, reference disturbance, time grid and limit policy
    (share, do not modify, their arrays), and slow plans are kept on disk for
    the same kinematic model (:mod:`fdi.sim.reference_cache`). The reference
    disturbance (a step on the Cartesian reference) is planned into ``q``;
    ``x_nominal`` keeps the undisturbed path.

    Raises:
        UnreachableTarget: A point of the path (or of the disturbed path) is out of reach.
        LimitViolation: The reference leaves a position or velocity limit and the
            scenario does not relax limits.
        ConfigError: More than one reference disturbance.
    """
    spec = scenario.trajectory
    ref_steps = [d for d in scenario.disturbances if d.point is Injection.REFERENCE]
    if len(ref_steps) > 1:
        raise ConfigError(
            f"at most one reference disturbance per scenario, got {len(ref_steps)}",
            key="disturbances",
            source=scenario.name,
        )
    key = (
        robot,
        spec,
        tuple(ref_steps),
        scenario.dt,
        scenario.n_steps,
        scenario.relax_limits,
    )
    if key in _PLANNED:
        _PLANNED.move_to_end(key)
        return _PLANNED[key]
    planned = cached_reference(
        robot, key[1:], lambda: _plan(scenario, robot, ref_steps)
    )  # on disk too: fdi.sim.reference_cache
    _PLANNED[key] = planned
    while len(_PLANNED) > _PLANNED_MAX:
        _PLANNED.popitem(last=False)
    return planned


def _plan(scenario: Scenario, robot: Robot, ref_steps: list[DisturbanceSpec]) -> PlannedReference:
    """:func:`plan_reference` without the memory of earlier plans."""
    spec = scenario.trajectory
    offset = None
    if ref_steps:
        d = ref_steps[0]
        vector = tuple(d.size * c for c in _UNIT[d.axis])
        offset = CartesianOffset(d.t, d.end, vector)  # type: ignore[arg-type]
    times = np.arange(scenario.n_steps) * scenario.dt
    ref = plan_joint_reference(
        robot,
        build_path(spec),
        build_timing(spec),
        elbow=Elbow(spec.elbow),
        offset=offset,
        times=times,
    )
    # Limits are checked on the nominal path: the disturbance is not part of the plan.
    nominal = (
        ref
        if offset is None
        else plan_joint_reference(
            robot, build_path(spec), build_timing(spec), elbow=Elbow(spec.elbow), times=times
        )
    )
    if not scenario.relax_limits:
        require_within_limits(robot, nominal)
        violations: list[LimitViolationRecord] = []
    else:
        violations = check_limits(robot, nominal)
    events = tuple(
        Event(
            v.t_start,
            "limit_violation",
            joint_name(robot.joint_names, v.joint),
            v.excess,
            v.describe(),
            channel=v.kind.value,
        )
        for v in violations
    )
    return PlannedReference(
        q=np.asarray(ref.q),
        qd=np.asarray(ref.qd),
        qdd=np.asarray(ref.qdd),
        x_nominal=np.asarray(ref.x_nominal),
        violations=tuple(violations),
        events=events,
    )
