"""Step disturbances at the seed's injection points, as change points of a batch offset.

A step disturbance adds a constant to one signal between its onset and its end.
Over a batch of scenarios sharing a time grid, the sum of the active steps is a
piecewise-constant offset ``(batch, nv)`` that changes only at onset and end
steps, so the loop keeps one offset array per injection point and updates it
at those steps instead of storing a whole ``(steps, batch, nv)`` series.
"""

from __future__ import annotations

from collections import defaultdict
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from fdi.scenario import DisturbanceSpec, Injection
from fdi.sim.run import Event

__all__ = ["StepSchedule", "disturbance_events", "step_index"]


def step_index(t: float, dt: float) -> int:
    """Index of the first control step at or after time ``t`` (s)."""
    return int(np.ceil(t / dt - 1e-9))


@dataclass
class StepSchedule:
    """Offsets of one injection point over a batch, changing at known steps.

    Attributes:
        offset: Current offset ``(batch, nv)``, updated in place by :meth:`advance`.
        changes: Step index -> list of ``(row, joint mask, delta)`` to add.
    """

    offset: np.ndarray
    changes: dict[int, list[tuple[int, np.ndarray, float]]]

    @classmethod
    def build(
        cls,
        specs: Sequence[Sequence[DisturbanceSpec]],
        point: Injection,
        nv: int,
        dt: float,
        n_steps: int,
    ) -> StepSchedule | None:
        """Collect the steps of one injection point for every row of a batch.

        Args:
            specs: Per row, the disturbances of its scenario.
            point: The injection point to collect (actuator or sensor).
            nv: Number of joints.
            dt: Control period, s.
            n_steps: Steps in the run.

        Returns:
            The schedule, or ``None`` when no row has such a disturbance.
        """
        changes: dict[int, list[tuple[int, np.ndarray, float]]] = defaultdict(list)
        for row, row_specs in enumerate(specs):
            for d in row_specs:
                if d.point is not point:
                    continue
                mask = np.zeros(nv, dtype=bool)
                if d.joint is None:
                    mask[:] = True
                else:
                    mask[d.joint - 1] = True
                changes[step_index(d.t, dt)].append((row, mask, d.size))
                if d.duration is not None:
                    k_end = step_index(d.end, dt)
                    if k_end < n_steps:
                        changes[k_end].append((row, mask, -d.size))
        if not changes:
            return None
        return cls(offset=np.zeros((len(specs), nv)), changes=dict(changes))

    def advance(self, k: int) -> None:
        """Apply the changes due at step ``k``."""
        for row, mask, delta in self.changes.get(k, ()):
            self.offset[row, mask] += delta


def disturbance_events(specs: Sequence[DisturbanceSpec], duration: float) -> list[Event]:
    """Onset and end events of a scenario's disturbances, in time order."""
    events = []
    for d in specs:
        where = (
            f"{d.point.value} axis {d.axis}"
            if d.point is Injection.REFERENCE
            else (f"{d.point.value} joint {d.joint}" if d.joint else f"{d.point.value} all joints")
        )
        joint = d.joint or 0
        events.append(
            Event(
                d.t,
                "disturbance_onset",
                joint,
                d.size,
                f"{d.point.value}: step {d.size:+g} on {where}",
            )
        )
        if d.end < duration:
            events.append(
                Event(
                    d.end,
                    "disturbance_end",
                    joint,
                    d.size,
                    f"{d.point.value}: end of step on {where}",
                )
            )
    return sorted(events, key=lambda e: e.time)
