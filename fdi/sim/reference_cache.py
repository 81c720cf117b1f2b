"""Planned joint references kept on disk, so that a campaign plans each trajectory once.

Planning a Cartesian task on an arm without a closed-form inverse kinematics
solves a warm-started damped-least-squares IK at every control step
(:func:`fdi.trajectory.reference.reference_from_cartesian`): about 0.2 ms a step,
2 s for a 10 s run at 1 kHz. The plan depends only on the arm's kinematic model,
the trajectory, the reference disturbance, the time grid and the limit policy,
so it is stored under ``<cache>/references/<key>.pickle`` (the cache folder of
:func:`fdi.sim.disk_cache.default_cache_dir`) with ``key`` the SHA-256 of those,
the Pinocchio model serialised whole, and of the package's source
(:func:`fdi._source_digest.source_digest`: a planner changed by other code misses).
An entry holds the arrays as computed (float64, bit for bit), so a cached plan gives
the same runs. Only plans that succeed are stored; an unreadable entry is planned again.
"""

from __future__ import annotations

import hashlib
import pickle
from collections.abc import Callable
from pathlib import Path
from typing import TYPE_CHECKING, Any

from fdi._output import write_bytes
from fdi._source_digest import source_digest
from fdi.sim.disk_cache import default_cache_dir

if TYPE_CHECKING:
    from fdi.robot import Robot

__all__ = ["REFERENCE_FORMAT", "cached_reference", "reference_key"]

#: Version of the stored entries (part of every key).
REFERENCE_FORMAT = 1
#: Plans faster than this are not stored, s (a planar 2R's closed-form plan).
_WORTH_S = 0.05


def reference_key(robot: Robot, parts: tuple[Any, ...]) -> str:
    """SHA-256 of the robot's model and end-effector frame and ``parts`` (their ``repr``)."""
    h = hashlib.sha256()
    h.update(f"reference-v{REFERENCE_FORMAT}\n{source_digest()}\n".encode())
    h.update(robot.model.saveToString().encode())
    h.update(f"\n{robot.ee_frame}\n{robot.q_min.tolist()}\n{robot.q_max.tolist()}\n".encode())
    h.update(f"{robot.v_max.tolist()}\n".encode())
    h.update(repr(parts).encode())
    return h.hexdigest()


def cached_reference(robot: Robot, parts: tuple[Any, ...], plan: Callable[[], Any]) -> Any:
    """The stored plan of ``parts`` on ``robot``, or ``plan()`` (stored when it was slow).

    Args:
        robot: The nominal arm.
        parts: What the plan depends on besides the arm (hashable, with a stable ``repr``).
        plan: Makes the plan; its exceptions propagate and nothing is stored.
    """
    import time

    path = _folder() / f"{reference_key(robot, parts)}.pickle"
    if path.is_file():
        try:
            return pickle.loads(path.read_bytes())
        except Exception:  # a truncated or foreign entry: plan again and replace it
            path.unlink(missing_ok=True)
    t0 = time.perf_counter()
    planned = plan()
    if time.perf_counter() - t0 >= _WORTH_S:
        try:
            path.parent.mkdir(parents=True, exist_ok=True)
            write_bytes(path, pickle.dumps(planned, protocol=pickle.HIGHEST_PROTOCOL))
        except OSError:  # a read-only cache: the plan still holds
            pass
    return planned


def _folder() -> Path:
    return default_cache_dir() / "references"
