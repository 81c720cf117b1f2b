"""A toy fault type, declared the way a user adds one: one family and one table entry.

``torque_doubling`` adds a torque offset to the command that doubles at the midpoint
of its window: ``tau = tau_cmd + size`` on ``[k0, m)`` and ``tau_cmd + 2 size`` on
``[m, k1)``, ``m = (k0 + k1) // 2``; it needs a finite window (``duration``).
"""

from __future__ import annotations

from typing import ClassVar

import numpy as np

from fdi.faults import FamilyContext, FaultClass, FaultKey, FaultKind, Items, SizeRule, Stage
from fdi.faults.sizing import size_torque

CODE = 100


class DoublingOffsets:
    """Torque offsets that double at the midpoint of their window."""

    STAGE: ClassVar[Stage] = Stage.ACTUATOR

    def __init__(self, items: Items, ctx: FamilyContext):
        self.items = items
        self.mid = (items.k0 + items.k1) // 2
        self.sel = items.active("torque_doubling")

    def reset(self) -> None:
        pass

    def enter(self, on: np.ndarray) -> None:
        self.items.set_active(on)
        self.sel = self.items.active("torque_doubling")

    def apply(self, tau: np.ndarray, k: int) -> None:
        it, sel = self.items, self.sel
        gain = np.where(k < self.mid[sel], 1.0, 2.0)  # size, then 2 size from the midpoint
        np.add.at(tau, (it.row[sel], it.joint[sel]), gain * it.size[sel])


KIND = FaultKind(
    "torque_doubling",
    FaultClass.ACTUATOR,
    CODE,
    DoublingOffsets,
    keys=(
        FaultKey("joint", "", "joint index from 1 or joint name", required=True),
        FaultKey("size", "N·m", "offset in the first half of the window", required=True),
        FaultKey("duration", "s", "length of the window", required=True),
    ),
    size=SizeRule(lambda x: x != 0.0, "any nonzero torque, N·m", size_torque, "f τ_j"),
    default_size=0.05,
    doc="tau = tau_cmd + size, then + 2 size from the window's midpoint",
)
