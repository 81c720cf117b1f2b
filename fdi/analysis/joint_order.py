"""The robot's joint order for tables: rows and columns keyed by joint name.

Tables and CSVs name a joint by its URDF name (:func:`fdi.records.joint_label`); sorting
those strings would put ``"elbow"`` before ``"shoulder"``. Every table of the analysis
lists joints instead in joint-space order (the URDF's actuated joints, as
``run.joint_names`` gives them), names the runs do not know after them
(alphabetically), and :data:`~fdi.records.NO_JOINT` (``"none"``) last.
"""

from __future__ import annotations

from collections.abc import Iterable, Sequence
from typing import TYPE_CHECKING, Any

from fdi.records import NO_JOINT, Run

if TYPE_CHECKING:
    import pandas as pd

__all__ = ["JOINT_COLUMNS", "joint_names_of", "joints_in_order", "joint_order", "sort_by_joint"]

#: Columns of the analysis tables that hold a joint name.
JOINT_COLUMNS = ("joint", "true", "isolated")


def joint_order(names: Iterable[str], labels: Iterable[Any] = ()) -> tuple[str, ...]:
    """Joint labels in table order: ``names``, other ``labels``, then ``"none"``.

    Args:
        names: The robot's joint names, in joint-space order (repeats are dropped).
        labels: Labels met in a table; those not in ``names`` (nor ``"none"``) follow
            the names, sorted as strings.

    Returns:
        Every name and label once, ``"none"`` last (always present).
    """
    known = [str(n) for n in dict.fromkeys(names) if str(n) != NO_JOINT]
    other = sorted({str(v) for v in labels} - set(known) - {NO_JOINT})
    return (*known, *other, NO_JOINT)


def joints_in_order(values: Iterable[Any], names: Iterable[str] = ()) -> list[Any]:
    """The distinct joint labels of ``values``, in :func:`joint_order` of ``names``.

    Without ``names``, the labels keep the order they first appear in (a table already
    sorted by :func:`sort_by_joint`), ``"none"`` last. The labels are returned as given
    (compared as strings).
    """
    present = list(dict.fromkeys(values))
    labels = [str(v) for v in present]
    rank = {j: i for i, j in enumerate(joint_order([*names, *labels]))}
    return sorted(present, key=lambda v: rank[str(v)])


def joint_names_of(runs: Iterable[Run]) -> tuple[str, ...]:
    """The joint names of some runs, each once, in the order the runs name them."""
    out: dict[str, None] = {}
    for run in runs:
        out.update(dict.fromkeys(run.joint_names))
    return tuple(out)


def sort_by_joint(
    df: pd.DataFrame,
    by: Sequence[str],
    names: Sequence[str],
    joints: Sequence[str] = JOINT_COLUMNS,
) -> pd.DataFrame:
    """``df`` sorted by the columns ``by``, those among ``joints`` in :func:`joint_order`.

    The sort is stable and the index is renumbered; the other columns of ``by`` sort
    as pandas sorts them.

    Args:
        df: A table.
        by: Its sort keys, most significant first.
        names: The robot's joint names, in joint-space order.
        joints: Which columns hold joint names.
    """
    by = [c for c in by if c in df.columns]
    if not by or not len(df):
        return df.reset_index(drop=True)
    labels = [v for c in by if c in joints for v in df[c]]
    rank = {j: i for i, j in enumerate(joint_order(names, labels))}

    def key(col: pd.Series) -> pd.Series:
        return col.map(lambda v: rank[str(v)]) if col.name in joints else col

    return df.sort_values(by, key=key, kind="stable", ignore_index=True)
