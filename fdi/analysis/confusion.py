"""Isolation confusion tables: true × isolated fault class, or joint, over runs.

Counts come from the runs' online diagnosis (``run.metrics["diagnosis"]``: each
injected fault with the class and joint its isolation named, those of the
primary detector's detections). The residuals cannot tell some classes apart
(:mod:`fdi.isolate.signatures`); such pairs are marked, so that a reader sees
which errors are structural rather than the isolator's.
"""

from __future__ import annotations

from collections.abc import Iterable, Sequence
from typing import TYPE_CHECKING, Any

from fdi.analysis.joint_order import sort_by_joint
from fdi.records import NO_JOINT, Run, joint_label

if TYPE_CHECKING:
    import pandas as pd

__all__ = ["NON_ISOLABLE_CLASSES", "confusion", "same_group", "sort_confusion"]

#: Fault classes the residuals cannot tell apart (:mod:`fdi.isolate.signatures`): an
#: actuator bias and an external step on one joint are the same torque; a collision
#: pushing along gravity at the tool (external) and a payload (model change) too.
NON_ISOLABLE_CLASSES: tuple[frozenset[str], ...] = (
    frozenset({"actuator", "external"}),
    frozenset({"external", "model_change"}),
)


def same_group(true: str, isolated: str | None) -> bool:
    """Whether an isolated class counts as right: the true class, or one of its pair.

    Grouped scoring: the pairs of :data:`NON_ISOLABLE_CLASSES` count as one group, so
    an actuator fault isolated as external (or the reverse) is right and a sensor
    fault isolated as actuator is wrong; ``None`` (not isolated) is wrong.

    Args:
        true: The injected fault's class value.
        isolated: The isolated class value, or ``None``.
    """
    if isolated is None:
        return False
    return isolated == true or frozenset({true, isolated}) in NON_ISOLABLE_CLASSES


def confusion(runs: Iterable[Run], axis: str = "class") -> pd.DataFrame:
    """Isolation confusion counts, ``true`` × ``isolated``, from the runs' online diagnosis.

    Args:
        runs: Diagnosed runs.
        axis: ``"class"`` (fault class, ``"none"`` when not isolated) or ``"joint"``
            (the URDF joint name, ``"none"`` for a fault of no single joint or no
            isolation).

    Returns:
        Rows ``true``, ``isolated``, ``count``, ``non_isolable`` (a pair of distinct
        classes the residuals cannot tell apart, :data:`NON_ISOLABLE_CLASSES`; for
        joints, a fault of no single joint), sorted by ``true`` then ``isolated``:
        classes alphabetically, joints in the runs' joint order with ``"none"`` last
        (:mod:`fdi.analysis.joint_order`). Pivot with
        ``df.pivot(index="true", columns="isolated", values="count")``.
    """
    import pandas as pd

    if axis not in ("class", "joint"):
        raise ValueError(f"axis must be 'class' or 'joint', got {axis!r}")
    counts: dict[tuple[Any, Any], int] = {}
    order: dict[str, None] = {}  # the runs' joint names, each once
    for run in runs:
        order.update(dict.fromkeys(run.joint_names))
        for e in run.metrics.get("diagnosis") or []:
            if axis == "class":
                key = (e["fault_class"], e.get("isolated_class") or "none")
            else:
                names = run.joint_names
                key = (
                    joint_label(names, e.get("joint")),
                    joint_label(names, e.get("isolated_joint")),
                )
            counts[key] = counts.get(key, 0) + 1
    rows = []
    for (true, iso), n in counts.items():
        if axis == "class":
            marked = true != iso and frozenset({true, iso}) in NON_ISOLABLE_CLASSES
        else:
            marked = true == NO_JOINT
        rows.append(dict(true=true, isolated=iso, count=n, non_isolable=marked))
    df = pd.DataFrame(rows, columns=["true", "isolated", "count", "non_isolable"])
    return sort_confusion(df, axis, tuple(order))


def sort_confusion(df: pd.DataFrame, axis: str, joint_names: Sequence[str]) -> pd.DataFrame:
    """Confusion rows sorted by ``true``, ``isolated``: classes as strings, joints in order."""
    if axis == "joint":
        return sort_by_joint(df, ("true", "isolated"), joint_names)
    key = df["true"].astype(str) + "\0" + df["isolated"].astype(str)
    return df.iloc[key.argsort(kind="stable")].reset_index(drop=True)
