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
        # the kept Jacobians in a ring of slots, the oldest replaced first; a sample's slot
        self._ring = np.zeros((self.capacity, 6, self.nv))
        self._keys: list[bytes | None] = [None] * self.capacity
        self._slot: dict[bytes, int] = {}
        self._next = 0
        self.hits = self.misses = 0

    def __len__(self) -> int:
        return len(self._slot)

    def add(self, q: np.ndarray) -> None:
        """Compute and keep ``J(q)`` of one finite sample ``q`` ``(nv,)`` (rad)."""
        row = np.ascontiguousarray(q, dtype=np.float64)
        key = row.tobytes()
        slot = self._slot
        if key in slot or not np.isfinite(np.add.reduce(row)):
            return
        i = self._next
        old = self._keys[i]
        if old is not None:
            del slot[old]  # the oldest kept
        self._ring[i] = self.robot.jacobian(row)
        self._keys[i], slot[key] = key, i
        self._next = (i + 1) % self.capacity

    def jacobian(self, q: Any) -> np.ndarray:
        """:meth:`fdi.robot.Robot.jacobian` of ``q`` ``(nv,)`` or ``(n, nv)``, bit for bit.

        Returns ``(6, nv)`` or ``(n, 6, nv)``; the rows kept are copied, the others computed.
        """
        x = np.ascontiguousarray(q, dtype=np.float64)
        if x.ndim != 2 or x.shape[1] != self.nv:
            return self.robot.jacobian(q)  # one sample, or the robot's own shape error
        slot, robot = self._slot, self.robot
        raw, size = x.tobytes(), 8 * self.nv  # a sample's key: its row's bytes
        found = np.array(
            [slot.get(raw[i : i + size], -1) for i in range(0, len(raw), size)], dtype=np.intp
        )
        out = self._ring[np.maximum(found, 0)]  # a copy: the kept rows stay the cache's
        missed = np.flatnonzero(found < 0).tolist()
        for i in missed:
            out[i] = robot.jacobian(x[i])
        self.hits += x.shape[0] - len(missed)
        self.misses += len(missed)
        return out
