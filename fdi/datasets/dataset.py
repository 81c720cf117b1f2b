"""Open a dataset: the manifest as a DataFrame, each run as :func:`fdi.load_run` reads it.

::

    ds = fdi.datasets.open("out/arm2dof-faults")
    ds.manifest                                   # one row per run
    hits = ds.filter(fault_class="actuator", split="test", status="ok")
    run = hits.load(hits.run_ids[0])              # a Run, as fdi.load_run returns it
    residuals = hits.series("residual")           # {run id: (n, nv) array}

:meth:`Dataset.series` reads only the channel that holds the series, decoding
whole channels with numpy (:meth:`fdi.io.McapLog.read`), several files at a time
on threads (zstd and numpy release the GIL).
"""

from __future__ import annotations

import os
from collections.abc import Callable, Iterator
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

from fdi.datasets.manifest import MANIFEST, read_manifest
from fdi.errors import ConfigError, LogFormatError
from fdi.io import McapLog, load_run
from fdi.io import runlog as _runlog
from fdi.records import Run

__all__ = ["DATASETS_ENV", "Dataset", "open_dataset", "resolve_dataset"]


def _sources() -> dict[str, list[tuple[str, str, int | None]]]:
    """Run series name -> [(topic, field, component)] from the run-log channel tables."""
    tables = (*_runlog.CHANNELS, *_runlog.CONTROLLER_CHANNELS, *_runlog.DIAGNOSIS_CHANNELS)
    out: dict[str, list[tuple[str, str, int | None]]] = {}
    for c in tables:
        for s in c.sources:
            if s.series is not None:
                out.setdefault(s.series, []).append((c.topic, s.field, s.component))
    return out


class Dataset:
    """A dataset folder and (a filtered view of) its manifest.

    Args:
        root: The dataset folder.
        manifest: Its manifest (default: read ``<root>/manifest.parquet``).
        threads: Files read at once by :meth:`series`.
    """

    def __init__(
        self,
        root: str | os.PathLike[str],
        manifest: pd.DataFrame | None = None,
        *,
        threads: int | None = None,
    ) -> None:
        self.root = Path(root)
        self.manifest = read_manifest(self.root / MANIFEST) if manifest is None else manifest
        self.threads = threads if threads is not None else min(8, (os.cpu_count() or 1) * 2)

    def __len__(self) -> int:
        return len(self.manifest)

    def __repr__(self) -> str:
        return f"Dataset({os.fspath(self.root)!r}, runs={len(self)})"

    @property
    def run_ids(self) -> list[str]:
        """Run ids in manifest order."""
        return [str(x) for x in self.manifest["run_id"]]

    def filter(self, where: Callable[[pd.DataFrame], Any] | None = None, **equals: Any) -> Dataset:
        """The runs whose manifest columns match.

        Args:
            where: A function of the manifest returning a boolean mask (e.g.
                ``lambda m: m.fault_size_fraction >= 0.05``).
            **equals: Column = value; a list, tuple or set matches any of its values.

        Raises:
            ConfigError: On a column the manifest does not have (listing them).
        """
        df = self.manifest
        mask = pd.Series(True, index=df.index)
        for col, value in equals.items():
            if col not in df.columns:
                raise ConfigError(
                    f"no manifest column {col!r}; columns: {', '.join(df.columns)}", key=col
                )
            if isinstance(value, list | tuple | set | frozenset):
                mask &= df[col].isin(list(value)).fillna(False).astype(bool)
            else:
                mask &= (df[col] == value).fillna(False).astype(bool)
        if where is not None:
            mask &= pd.Series(np.asarray(where(df), dtype=bool), index=df.index)
        return Dataset(self.root, df[mask].reset_index(drop=True), threads=self.threads)

    def path(self, run_id: str) -> Path:
        """The log file of a run.

        Raises:
            LogFormatError: If the run is not in the manifest or has no log (it failed).
        """
        rows = self.manifest.loc[self.manifest["run_id"] == run_id, "file"]
        if rows.empty:
            raise LogFormatError(f"{self.root}: no run {run_id!r} in the manifest")
        file = rows.iloc[0]
        if pd.isna(file):
            raise LogFormatError(f"{self.root}: run {run_id!r} failed and has no log")
        return self.root / str(file)

    def load(self, run_id: str) -> Run:
        """One run, as :func:`fdi.load_run` reads it."""
        return load_run(self.path(run_id))

    def __iter__(self) -> Iterator[Run]:
        """Every run that has a log, in manifest order."""
        for _, file in self._logged():
            yield load_run(self.root / file)

    def _logged(self) -> list[tuple[str, str]]:
        """``(run id, file)`` of every run that has a log, in manifest order."""
        pairs = zip(self.manifest["run_id"], self.manifest["file"], strict=True)
        return [(str(r), str(f)) for r, f in pairs if not pd.isna(f)]

    def series(self, name: str, *, run_ids: list[str] | None = None) -> dict[str, np.ndarray]:
        """One series of every run with a log, decoded from its channel alone.

        Args:
            name: A :class:`~fdi.records.Run` series (``"tau_cmd"``, ``"residual"``,
                ``"gains"``, ``"t"``, ...).
            run_ids: Runs to read (default: every run of this view that has a log).

        Returns:
            Run id -> the array, equal to ``getattr(fdi.load_run(file), name)``.

        Raises:
            ConfigError: On an unknown series name.
            LogFormatError: If a log lacks the series' channel.
        """
        sources = _sources().get(name)
        if not sources:
            raise ConfigError(
                f"unknown series {name!r}; valid: {', '.join(sorted(_sources()))}", key="series"
            )
        ids = run_ids if run_ids is not None else [r for r, _ in self._logged()]
        paths = [self.path(r) for r in ids]
        with ThreadPoolExecutor(max(1, self.threads)) as pool:
            arrays = list(pool.map(lambda p: _read_series(p, sources), paths))
        return dict(zip(ids, arrays, strict=True))

    def counts(self, by: str | list[str] = "label") -> pd.Series:
        """Runs per value of one or more manifest columns."""
        return self.manifest.groupby(by, dropna=False).size()


def _read_series(path: Path, sources: list[tuple[str, str, int | None]]) -> np.ndarray:
    log = McapLog(path, validate_crcs=False)
    topic = sources[0][0]
    if topic not in log.channels:
        raise LogFormatError(f"{path}: no channel {topic} (the run does not carry this series)")
    fields = log.read([topic])[topic].fields
    if len(sources) == 1 and sources[0][2] is None:
        return fields[sources[0][1]]
    comps = sorted(((c, fields[f]) for _, f, c in sources if c is not None), key=lambda x: x[0])
    return np.stack([a for _, a in comps], axis=-1)


def open_dataset(root: str | os.PathLike[str], **equals: Any) -> Dataset:
    """Open a dataset folder, optionally filtered by manifest columns.

    Args:
        root: The folder ``fdi campaign run`` wrote: a path, relative to the
            working directory, or relative to a folder of ``$FDI_DATASETS``
            (:func:`resolve_dataset`).
        **equals: Filters, as in :meth:`Dataset.filter`.

    Raises:
        LogFormatError: If no such folder is found, or it has no readable manifest
            (``fdi dataset index DIR`` rebuilds it).
    """
    path = resolve_dataset(root)
    if not path.is_dir():
        where = os.environ.get(DATASETS_ENV, "")
        raise LogFormatError(
            f"no dataset folder {os.fspath(root)!r}: not a folder relative to {Path.cwd()}, "
            f"nor under ${DATASETS_ENV} ({where or 'unset'}; folders separated by "
            f"{os.pathsep!r})"
        )
    ds = Dataset(path)
    return ds.filter(**equals) if equals else ds


#: Environment variable naming folders that hold datasets (``os.pathsep``-separated).
DATASETS_ENV = "FDI_DATASETS"


def resolve_dataset(root: str | os.PathLike[str]) -> Path:
    """The folder a dataset path names: as given, else under ``$FDI_DATASETS``.

    A path that is a folder as given (relative to the working directory) is that
    folder, holding a manifest or not (:class:`Dataset` says which file is
    missing). A relative path that is not is looked up under the folders of
    :data:`DATASETS_ENV` in order, the first one holding it winning. Otherwise
    the path as given is returned.
    """
    path = Path(root)
    if path.is_dir() or path.is_absolute():
        return path
    for folder in os.environ.get(DATASETS_ENV, "").split(os.pathsep):
        if folder and (Path(folder) / path).is_dir():
            return Path(folder) / path
    return path
