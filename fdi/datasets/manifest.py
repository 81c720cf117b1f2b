"""The dataset manifest: one row per run, built from the run's log alone.

A row holds the run's campaign facts (stored in the log as
``run.metadata["campaign"]``), what the log's summary says (status, message
count, size) and the run's scalar metrics flattened into ``metric_*`` columns.
Because a row is a function of its file (or, for a run that raised, of its
``<run id>.failed.json`` record), the manifest rebuilt from the files equals the
one the campaign wrote.

Columns (see :data:`COLUMNS`): identity (``run_id``, ``index``, ``campaign``,
``spec_hash``), scenario (``robot``, ``scenario``, ``controller``, ``seed``,
``n_steps``, ``duration_s``), labels (``label``: ``healthy`` or the fault type;
``fault_type``, ``fault_class``, ``fault_code``, ``fault_joint`` (the URDF name of
the joint the fault acts on or is sized on), ``fault_size`` in the fault's unit,
``fault_size_fraction``, ``fault_onset_s``, ``fault_duration_s``, ``fault_spec``
in the command-line form), ``split``,
``status`` (``ok``, ``saturated``, ``chattering``, ``diverged``, ``failed``:
:data:`fdi.records.RUN_STATUSES` and a run that raised) and ``error``, the file
(``file`` relative to the dataset folder, ``size_bytes``, ``message_count``),
timing (``start_time``, ``end_time`` in UTC, ``wall_s``), provenance
(``package_version``, ``git_revision``), then the metrics.
"""

from __future__ import annotations

import math
import os
from collections.abc import Iterable, Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

from fdi._output import replacing
from fdi.errors import LogFormatError
from fdi.io import McapLog
from fdi.io.run_metadata import read_json_record

__all__ = [
    "COLUMNS",
    "FAILED_SUFFIX",
    "MANIFEST",
    "RUNS",
    "TIMING_COLUMNS",
    "build_manifest",
    "failure_row",
    "read_manifest",
    "row_from_log",
    "write_manifest",
]

#: File name of the manifest inside a dataset folder.
MANIFEST = "manifest.parquet"
#: Folder of the run logs inside a dataset folder.
RUNS = "runs"
#: Suffix of the record a run that raised leaves instead of its log.
FAILED_SUFFIX = ".failed.json"

#: The fixed columns, in order; metric columns (``metric_*``) follow, sorted.
COLUMNS: tuple[str, ...] = (
    "run_id",
    "index",
    "campaign",
    "spec_hash",
    "robot",
    "scenario",
    "controller",
    "seed",
    "kind",
    "label",
    "fault_type",
    "fault_class",
    "fault_code",
    "fault_joint",
    "fault_size",
    "fault_size_fraction",
    "fault_onset_s",
    "fault_duration_s",
    "fault_spec",
    "split",
    "status",
    "error",
    "file",
    "size_bytes",
    "message_count",
    "n_steps",
    "duration_s",
    "start_time",
    "end_time",
    "wall_s",
    "package_version",
    "git_revision",
)
#: Columns that differ between two runs of the same campaign (wall-clock times).
TIMING_COLUMNS: tuple[str, ...] = ("start_time", "end_time", "wall_s")

_FAULT_KEYS = {
    "fault_type": "type",
    "fault_class": "class",
    "fault_code": "code",
    "fault_joint": "joint",
    "fault_size": "size",
    "fault_size_fraction": "size_fraction",
    "fault_onset_s": "onset_s",
    "fault_duration_s": "duration_s",
    "fault_spec": "spec",
}
# Metrics that are not one number per run (settings, per-disturbance tables).
_SKIPPED_METRICS = ("settings", "disturbances", "status", "n_steps", "duration_s", "dt_s")


def _fact_columns(facts: Mapping[str, Any]) -> dict[str, Any]:
    fault = facts.get("fault") or {}
    row = {
        "run_id": facts.get("run_id"),
        "index": facts.get("index"),
        "campaign": facts.get("campaign"),
        "spec_hash": facts.get("spec_hash"),
        "scenario": facts.get("scenario"),
        "controller": facts.get("controller"),
        "seed": facts.get("seed"),
        "kind": facts.get("kind"),
        "label": facts.get("label"),
        "split": facts.get("split"),
    }
    for col, key in _FAULT_KEYS.items():
        row[col] = fault.get(key)
    start, end = facts.get("start_ns"), facts.get("end_ns")
    row["start_time"] = start
    row["end_time"] = end
    row["wall_s"] = (end - start) / 1e9 if start is not None and end is not None else None
    return row


def row_from_log(path: str | os.PathLike[str], root: str | os.PathLike[str]) -> dict[str, Any]:
    """The manifest row of one run log.

    Args:
        path: The run's ``.mcap`` file.
        root: The dataset folder (``file`` is stored relative to it).

    Raises:
        LogFormatError: If the file is not a complete pin-fdi run log of a campaign.
    """
    path = Path(path)
    log = McapLog(path, validate_crcs=False)
    meta = read_json_record(log, "run.metadata")
    metrics = read_json_record(log, "run.metrics")
    info = log.metadata("pin-fdi")
    facts = meta.get("campaign")
    if not isinstance(facts, dict):
        raise LogFormatError(f"{path}: not a campaign run (no 'campaign' in its run.metadata)")
    row = _fact_columns(facts)
    status = info.get("status", "")
    n_steps = int(info.get("n_steps", 0))
    error = None
    if status == "diverged":
        error = f"diverged at t = {meta.get('diverged_at_s')} s: the state left its bounds"
    row.update(
        robot=meta.get("robot"),
        status=status,
        error=error,
        file=path.relative_to(root).as_posix() if path.is_relative_to(root) else str(path),
        size_bytes=path.stat().st_size,
        message_count=int(log.statistics.message_count) if log.statistics else 0,
        n_steps=n_steps,
        duration_s=round(n_steps * float(meta.get("dt", 0.0)), 9),
        package_version=meta.get("package_version"),
        git_revision=meta.get("git_revision"),
    )
    names = meta.get("joint_names")
    row.update(_flat_metrics(metrics, names if isinstance(names, list) else ()))
    return row


def failure_row(record: Mapping[str, Any]) -> dict[str, Any]:
    """The manifest row of a run that raised, from its ``.failed.json`` record."""
    row = _fact_columns(record.get("facts", {}))
    row.update(
        robot=record.get("robot"),
        status="failed",
        error=record.get("error"),
        file=None,
        size_bytes=None,
        message_count=None,
        n_steps=None,
        duration_s=record.get("duration_s"),
        package_version=record.get("package_version"),
        git_revision=record.get("git_revision"),
    )
    return row


def _flat_metrics(metrics: Mapping[str, Any], joint_names: Sequence[str] = ()) -> dict[str, Any]:
    """Scalar metrics as ``metric_<key>`` columns.

    Nested tables join their keys with ``_``; a per-joint list of numbers gives one
    column per joint, suffixed with its URDF name (``metric_joint_rmse_rad_elbow``;
    ``_1``, ``_2``, ... for a list of another length); ``diagnosis`` (one table per
    injected fault) gives the first fault's entries, its joints by name.
    """
    out: dict[str, Any] = {}

    def put(key: str, value: Any) -> None:
        if isinstance(value, Mapping):
            for k, v in value.items():
                put(f"{key}_{k}", v)
        elif isinstance(value, list):
            if key.endswith("times") or key.endswith("joints"):
                return  # event lists (e.g. false-alarm times): not one value per joint
            if value and all(isinstance(v, int | float) and not isinstance(v, bool) for v in value):
                named = len(value) == len(joint_names)
                for i, v in enumerate(value):
                    out[f"{key}_{joint_names[i] if named else i + 1}"] = float(v)
        elif isinstance(value, bool) or value is None or isinstance(value, str):
            out[key] = value
        elif isinstance(value, int | float):
            out[key] = float(value)

    for key, value in metrics.items():
        if key in _SKIPPED_METRICS:
            continue
        if key == "diagnosis" and isinstance(value, list):
            if value and isinstance(value[0], Mapping):
                put("metric_diagnosis", value[0])
            continue
        put(f"metric_{key}", value)
    return out


def build_manifest(rows: Iterable[Mapping[str, Any]]) -> pd.DataFrame:
    """The manifest DataFrame of some rows, sorted by plan index, with stable dtypes.

    After :data:`COLUMNS`, the metric columns in the order the rows give them, the
    rows taken by plan index: a run's metrics in their order, per-joint columns in
    joint-space order (``metric_joint_rmse_rad_shoulder`` before ``..._elbow``).
    """
    rows = sorted(rows, key=lambda r: (_missing(r.get("index")), _index(r.get("index"))))
    known = set(COLUMNS)
    extra = list(dict.fromkeys(k for r in rows for k in r if k not in known))
    columns = list(COLUMNS) + extra
    df = pd.DataFrame.from_records([{c: r.get(c) for c in columns} for r in rows], columns=columns)
    for c in (
        "index",
        "seed",
        "fault_code",
        "size_bytes",
        "message_count",
        "n_steps",
    ):
        df[c] = pd.array([None if _missing(v) else int(v) for v in df[c]], dtype="Int64")
    for c in (
        "fault_size",
        "fault_size_fraction",
        "fault_onset_s",
        "fault_duration_s",
        "duration_s",
        "wall_s",
    ):
        df[c] = pd.to_numeric(df[c], errors="coerce").astype("float64")
    for c in ("start_time", "end_time"):
        df[c] = pd.to_datetime(
            pd.array([None if _missing(v) else int(v) for v in df[c]], dtype="Int64"),
            unit="ns",
            utc=True,
        )
    for c in columns:
        if c.startswith("metric_") and df[c].map(_is_number_or_missing).all():
            df[c] = pd.to_numeric(df[c], errors="coerce").astype("float64")
    for c in (
        "run_id",
        "campaign",
        "spec_hash",
        "robot",
        "scenario",
        "controller",
        "kind",
        "label",
        "fault_type",
        "fault_class",
        "fault_joint",
        "fault_spec",
        "split",
        "status",
        "error",
        "file",
        "package_version",
        "git_revision",
    ):
        df[c] = df[c].astype("string")
    df = df.sort_values("index", kind="stable").reset_index(drop=True)
    return df


def _index(v: Any) -> int:
    """A row's plan index as a sort key (0 when missing)."""
    return 0 if _missing(v) else int(v)


def _missing(v: Any) -> bool:
    return v is None or (isinstance(v, float) and math.isnan(v)) or v is pd.NA


def _is_number_or_missing(v: Any) -> bool:
    return _missing(v) or (isinstance(v, int | float | np.number) and not isinstance(v, bool))


def write_manifest(df: pd.DataFrame, path: str | os.PathLike[str]) -> Path:
    """Write the manifest as Parquet, whole or not at all (:func:`fdi._output.replacing`)."""
    path = Path(path)
    with replacing(path) as tmp:
        df.to_parquet(tmp, index=False, engine="pyarrow")
    return path


def read_manifest(path: str | os.PathLike[str]) -> pd.DataFrame:
    """Read a manifest written by :func:`write_manifest`.

    Raises:
        LogFormatError: If the file is missing or is not a Parquet file.
    """
    path = Path(path)
    if not path.is_file():
        raise LogFormatError(f"{path}: no manifest; rebuild it with `fdi dataset index`")
    try:
        return pd.read_parquet(path, engine="pyarrow")
    except Exception as e:  # pyarrow.ArrowInvalid and friends
        raise LogFormatError(
            f"{path}: unreadable manifest ({e}); rebuild it with `fdi dataset index`"
        ) from e
