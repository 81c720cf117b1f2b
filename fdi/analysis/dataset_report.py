"""A dataset's report: tables as CSV, figures as PNG and SVG, ``summary.json`` and one HTML file.

::

    from fdi.analysis.dataset_report import write_report

    result = write_report("out/small")            # writes out/small/report/
    result.index                                  # .../report/index.html
    result.summary["false_alarms_per_hour"]       # per detector, with its interval

The source is a dataset folder (its run logs ``DIR/runs/*.mcap``, as ``fdi campaign
run`` lays them out) or a sequence of run logs. Of a dataset folder, only the runs
its campaign planned (``campaign.json``'s ``planned_runs``, else the manifest's
``run_id``) and whose logs carry its spec hash are read; any other log in ``runs/``
is left out with one warning and listed in ``summary["left_out"]``, and a campaign
with fewer logs than planned runs is said to be incomplete (``summary["campaign"]``,
a note in the HTML).

The report is committed by its ``index.html``. Its files are made in a scratch
folder inside the report folder, each whole or not at all (:mod:`fdi._output`);
only then is the old ``index.html`` removed, the new tables and figures renamed
into place and the new ``index.html`` last. A report stopped while it is made
(Ctrl-C, a full disk) leaves the last report whole; one stopped while its files
are renamed leaves no ``index.html``, never one beside tables of another
generation.

The runs are read a batch of :data:`BATCH` at a time (their diagnosis channels only,
:func:`~fdi.analysis.diagnosis_log.read_diagnosis`) and reduced to score rows
(:func:`~fdi.analysis.evaluation.score_runs` over the threshold factors
``factors``), isolation counts and the fault-free residuals' moments, so memory is
flat in the number of runs. The tables are the evaluation functions' own
(:mod:`fdi.analysis.report_tables`); what the runs cannot give (a false-alarm rate
without fault-free runs, detection tables without faults) is said in the HTML
and in ``summary["not_computed"]``.

A run without fault labels (no ``scenario`` in its metadata: a recording diagnosed by
``fdi diagnose``) is not scored: its alarms go to ``alarms.csv``, its diagnosis figure
to ``diagnosis_<k>.png`` and ``.svg``, and it is listed in ``summary["unlabelled"]``
(:mod:`fdi.analysis.report_unlabelled`); the labelled runs beside it are scored as above.
"""

from __future__ import annotations

import json
import os
import time
import warnings
from collections.abc import Callable, Iterator, Sequence
from concurrent.futures import ThreadPoolExecutor
from contextlib import contextmanager
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Protocol

import numpy as np

from fdi._output import (
    check_folder,
    move_into_place,
    relocated,
    replacing,
    retract,
    scratch_beside,
)
from fdi.analysis import report_unlabelled as unlabelled
from fdi.analysis.diagnosis_log import read_diagnosis, read_events
from fdi.errors import ConfigError, LogFormatError, OutputError
from fdi.records import Run

__all__ = ["BATCH", "DEFAULT_FACTORS", "ReportResult", "report_sources", "write_report"]

#: Runs read and scored together (bounds the memory: about 2 MB per 10 s run at 1 kHz).
#: Wider batches amortise the detectors' per-step passes: on 100 runs of 10 s, scoring
#: took 14.3 s in batches of 16, 6.7 s in 64 and 5.1 s in 128.
BATCH = 64
#: Threshold factors of the calibrated thresholds the ROC sweeps (1: the calibrated one).
DEFAULT_FACTORS = (0.5, 0.71, 1.0, 1.41, 2.0)
#: Where a dataset folder keeps its run logs, its manifest and its campaign record
#: (:mod:`fdi.datasets`).
_RUNS, _MANIFEST, _CAMPAIGN = "runs", "manifest.parquet", "campaign.json"


class ProgressLike(Protocol):
    """What the report reports to: :class:`fdi.campaign.progress.Progress` fits."""

    def update(self, ok: int = 0, failed: int = 0, diverged: int = 0) -> None: ...  # noqa: D102

    def close(self) -> None: ...  # noqa: D102


@dataclass(frozen=True)
class ReportResult:
    """What :func:`write_report` wrote.

    Attributes:
        out: The report folder.
        index: Its ``index.html``.
        files: Every file written, ``index.html`` first.
        summary: The headline figures, as in ``summary.json``.
        timings: Seconds per stage: ``read`` (waiting for the logs, which are read on a
            thread while the batch before is scored), ``score`` (replay and scoring),
            ``tables``, ``figures``, ``html``.
    """

    out: Path
    index: Path
    files: tuple[Path, ...]
    summary: dict[str, Any]
    timings: dict[str, float] = field(default_factory=dict)


def report_sources(source: str | os.PathLike[str] | Sequence[str | os.PathLike[str]]) -> list[Path]:
    """The run logs of a dataset folder, or the given logs, checked before any work.

    Raises:
        LogFormatError: If the folder is missing or holds no run logs in ``runs/``, or a
            log is missing or not an ``.mcap`` file.
        ConfigError: If an empty sequence is given.
    """
    if isinstance(source, str | os.PathLike):
        root = Path(source)
        if root.suffix == ".mcap":
            return report_sources([root])
        if not root.is_dir():
            raise LogFormatError(
                f"{root}: no such dataset folder; give a folder `fdi campaign run` wrote "
                "(with runs/*.mcap inside) or run logs (.mcap)"
            )
        runs = root / _RUNS
        if not runs.is_dir():
            raise LogFormatError(
                f"{root}: not a dataset folder (no {_RUNS}/ inside); give a folder "
                "`fdi campaign run` wrote, or run logs (.mcap)"
            )
        logs, left_out = _named(root, sorted(runs.glob("*.mcap")))
        if left_out:
            _warn_left_out(root, left_out, "its campaign did not plan them")
        if not logs:
            raise LogFormatError(
                f"{root}: the dataset has no run logs ({_RUNS}/*.mcap) of its campaign; run "
                f"`fdi campaign run SPEC --out {root}` to make them"
            )
        return logs
    paths = [Path(p) for p in source]
    if not paths:
        raise ConfigError("no run logs given; give a dataset folder or .mcap files", key="source")
    for p in paths:
        if p.suffix != ".mcap" or not p.is_file():
            what = "no such file" if not p.exists() else "not a run log (.mcap)"
            raise LogFormatError(f"{p}: {what}; give run logs (.mcap) or a dataset folder")
    return paths


@dataclass(frozen=True)
class _Campaign:
    """What a dataset folder says of its campaign: planned run ids, spec hash, deadline (s)."""

    planned: tuple[str, ...] | None
    spec_hash: str | None
    deadline: float | None = None


def _campaign(root: Path) -> _Campaign:
    """The planned runs: ``campaign.json``'s ``planned_runs``, else the manifest's run ids."""
    info: dict[str, Any] = {}
    try:
        loaded = json.loads((root / _CAMPAIGN).read_text(encoding="utf-8"))
        info = loaded if isinstance(loaded, dict) else {}
    except (OSError, ValueError):
        pass
    planned, spec_hash = info.get("planned_runs"), info.get("spec_hash")
    spec = info.get("spec")
    deadline = spec.get("deadline") if isinstance(spec, dict) else None
    deadline = float(deadline) if isinstance(deadline, int | float) else None
    if isinstance(planned, list):
        return _Campaign(tuple(str(r) for r in planned), spec_hash, deadline)
    if (root / _MANIFEST).is_file():
        import pyarrow.parquet as pq

        try:
            ids = pq.read_table(root / _MANIFEST, columns=["run_id"]).column("run_id")
            planned = [str(r) for r in ids.to_pylist() if r is not None]
            return _Campaign(tuple(planned), spec_hash, deadline)
        except (OSError, ValueError, KeyError) as e:
            raise LogFormatError(
                f"{root / _MANIFEST}: unreadable manifest ({e}); rebuild it with "
                f"`fdi dataset index {root}`"
            ) from e
    return _Campaign(None, spec_hash, deadline)


def _named(root: Path, logs: list[Path]) -> tuple[list[Path], list[Path]]:
    """The logs the campaign named, and the others."""
    planned = _campaign(root).planned
    if planned is None:
        return logs, []
    names = set(planned)
    return [p for p in logs if p.stem in names], [p for p in logs if p.stem not in names]


def _warn_left_out(root: Path, left_out: Sequence[Path], why: str) -> None:
    shown = ", ".join(p.name for p in left_out[:3]) + (", ..." if len(left_out) > 3 else "")
    warnings.warn(
        f"{root}: {len(left_out)} run log(s) in {_RUNS}/ left out of the report, {why}: {shown}",
        UserWarning,
        stacklevel=3,
    )


def write_report(
    source: str | os.PathLike[str] | Sequence[str | os.PathLike[str]],
    out: str | os.PathLike[str] | None = None,
    *,
    factors: Sequence[float] = DEFAULT_FACTORS,
    deadline: float | None = None,
    progress: Callable[[int], ProgressLike] | None = None,
) -> ReportResult:
    """Write the report of a dataset or of run logs into ``out``.

    Args:
        source: A dataset folder, or run logs (``.mcap``).
        out: The report folder (default: ``<dataset>/report``, or ``report`` beside
            the first log).
        factors: Threshold factors the ROC sweeps (1.0 is added when missing).
        deadline: Detection deadline after onset, s (default: the dataset's campaign
            ``deadline``, else :data:`fdi.analysis.scoring.DEADLINE_S`).
        progress: Called with the number of runs, returns what to report each
            batch to (e.g. :class:`fdi.campaign.progress.Progress`); ``None``: quiet.

    Returns:
        The folder, the files written and the headline figures.

    Raises:
        LogFormatError: On a missing folder or log, a folder without run logs, or a
            log that is no diagnosed pin-fdi run (checked on the first log before
            any work).
        ConfigError: On no logs, or a factor or deadline that is not finite and > 0.
    """
    from fdi.analysis import report_figures, report_html, report_tables
    from fdi.analysis.scoring import DEADLINE_S

    logs = report_sources(source)
    values = sorted({1.0, *(float(f) for f in factors)})
    if not all(np.isfinite(values)) or min(values) <= 0:
        raise ConfigError(f"must be finite and > 0, got {list(factors)}", key="factors")
    root = Path(source) if isinstance(source, str | os.PathLike) else None
    dataset = _campaign(root) if root is not None and root.is_dir() else None
    if deadline is None:  # the campaign's, else the default
        deadline = (dataset.deadline if dataset is not None else None) or DEADLINE_S
    deadline = float(deadline)
    if not (np.isfinite(deadline) and deadline > 0):
        raise ConfigError(f"must be finite and > 0 s, got {deadline}", key="deadline")
    first = read_diagnosis(logs[0])  # fails now on a log that is not a diagnosed run
    if not (first.metadata.get("diagnosis") or {}).get("detectors"):
        raise LogFormatError(
            f"{logs[0]}: the run was not diagnosed (no detectors in its metadata); a report "
            "needs runs with diagnosis.enabled = true"
        )
    if out is None:
        base = Path(source) if isinstance(source, str | os.PathLike) else logs[0].parent
        out_dir = (base if base.is_dir() and base.suffix != ".mcap" else logs[0].parent) / "report"
    else:
        out_dir = Path(out)
    check_folder(out_dir)  # before the work: the folder takes files
    foreign: list[Path] = []

    # the files are made in a scratch folder inside the report folder and committed by
    # _commit: an interrupted or failed report leaves the last one whole
    with scratch_beside(out_dir / "report") as work, _named_in(work, out_dir):
        timings = {"read": 0.0, "score": 0.0}
        acc = report_tables.Accumulator(factors=values, deadline=deadline)
        # runs without fault labels: counted and drawn, not scored (report_unlabelled)
        alarms: list[dict[str, Any]] = []
        infos: list[dict[str, Any]] = []
        drawn: dict[str, tuple[Path, Path]] = {}
        batches = [logs[i : i + BATCH] for i in range(0, len(logs), BATCH)]
        bar = progress(len(logs)) if progress is not None else None
        # the next batch is read on a thread while this one is scored (zstd and numpy
        # release the GIL): two batches in memory at most
        with ThreadPoolExecutor(1) as pool:
            pending = pool.submit(_read, batches[0], first)
            try:
                for k in range(len(batches)):
                    t0 = time.perf_counter()
                    batch = pending.result()
                    if k + 1 < len(batches):
                        pending = pool.submit(_read, batches[k + 1], None)
                    t1 = time.perf_counter()
                    if dataset is not None and dataset.spec_hash:
                        ours = [r for r in batch if _spec_hash(r) in (None, dataset.spec_hash)]
                        foreign += [Path(r.path or "") for r in batch if r not in ours]
                        batch = ours
                    acc.add([r for r in batch if unlabelled.is_labelled(r)])
                    for run in (r for r in batch if not unlabelled.is_labelled(r)):
                        run.events = read_events(run.path or "")
                        alarms += unlabelled.alarm_rows(run)
                        infos.append(unlabelled.run_info(run))
                        if len(drawn) < unlabelled.MAX_FIGURES:
                            stem = f"diagnosis_{len(drawn) + 1}"
                            drawn[stem] = unlabelled.write_figure(run, work / stem)
                    del batch
                    timings["read"] += t1 - t0
                    timings["score"] += time.perf_counter() - t1
                    if bar is not None:
                        bar.update(ok=len(batches[k]))
            finally:
                if bar is not None:
                    bar.close()
        t0 = time.perf_counter()
        tables = acc.tables()
        summary = report_tables.summary(acc, tables, source=_describe(source, logs))
        if foreign and root is not None:
            _warn_left_out(root, foreign, "they are another campaign's (another spec hash)")
        if dataset is not None and root is not None:
            summary = _with_campaign(summary, dataset, root, logs, foreign)
        written = report_tables.write_csv(tables, work)
        if infos:
            summary = _with_unlabelled(summary, infos, first)
            tables["alarms"] = unlabelled.alarms_table(alarms)
            written.append(work / "alarms.csv")
            with replacing(written[-1]) as tmp:
                tables["alarms"].to_csv(tmp, index=False, float_format="%.9g")
        written.append(report_tables.write_summary(summary, work))
        t1 = time.perf_counter()
        figures = report_figures.write_figures(tables, work) | drawn
        t2 = time.perf_counter()
        index = report_html.write_html(summary, tables, figures, work)
        timings.update(tables=t1 - t0, figures=t2 - t1, html=time.perf_counter() - t2)
        files = [index, *written, *(p for pair in figures.values() for p in pair)]
        files = _commit(files, out_dir)
    return ReportResult(
        out=out_dir, index=files[0], files=tuple(files), summary=summary, timings=timings
    )


def _with_unlabelled(
    summary: dict[str, Any], infos: list[dict[str, Any]], first: Run
) -> dict[str, Any]:
    """The summary with the runs without fault labels: counted apart, listed, not scored."""
    from fdi.analysis import report_tables

    out = dict(summary)
    out["runs"] = summary["runs"] + len(infos)
    out["unlabelled_runs"] = len(infos)
    out["unlabelled"] = infos
    out["not_scored_without_labels"] = list(unlabelled.NOT_SCORED)
    out["not_computed"] = [*summary["not_computed"], unlabelled.not_computed(len(infos))]
    if not out["detectors"]:  # no labelled run: the detectors the first log ran
        diag = first.metadata.get("diagnosis") or {}
        out["detectors"] = list(diag.get("detectors") or {})
        out["primary_detector"] = diag.get("primary")
    return report_tables._clean(out)


@contextmanager
def _named_in(work: Path, out_dir: Path) -> Iterator[None]:
    """Errors on a file in the scratch folder name it as it would be in the report folder."""
    try:
        yield
    except OutputError as e:
        raise relocated(e, work, out_dir) from e


def _commit(files: list[Path], out_dir: Path) -> list[Path]:
    """Move a report's files (``index.html`` first in ``files``) into ``out_dir``.

    The old ``index.html`` is removed first and the new one moved in last, so an
    interruption in between leaves no index beside tables of two generations.

    Returns:
        The files' final paths, in order.
    """
    from fdi.analysis.report_html import INDEX

    retract(out_dir / INDEX)
    final = [move_into_place(p, out_dir / p.name) for p in files[1:]]
    return [move_into_place(files[0], out_dir / INDEX), *final]


def _spec_hash(run: Run) -> str | None:
    facts = run.metadata.get("campaign")
    return facts.get("spec_hash") if isinstance(facts, dict) else None


def _with_campaign(
    summary: dict[str, Any], dataset: _Campaign, root: Path, logs: list[Path], foreign: list[Path]
) -> dict[str, Any]:
    """The summary with what the report read of the campaign and what it left out."""
    out = dict(summary)
    runs = root / _RUNS
    named = {p.name for p in logs}
    left = sorted({p.name for p in runs.glob("*.mcap")} - named | {p.name for p in foreign})
    out["left_out"] = left
    if dataset.planned is not None:
        reported = len(logs) - len(foreign)
        out["campaign"] = {
            "planned_runs": len(dataset.planned),
            "reported_runs": reported,
            "complete": reported >= len(dataset.planned),
        }
    return out


def _read(paths: Sequence[Path], first: Run | None) -> list[Run]:
    runs = [first] if first is not None else []
    return runs + [read_diagnosis(p) for p in paths[len(runs) :]]


def _describe(source: Any, logs: list[Path]) -> str:
    if isinstance(source, str | os.PathLike):
        return os.fspath(source)
    return os.fspath(logs[0]) if len(logs) == 1 else f"{len(logs)} run logs"
