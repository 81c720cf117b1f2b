"""Check faults against a robot and a run, and resolve them to joints, frames and steps.

Everything a scenario's faults can get wrong is found here, before anything
runs: an unknown type, a joint or link that does not exist, an onset outside
the run, a window holding no control step, and what the type's entry checks
against the robot and the period (a saturation limit not below the joint's
effort limit, a sine above the Nyquist frequency). Each error is a
:class:`~fdi.errors.ConfigError` naming the key path (``faults[2].joint``) and
what would be valid.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any

import pinocchio as pin

from fdi.errors import ConfigError
from fdi.faults.parse import parse_faults
from fdi.faults.spec import FaultSpec
from fdi.robot import Robot

__all__ = ["ResolvedFault", "movable_links", "step_index", "validate_faults"]


def step_index(t: float, dt: float) -> int:
    """Index of the first control step at or after time ``t`` (s): ``ceil(t / dt)``.

    Times within 1e-9 steps of a grid point count as on it (the same rule as the
    loop's step disturbances).
    """
    return int(math.ceil(t / dt - 1e-9))


@dataclass(frozen=True)
class ResolvedFault:
    """A validated fault tied to a robot and a time grid.

    Attributes:
        spec: The fault as declared.
        index: Its position in the scenario's list of faults.
        key: Its key path, e.g. ``"faults[2]"``.
        joint: Joint-space index from 0 of the joint the fault is attributed to
            (a collision's link's parent joint), ``None`` for a payload.
        label_joints: Joints (from 0) its ground-truth label marks: the joint
            itself, or for a collision or payload every joint that carries the
            link (the torque reaches all of them).
        frame_id: Pinocchio frame of a collision's link or a payload's
            end-effector frame, else ``None``.
        k_start: First step of the window, ``ceil(t / dt)``.
        k_end: One past its last step, ``min(ceil((t + duration) / dt), n_steps)``.
    """

    spec: FaultSpec
    index: int
    key: str
    joint: int | None
    label_joints: tuple[int, ...]
    frame_id: int | None
    k_start: int
    k_end: int

    @property
    def n_window(self) -> int:
        """Number of steps in the window."""
        return self.k_end - self.k_start


def movable_links(robot: Robot) -> dict[str, int]:
    """Link and frame names a collision may name, each with its parent joint id.

    These are the frames (bodies first) moved by at least one joint.
    """
    out: dict[str, int] = {}
    frames = sorted(robot.model.frames, key=lambda f: f.type != pin.FrameType.BODY)
    for f in frames:
        if f.parentJoint > 0 and f.type in (pin.FrameType.BODY, pin.FrameType.OP_FRAME):
            out.setdefault(str(f.name), int(f.parentJoint))
    return out


def _joint_index(robot: Robot, joint: int | str, key: str, source: str) -> int:
    names = robot.joint_names
    valid = f"valid: 1..{robot.nv} or a joint name ({', '.join(names)})"
    if isinstance(joint, int):
        if not 1 <= joint <= robot.nv:
            raise ConfigError(
                f"joint {joint} does not exist on {robot.name!r}; {valid}", key=key, source=source
            )
        return joint - 1
    if joint not in names:
        raise ConfigError(
            f"joint {joint!r} does not exist on {robot.name!r}; {valid}", key=key, source=source
        )
    return names.index(joint)


def _support(robot: Robot, joint_id: int) -> tuple[int, ...]:
    """Joint-space indices (from 0) of the joints from the base to ``joint_id``."""
    model = robot.model
    return tuple(int(model.joints[j].idx_v) for j in model.supports[joint_id] if j > 0)


def _child_link(robot: Robot, joint_id: int) -> int:
    for fid, f in enumerate(robot.model.frames):
        if f.type == pin.FrameType.BODY and f.parentJoint == joint_id:
            return fid
    return int(robot.model.getFrameId(robot.model.names[joint_id]))  # its joint frame


def _resolve_where(
    robot: Robot, spec: FaultSpec, key: str, source: str
) -> tuple[int | None, tuple[int, ...], int | None]:
    """(joint, label joints, frame id) of one fault."""
    target = spec.kind.target
    if target == "tool":
        fid = robot.ee_frame_id
        return None, _support(robot, int(robot.model.frames[fid].parentJoint)), fid
    if target == "link":
        if spec.joint is not None:
            j = _joint_index(robot, spec.joint, f"{key}.joint", source)
            fid = _child_link(robot, j + 1)
        else:
            links = movable_links(robot)
            name = spec.link or robot.ee_frame
            if name not in links:
                raise ConfigError(
                    f"link {name!r} does not exist or does not move on {robot.name!r}; "
                    f"valid: {', '.join(links)}",
                    key=f"{key}.link",
                    source=source,
                )
            fid = int(robot.model.getFrameId(name))
            if robot.model.existFrame(name, pin.FrameType.BODY):
                fid = int(robot.model.getFrameId(name, pin.FrameType.BODY))
        parent = int(robot.model.frames[fid].parentJoint)
        return int(robot.model.joints[parent].idx_v), _support(robot, parent), fid
    if spec.joint is None:  # pragma: no cover - FaultSpec requires it for every other type
        raise ConfigError(f"{spec.type} needs joint", key=f"{key}.joint", source=source)
    j = _joint_index(robot, spec.joint, f"{key}.joint", source)
    return j, (j,), None


def _check_run(
    robot: Robot, spec: FaultSpec, j: int | None, duration: float, dt: float, key: str, src: str
) -> tuple[int, int]:
    """Window steps, after checking the onset, the window and the run-dependent sizes."""
    n_steps = int(round(duration / dt))
    if not 0 <= spec.t < duration:
        raise ConfigError(
            f"onset {spec.t} s is outside the run; valid: [0, {duration:.9g}) s",
            key=f"{key}.t",
            source=src,
        )
    k0 = step_index(spec.t, dt)
    k1 = n_steps if spec.duration is None else min(step_index(spec.end, dt), n_steps)
    if k0 >= n_steps:
        raise ConfigError(
            f"onset {spec.t} s is after the last control step of the run; "
            f"valid: [0, {(n_steps - 1) * dt:.9g}] s",
            key=f"{key}.t",
            source=src,
        )
    if k1 <= k0:
        raise ConfigError(
            f"the window [{spec.t:.9g}, {spec.end:.9g}) s holds no control step of dt = {dt} s; "
            f"valid: duration > {k0 * dt - spec.t:.9g} s",
            key=f"{key}.duration",
            source=src,
        )
    check = spec.kind.check_run
    if check is not None:
        try:
            check(spec, robot, j, dt)
        except ConfigError as e:
            raise ConfigError(e.detail, key=f"{key}.{e.key}" if e.key else key, source=src) from e
    return k0, k1


def validate_faults(
    faults: Sequence[FaultSpec | ResolvedFault | Mapping[str, Any] | str],
    robot: Robot,
    *,
    duration: float,
    dt: float = 1e-3,
    key: str = "faults",
    source: str = "",
) -> tuple[ResolvedFault, ...]:
    """Validate a scenario's faults and resolve their joints, frames and windows.

    Args:
        faults: Specs, scenario tables, command-line strings, or already resolved
            faults (re-checked against this robot and run).
        robot: The arm they act on.
        duration: Length of the run, s.
        dt: Control period, s.
        key: Key path of the list in the scenario (errors name ``<key>[i].<entry>``).
        source: File or name the faults came from.

    Returns:
        One resolved fault per entry, in order.

    Raises:
        ConfigError: On any bad fault (see the module docstring), naming its key.
    """
    if not (math.isfinite(duration) and duration > 0):
        raise ConfigError(f"must be > 0 s, got {duration}", key="duration", source=source)
    if not (math.isfinite(dt) and dt > 0):
        raise ConfigError(f"must be > 0 s, got {dt}", key="dt", source=source)
    specs = parse_faults(
        [f.spec if isinstance(f, ResolvedFault) else f for f in faults], key=key, source=source
    )
    out = []
    for i, spec in enumerate(specs):
        k = f"{key}[{i}]"
        joint, label_joints, fid = _resolve_where(robot, spec, k, source)
        k0, k1 = _check_run(robot, spec, joint, duration, dt, k, source)
        out.append(ResolvedFault(spec, i, k, joint, label_joints, fid, k0, k1))
    return tuple(out)
