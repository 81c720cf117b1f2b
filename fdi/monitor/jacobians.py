"""The tool Jacobians of the samples an isolation or a re-basing will read, one per step.

The isolator (:meth:`fdi.isolate.Isolator.isolate`) and the re-basing's estimate
(:meth:`fdi.monitor.rebase.Rebaser.decide`) fit the residual with the tool point
Jacobian ``J(q_k)`` of every sample since the detection: 50 to 200 Pinocchio calls
in the one step they run at, about 1 ms on the Panda. :class:`JacobianCache`
computes each sample's ``J(q_k)`` at the step it arrives, while an isolation or a
re-basing is pending, and hands those back when the window is read. A sample is
found by its bytes (``q`` exactly as it was computed for), so a value the window
holds that was never cached (a bridged sample, an evicted one) is computed then:
the Jacobians read are :meth:`fdi.robot.Robot.jacobian`'s, bit for bit.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from fdi.robot import Robot

__all__ = ["JacobianCache"]


class JacobianCache:
    """``J(q)`` ``(6, nv)`` of recent samples, by value; the rest computed on demand.

    Args:
        robot: The model (:meth:`fdi.robot.Robot.jacobian`: end-effector frame,
            LOCAL_WORLD_ALIGNED, linear rows first).
        capacity: Samples kept; the oldest goes first.

    Attributes:
        hits: Rows read from the cache.
        misses: Rows computed when read.
    """

    def __init__(self, robot: Robot, capacity: int) -> None:
        if capacity < 1:
            raise ValueError(f"capacity must be >= 1 sample, got {capacity}")
        self.robot, self.capacity, self.nv = robot, int(capacity), robot.nv
        self._kept: dict[bytes, np.ndarray] = {}
        self.hits = self.misses = 0

    def __len__(self) -> int:
        return len(self._kept)

    def add(self, q: np.ndarray) -> None:
        """Compute and keep ``J(q)`` of one finite sample ``q`` ``(nv,)`` (rad)."""
        row = np.ascontiguousarray(q, dtype=np.float64)
        key = row.tobytes()
        kept = self._kept
        if key in kept or not np.isfinite(np.add.reduce(row)):
            return
        kept[key] = self.robot.jacobian(row)
        if len(kept) > self.capacity:
            del kept[next(iter(kept))]  # the oldest (dicts keep insertion order)

    def jacobian(self, q: Any) -> np.ndarray:
        """:meth:`fdi.robot.Robot.jacobian` of ``q`` ``(nv,)`` or ``(n, nv)``, bit for bit.

        Returns ``(6, nv)`` or ``(n, 6, nv)``; the rows kept are copied, the others computed.
        """
        x = np.ascontiguousarray(q, dtype=np.float64)
        if x.ndim != 2 or x.shape[1] != self.nv:
            return self.robot.jacobian(q)  # one sample, or the robot's own shape error
        kept, robot = self._kept, self.robot
        raw, size = x.tobytes(), 8 * self.nv  # a sample's key: its row's bytes
        found = [kept.get(raw[i : i + size]) for i in range(0, len(raw), size)]
        hits = len(found)
        for i, jac in enumerate(found):
            if jac is None:
                found[i] = robot.jacobian(x[i])
                hits -= 1
        self.hits += hits
        self.misses += x.shape[0] - hits
        if not found:
            return np.empty((0, 6, self.nv))
        return np.array(found, dtype=np.float64)  # copies: the kept rows stay the cache's
