"""The diagnosis part of a run log, read alone: what scoring a run's detectors needs.

:func:`read_diagnosis` reads a run log's metadata, metrics and diagnosis channels
(residuals, observer outputs, every detector's statistic and threshold), each
of which sits in chunks of its own (:mod:`fdi.io.runlog`), and skips the
per-step state channels (reference, joint states, torques, gains, tool), which
hold most of the file. The result is a :class:`~fdi.records.Run` that
:func:`fdi.analysis.evaluation.score_runs`, :func:`~fdi.analysis.evaluation.residual_sigma`
and :func:`~fdi.analysis.confusion.confusion` score exactly as the whole run
read by :func:`fdi.load_run`:

- the diagnosis series, metadata, metrics, name and status equal the log's;
- ``t`` is the log time of the diagnosis messages, ``(log_time - EPOCH_NS) / 1e9``
  (s, to the nanosecond the log keeps; scoring reads only its order);
- the state series (``q``, ``v``, ``tau_cmd``, ...) are not read: each is a NaN view
  of its shape that holds no memory; ``events`` is empty (the events are
  rebuilt by replaying the detectors);
- a constant channel (a detector's threshold) is a zero-stride view of its first
  value at every step, as :func:`fdi.load_run` repeats it.
"""

from __future__ import annotations

import dataclasses
import os
from pathlib import Path
from typing import Any

import numpy as np

from fdi.errors import LogFormatError
from fdi.io import EPOCH_NS, McapLog
from fdi.io.detector_channels import declare_detectors
from fdi.io.run_metadata import read_info, read_json_record
from fdi.io.runlog import diagnosis_channels
from fdi.records import SERIES, Event, Run

__all__ = ["read_diagnosis", "read_events"]

#: Diagnosis series scoring never reads (the ground-truth labels: the faults are in
#: the metadata).
_SKIPPED = ("labels",)
#: The attributes of :class:`Run` proper; other series go to ``Run.observed``.
_RUN_FIELDS = frozenset(f.name for f in dataclasses.fields(Run))


def read_diagnosis(path: str | os.PathLike[str]) -> Run:
    """A run log's metadata, metrics and diagnosis channels (see the module docstring).

    Raises:
        LogFormatError: If the file is missing, not a pin-fdi run log, or a channel's
            length differs from the run's.
    """
    log = McapLog(path, validate_crcs=False)
    info = read_info(log)
    n = int(info["n_steps"])
    nv = int(info.get("nv", 0))
    metadata = read_json_record(log, "run.metadata")
    declare_detectors(log, metadata)
    wanted = [
        c
        for c in diagnosis_channels()
        if c.topic in log.channels and not all(s.series in _SKIPPED for s in c.sources)
    ]
    data = log.read([c.topic for c in wanted])
    series: dict[str, np.ndarray] = {}
    t: np.ndarray | None = None
    for c in wanted:
        arrays = data[c.topic]
        if not c.constant and t is None:
            t = (arrays.log_time.astype(np.int64) - EPOCH_NS) / 1e9
        for s in c.sources:
            if s.series is None:
                continue
            a = arrays.fields[s.field]
            if c.constant and n > 0 and a.shape[0] in (1, 2):
                a = np.broadcast_to(a[:1], (n, *a.shape[1:]))  # the value over the run
            if a.shape[0] != n:
                raise LogFormatError(f"{log.path}: {c.topic} has {a.shape[0]} of {n} steps")
            series[str(s.series)] = a
    if t is None:
        raise LogFormatError(
            f"{log.path}: the run carries no diagnosis channel to score (it ran without the "
            "diagnosis; a report needs runs with diagnosis.enabled = true)"
        )
    kwargs: dict[str, Any] = {k: _absent(n, nv, dims) for k, dims in SERIES.items()}
    kwargs.update({k: v for k, v in series.items() if k in _RUN_FIELDS})
    kwargs["observed"] = {k: v for k, v in series.items() if k not in _RUN_FIELDS}
    kwargs.update(
        name=info.get("name", ""),
        t=t,
        metadata=metadata,
        metrics=read_json_record(log, "run.metrics"),
        status=info.get("status", ""),
        path=Path(log.path),
    )
    return Run(**kwargs)


def read_events(path: str | os.PathLike[str]) -> list[Event]:
    """A run log's ``/events`` (detections, isolations, fault onsets), in log order.

    Raises:
        LogFormatError: If the file is missing, or ``/events`` does not carry events.
    """
    from fdi.io.runlog import log_events, metadata_joint_names

    log = McapLog(path, validate_crcs=False)
    return log_events(log, metadata_joint_names(read_json_record(log, "run.metadata")))


def _absent(n: int, nv: int, dims: tuple[int | str, ...]) -> np.ndarray:
    """A NaN view of shape ``(n, *dims)`` (``"nv"`` = joints) holding no memory."""
    shape = (n, *(nv if d == "nv" else int(d) for d in dims))
    return np.broadcast_to(np.float64(np.nan), shape)
