"""Campaign datasets: run logs, a Parquet manifest, a dataset card, and a loader.

A dataset folder, as ``fdi campaign run`` writes it::

    DIR/runs/<run id>.mcap     one run log each
    DIR/manifest.parquet       one row per run (see fdi.datasets.manifest)
    DIR/README.md              the dataset card
    DIR/campaign.toml, campaign.json
    DIR/fits/<fingerprint>.json  the fits the runs' diagnosis ran on (fdi.load_fitted)

``fdi.datasets.open(DIR)`` gives a :class:`Dataset`: the manifest as a pandas
DataFrame, filtering by its columns, each run as :func:`fdi.load_run` returns it,
and one series of many runs decoded in bulk. ``fdi dataset index DIR`` (or
:func:`index_dataset`) rebuilds a lost or stale manifest from the logs.
"""

from __future__ import annotations

from fdi.datasets.card import write_card
from fdi.datasets.dataset import Dataset, open_dataset
from fdi.datasets.manifest import (
    COLUMNS,
    MANIFEST,
    TIMING_COLUMNS,
    build_manifest,
    index_dataset,
    read_manifest,
    scan_runs,
    write_manifest,
)

#: ``fdi.datasets.open(DIR)``: the same as :func:`open_dataset`.
open = open_dataset  # noqa: A001

__all__ = [
    "COLUMNS",
    "MANIFEST",
    "TIMING_COLUMNS",
    "Dataset",
    "build_manifest",
    "index_dataset",
    "open",
    "open_dataset",
    "read_manifest",
    "scan_runs",
    "write_card",
    "write_manifest",
]
