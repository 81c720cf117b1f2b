"""Runs and their events as pandas frames, labelled with the URDF joint names.

:func:`run_frame` (``run.to_dataframe()``) lays a run's per-step series out *wide*:
one row per control step, index ``t`` (s), and two column levels, ``series`` and
``channel``::

    series    q                     gains                 ee_pos  nis  alarm:cusum
    channel   shoulder  elbow  ...  shoulder/Kp  ...      x  ...  ""   residual:shoulder ...

A per-joint series has one column per joint, named by its URDF name; ``gains`` one
per joint and gain (``"<joint>/Kp"``, ``/Ki``, ``/Kd``); the end-effector series one
per axis (``x``, ``y``, ``z``); a per-step value one column of channel ``""``; each
detector's alarms (:attr:`fdi.records.Run.alarms`) the series ``alarm:<detector>``,
one boolean column per statistic channel (:func:`fdi.records.channel_label`).
``frame["q"]`` is then the joint positions with the joint names as columns. The
run's name, status, metadata, metrics and events ride in ``frame.attrs``, so
:func:`frame_run` (``Run.from_dataframe``) gives the run back: every array equal,
the events equal.

:func:`fdi.records.events_frame` (``fdi.events_frame``) is the events of many runs,
one row each, *long*.

The module imports nothing of :mod:`fdi.records` (whose :class:`~fdi.records.Run`
calls it): it reads a run's dataclass fields and is handed the classes to build.
"""

from __future__ import annotations

from dataclasses import asdict, fields
from typing import TYPE_CHECKING, Any

import numpy as np

from fdi.errors import FdiError

if TYPE_CHECKING:
    import pandas as pd

    from fdi.records import Run

__all__ = ["ALARM_PREFIX", "frame_run", "run_frame"]

#: Prefix of a detector's alarm series in a run frame: ``alarm:cusum``.
ALARM_PREFIX = "alarm:"
#: Channels of the end-effector series and of the gains' last axis.
_AXES = ("x", "y", "z")
_GAINS = ("Kp", "Ki", "Kd")
#: Run fields that are arrays but not per-step series of the frame.
_NOT_SERIES = ("t",)


def _channels(name: str, a: np.ndarray, joints: tuple[str, ...]) -> list[str]:
    """Column labels of series ``name`` shaped ``a (n, ...)``."""
    if a.ndim == 1:
        return [""]
    if name == "gains":
        return [f"{j}/{g}" for j in joints for g in _GAINS]
    if name in ("ee_pos", "ee_ref"):
        return list(_AXES)
    if a.ndim == 2 and a.shape[1] == len(joints):
        return list(joints)
    return [str(i) for i in range(int(np.prod(a.shape[1:])))]


def run_frame(run: Run) -> pd.DataFrame:
    """The run's per-step series as one wide frame (see the module docstring).

    Series a run does not carry (``None``) have no columns.
    """
    import pandas as pd

    joints = run.joint_names
    n = run.n_steps
    blocks: list[np.ndarray] = []
    keys: list[tuple[str, str]] = []
    series: dict[str, np.ndarray] = {}
    for f in fields(run):  # the run's own series that it carries, in field order
        a = getattr(run, f.name)
        if isinstance(a, np.ndarray) and f.name not in _NOT_SERIES:
            series[f.name] = a
    series.update({k: np.asarray(v) for k, v in run.observed.items() if k not in series})
    for name, a in series.items():
        blocks.append(a.reshape(n, -1))
        keys += [(name, c) for c in _channels(name, a, joints)]
    for det, flags in run.alarm_flags.items():
        blocks.append(np.asarray(flags, dtype=bool).reshape(n, -1))
        keys += [(ALARM_PREFIX + det, c) for c in run.channels(det)]
    columns = pd.MultiIndex.from_tuples(keys, names=["series", "channel"])
    index = pd.Index(np.asarray(run.t, dtype=np.float64), name="t")
    # one block per dtype (float, the labels' integers, the alarms' booleans), in column order
    by_dtype: dict[np.dtype[Any], list[int]] = {}
    col = 0
    spans = []
    for b in blocks:
        spans.append((b, list(range(col, col + b.shape[1]))))
        col += b.shape[1]
    for b, cols in spans:
        by_dtype.setdefault(b.dtype, []).extend(cols)
    parts = [
        pd.DataFrame(
            np.concatenate([b for b, _ in spans if b.dtype == dtype], axis=1),
            index=index,
            columns=cols,
        )
        for dtype, cols in by_dtype.items()
    ]
    frame = pd.concat(parts, axis=1) if parts else pd.DataFrame(index=index)
    frame = frame[list(range(col))] if parts else frame
    frame.columns = columns
    frame.attrs.update(
        name=run.name,
        status=run.status,
        joint_names=list(joints),
        metadata=run.metadata,
        metrics=run.metrics,
        events=[asdict(e) for e in run.events],
    )
    return frame


def frame_run(frame: pd.DataFrame, run_type: type[Run], event_type: type[Any]) -> Run:
    """The run of a :func:`run_frame` frame (``Run.from_dataframe``).

    Its series, alarms, name, status, metadata, metrics and events; each series takes
    its shape from its channels: one per joint ``(n, nv)``, ``gains`` ``(n, nv, 3)``,
    one channel ``""`` ``(n,)``, other channels ``(n, channels)``.

    Args:
        frame: The frame.
        run_type: The run class to build (:class:`fdi.records.Run`).
        event_type: Its event class (:class:`fdi.records.Event`).

    Raises:
        FdiError: If the frame's columns are not ``(series, channel)``, its index is
            not ``t``, or it lacks the joint positions ``q``.
    """
    cols = frame.columns
    if list(getattr(cols, "names", [])) != ["series", "channel"]:
        raise FdiError(
            f"a run frame has the column levels ['series', 'channel'], got {list(cols.names)}"
        )
    level = cols.get_level_values("series")
    if frame.index.name != "t" or "q" not in set(level):
        raise FdiError(
            f"a run frame is indexed by 't' and has the joint positions 'q'; index "
            f"{frame.index.name!r}, series {', '.join(dict.fromkeys(level))}"
        )
    attrs = frame.attrs
    n = len(frame.index)
    joints = frame["q"].columns.tolist()
    nv = len(joints)
    own = {f.name for f in fields(run_type)}
    kwargs: dict[str, Any] = {}
    observed: dict[str, np.ndarray] = {}
    alarms: dict[str, np.ndarray] = {}
    for name in dict.fromkeys(level):
        part = frame.iloc[:, np.flatnonzero(level == name)]
        channels = part.columns.get_level_values("channel").tolist()
        a = part.to_numpy()
        if name.startswith(ALARM_PREFIX):
            alarms[name[len(ALARM_PREFIX) :]] = np.ascontiguousarray(a, dtype=bool)
            continue
        if channels == [""]:
            a = a.reshape(n)
        elif channels == [f"{j}/{g}" for j in joints for g in _GAINS]:
            a = a.reshape(n, nv, len(_GAINS))
        (kwargs if name in own else observed)[name] = np.ascontiguousarray(a)
    return run_type(
        name=str(attrs.get("name", "")),
        t=frame.index.to_numpy(dtype=np.float64),
        events=[event_type(**e) for e in attrs.get("events", [])],
        metadata=dict(attrs.get("metadata", {})),
        metrics=dict(attrs.get("metrics", {})),
        status=str(attrs.get("status", "ok")),
        observed=observed,
        alarm_flags=alarms,
        **kwargs,
    )
