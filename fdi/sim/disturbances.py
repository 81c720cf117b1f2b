"""Step disturbances at the seed's injection points, as change points of a batch offset.

A step disturbance adds a constant to one signal between its onset and its end.
Over a batch of scenarios sharing a time grid, the sum of the active steps is a
piecewise-constant offset ``(batch, nv)`` that changes only at onset and end
steps, so the loop keeps one offset array per injection point and updates it
at those steps instead of storing a whole ``(steps, batch, nv)`` series.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from fdi.records import Event, joint_name
from fdi.scenario import DisturbanceSpec, Injection

__all__ = ["disturbance_events", "step_index"]


def step_index(t: float, dt: float) -> int:
    """Index of the first control step at or after time ``t`` (s)."""
    return int(np.ceil(t / dt - 1e-9))


def disturbance_events(
    specs: Sequence[DisturbanceSpec], duration: float, joint_names: Sequence[str]
) -> list[Event]:
    """Onset and end events of a scenario's disturbances, in time order.

    Args:
        specs: The disturbances.
        duration: The run's duration, s (an end at or after it is not reported).
        joint_names: The robot's joint names, in joint-space order.
    """
    events = []
    for d in specs:
        where = (
            f"{d.point.value} axis {d.axis}"
            if d.point is Injection.REFERENCE
            else (f"{d.point.value} joint {d.joint}" if d.joint else f"{d.point.value} all joints")
        )
        joint = joint_name(joint_names, d.joint or 0)
        events.append(
            Event(
                d.t,
                "disturbance_onset",
                joint,
                d.size,
                f"{d.point.value}: step {d.size:+g} on {where}",
                channel=d.point.value,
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
                    channel=d.point.value,
                )
            )
    return sorted(events, key=lambda e: e.time)
