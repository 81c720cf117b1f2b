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

:func:`events_frame` is the events of many runs, one row each, *long*: ``run``,
``time``, ``kind``, ``detector``, ``joint`` (URDF name, ``"none"`` for no single
joint), ``channel``, ``value``, ``message``.
"""

from __future__ import annotations

from collections.abc import Iterable
from dataclasses import asdict, fields
from typing import TYPE_CHECKING, Any

import numpy as np

from fdi.errors import FdiError
from fdi.records import (
    CONTROLLER_SERIES,
    DIAGNOSIS_SERIES,
    NO_JOINT,
    SERIES,
    Event,
    Run,
)

if TYPE_CHECKING:
    import pandas as pd

__all__ = ["ALARM_PREFIX", "EVENT_COLUMNS", "events_frame", "frame_run", "run_frame"]

#: Prefix of a detector's alarm series in a run frame: ``alarm:cusum``.
ALARM_PREFIX = "alarm:"
#: Columns of :func:`events_frame`, in order.
EVENT_COLUMNS = ("run", "time", "kind", "detector", "joint", "channel", "value", "message")
#: Channels of the end-effector series and of the gains' last axis.
_AXES = ("x", "y", "z")
_GAINS = ("Kp", "Ki", "Kd")
_RUN_FIELDS = frozenset(f.name for f in fields(Run))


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
    for name in (*SERIES, *CONTROLLER_SERIES, "tau_meas", *DIAGNOSIS_SERIES):
        a = getattr(run, name, None)
        if a is not None:
            series[name] = np.asarray(a)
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


def frame_run(frame: pd.DataFrame) -> Run:
    """The run of a :func:`run_frame` frame: its series, name, status, metadata and events.

    Raises:
        FdiError: If the frame lacks a series every run has, or its columns are not
            ``(series, channel)``.
    """
    cols = frame.columns
    if getattr(cols, "names", None) != ["series", "channel"]:
        raise FdiError(
            f"a run frame has the column levels ['series', 'channel'], got {list(cols.names)}"
        )
    missing = [s for s in SERIES if s not in cols.get_level_values("series")]
    if "t" != frame.index.name or missing:
        raise FdiError(
            f"a run frame is indexed by 't' and has every series of a run; "
            f"index {frame.index.name!r}, missing {', '.join(missing) or 'none'}"
        )
    attrs = frame.attrs
    n = len(frame.index)
    nv = int(np.count_nonzero(cols.get_level_values("series") == "q"))
    kwargs: dict[str, Any] = {}
    observed: dict[str, np.ndarray] = {}
    alarms: dict[str, np.ndarray] = {}
    level = cols.get_level_values("series")
    for name in dict.fromkeys(level):
        part = frame.iloc[:, np.flatnonzero(level == name)]
        block = part.to_numpy()
        if name.startswith(ALARM_PREFIX):
            alarms[name[len(ALARM_PREFIX) :]] = block.astype(bool)
            continue
        a = block.astype(np.float64) if block.dtype == object else block
        dims = {**SERIES, **CONTROLLER_SERIES, **DIAGNOSIS_SERIES}.get(name)
        if name == "tau_meas":
            dims = ("nv",)
        if dims is not None:
            shape = tuple(nv if d == "nv" else int(d) for d in dims)
            a = a.reshape((n, *shape))
        elif part.columns.get_level_values("channel").tolist() == [""]:
            a = a.reshape(n)
        if name in _RUN_FIELDS:
            kwargs[name] = np.ascontiguousarray(a)
        else:
            observed[name] = np.ascontiguousarray(a)
    return Run(
        name=str(attrs.get("name", "")),
        t=frame.index.to_numpy(dtype=np.float64),
        events=[Event(**e) for e in attrs.get("events", [])],
        metadata=dict(attrs.get("metadata", {})),
        metrics=dict(attrs.get("metrics", {})),
        status=str(attrs.get("status", "ok")),
        observed=observed,
        alarm_flags=alarms,
        **kwargs,
    )


def events_frame(runs: Run | Iterable[Run]) -> pd.DataFrame:
    """The events of ``runs``, one row each, in run then time order (long).

    Columns :data:`EVENT_COLUMNS`; ``joint`` is the URDF name, ``"none"`` for an event
    of no single joint; ``detector`` and ``channel`` are ``None`` where the event has
    none (see :class:`fdi.records.Event`).
    """
    import pandas as pd

    many: Iterable[Run] = [runs] if isinstance(runs, Run) else runs
    rows = [
        (run.name, e.time, e.kind, e.detector, e.joint or NO_JOINT, e.channel, e.value, e.message)
        for run in many
        for e in sorted(run.events, key=lambda e: e.time)
    ]
    frame = pd.DataFrame(rows, columns=list(EVENT_COLUMNS))
    return frame.astype({"time": np.float64, "value": np.float64})
