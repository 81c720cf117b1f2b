"""The nominal robot of a run, rebuilt from its log's metadata."""

from __future__ import annotations

import functools

from fdi.errors import RobotLoadError
from fdi.records import Run
from fdi.robot import Robot

__all__ = ["load_robot", "run_robot"]


@functools.lru_cache(maxsize=8)
def load_robot(name: str, tool_frame: str | None, locked: tuple[tuple[str, float], ...]) -> Robot:
    """:meth:`Robot.load` with the ``[robot]`` table's options, loaded once per process.

    Args:
        name: Robot name or URDF path.
        tool_frame: End-effector frame, ``None`` for the robot's own.
        locked: ``(joint, position)`` pairs held fixed, rad or m, sorted.
    """
    return Robot.load(name, ee_frame=tool_frame, locked=dict(locked))


def run_robot(run: Run) -> Robot:
    """The nominal robot of a run, as its scenario built it (name or path, tool frame, locks).

    Read from ``run.metadata["scenario"]["robot"]`` (a name, a path, or a
    ``[robot]`` table), else ``run.metadata["robot"]``; loaded once per process.

    Raises:
        RobotLoadError: The run names no robot, or it does not load.
    """
    scenario = run.metadata.get("scenario")
    spec = scenario.get("robot") if isinstance(scenario, dict) else None
    if spec is None:
        spec = run.metadata.get("robot")
    if isinstance(spec, dict):
        locked = tuple(sorted((str(k), float(v)) for k, v in spec.get("locked", {}).items()))
        return load_robot(str(spec["name"]), spec.get("tool_frame"), locked)
    if not spec:
        raise RobotLoadError(f"run {run.name!r} names no robot in its metadata")
    return load_robot(str(spec), None, ())
