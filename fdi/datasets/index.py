"""Rebuild a dataset's manifest from its run logs (``fdi dataset index DIR``)."""

from __future__ import annotations

import json
import os
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path
from typing import Any

import pandas as pd

from fdi.datasets.manifest import (
    FAILED_SUFFIX,
    MANIFEST,
    RUNS,
    build_manifest,
    failure_row,
    row_from_log,
    write_manifest,
)
from fdi.errors import FdiError, LogFormatError

__all__ = ["index_dataset", "scan_runs"]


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
