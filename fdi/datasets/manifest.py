"""The dataset manifest: one row per run, built from the run's log alone.

:func:`index_dataset` (``fdi dataset index DIR``) rebuilds it from the run logs.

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

import json
import math
import os
from collections.abc import Iterable, Mapping, Sequence
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

from fdi._output import replacing
from fdi.errors import FdiError, LogFormatError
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
    "index_dataset",
    "read_manifest",
    "row_from_log",
    "scan_runs",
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
    "run_id", "index", "campaign", "spec_hash", "robot", "scenario", "controller", "seed",
    "kind", "label", "fault_type", "fault_class", "fault_code", "fault_joint", "fault_size",
    "fault_size_fraction", "fault_onset_s", "fault_duration_s", "fault_spec", "split",
    "status", "error", "file", "size_bytes", "message_count", "n_steps", "duration_s",
    "start_time", "end_time", "wall_s", "package_version", "git_revision",
)  # fmt: skip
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
# The fixed columns' dtypes: Int64, float64, UTC datetimes, and string for the others.
_INT_COLUMNS = ("index", "seed", "fault_code", "size_bytes", "message_count", "n_steps")
_FLOAT_COLUMNS = ("fault_size", "fault_size_fraction", "fault_onset_s", "fault_duration_s",
                  "duration_s", "wall_s")  # fmt: skip
_TIME_COLUMNS = ("start_time", "end_time")
# Metrics that are not one number per run (settings, per-disturbance tables).
_SKIPPED_METRICS = ("settings", "disturbances", "status", "n_steps", "duration_s", "dt_s")


def _fact_columns(facts: Mapping[str, Any]) -> dict[str, Any]:
    fault = facts.get("fault") or {}
    keys = ("run_id", "index", "campaign", "spec_hash", "scenario", "controller", "seed",
            "kind", "label", "split")  # fmt: skip
    row = {k: facts.get(k) for k in keys} | {c: fault.get(k) for c, k in _FAULT_KEYS.items()}
    start, end = facts.get("start_ns"), facts.get("end_ns")
    row.update(start_time=start, end_time=end)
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
    for c in _INT_COLUMNS:
        df[c] = pd.array([None if _missing(v) else int(v) for v in df[c]], dtype="Int64")
    for c in _FLOAT_COLUMNS:
        df[c] = pd.to_numeric(df[c], errors="coerce").astype("float64")
    for c in _TIME_COLUMNS:
        df[c] = pd.to_datetime(
            pd.array([None if _missing(v) else int(v) for v in df[c]], dtype="Int64"),
            unit="ns",
            utc=True,
        )
    for c in columns:
        if c.startswith("metric_") and df[c].map(_is_number_or_missing).all():
            df[c] = pd.to_numeric(df[c], errors="coerce").astype("float64")
    typed = {*_INT_COLUMNS, *_FLOAT_COLUMNS, *_TIME_COLUMNS}
    for c in (c for c in COLUMNS if c not in typed):  # the others hold text
        df[c] = df[c].astype("string")
    return df.sort_values("index", kind="stable").reset_index(drop=True)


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


def scan_runs(root: str | os.PathLike[str], *, threads: int = 4) -> dict[str, dict[str, Any]]:
    """Manifest rows of every finished run in ``<root>/runs``, by run id.

    Complete logs (``*.mcap``) give their rows; ``*.failed.json`` records give
    the rows of runs that raised (a log of the same run wins); ``*.partial``
    files (runs in flight when a campaign stopped) and unreadable logs are skipped.

    Raises:
        LogFormatError: If ``root`` has no ``runs`` folder.
    """
    root = Path(root)
    runs = root / RUNS
    if not runs.is_dir():
        raise LogFormatError(f"{root}: not a dataset folder (no {RUNS}/ inside)")
    logs = sorted(runs.glob("*.mcap"))

    def read(path: Path) -> dict[str, Any] | None:
        try:
            return row_from_log(path, root)
        except FdiError:
            return None

    with ThreadPoolExecutor(max(1, threads)) as pool:
        found = [r for r in pool.map(read, logs) if r is not None]
    rows = {str(r["run_id"]): r for r in found}
    for path in sorted(runs.glob(f"*{FAILED_SUFFIX}")):
        try:
            record = json.loads(path.read_text())
        except (OSError, ValueError):
            continue
        row = failure_row(record)
        rows.setdefault(str(row["run_id"]), row)
    return rows


def index_dataset(root: str | os.PathLike[str], *, card: bool = True) -> pd.DataFrame:
    """Rebuild ``<root>/manifest.parquet`` (and the dataset card) from the run logs.

    Returns:
        The manifest.
    """
    from fdi.datasets.card import write_card

    root = Path(root)
    df = build_manifest(scan_runs(root).values())
    write_manifest(df, root / MANIFEST)
    if card:
        write_card(root, df)
    return df
