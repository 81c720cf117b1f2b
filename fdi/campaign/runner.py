"""Run a campaign into a dataset folder, on any executor, resumably.

:func:`run_campaign` plans every run first (all errors before any run starts),
fits each distinct base scenario of the runs still to do once with
:func:`fdi.fit` (:mod:`fdi.campaign.fits`: the model, the Kalman intensity, the
normalisation and the thresholds, through the one fit cache), groups the runs
still to do into lockstep batches of one robot and time grid, and hands the
batches to an executor: a local process pool by default, or any
:class:`concurrent.futures.Executor` (e.g. a Dask cluster's). Workers write the
logs and return only manifest rows, so the parent's memory does not grow with
the logs. Re-running into the same folder skips the runs whose log is
complete, redoes the partial and failed ones, and never writes a run twice.
Batches are as wide as the caps allow (:func:`fdi.campaign.estimate.batch_rows`); an
interrupted campaign (Ctrl-C) keeps every run whose batch has finished its loop,
its workers writing the remaining logs before they exit; a killed one (SIGKILL)
loses the batches in flight.
"""

from __future__ import annotations

import fcntl
import json
import os
import resource
import shutil
import sys
import time
import warnings
from collections.abc import Generator, Iterator
from concurrent.futures import FIRST_COMPLETED, Executor, Future, wait
from concurrent.futures.process import BrokenProcessPool
from contextlib import contextmanager
from pathlib import Path
from typing import Any, TextIO

import fdi
from fdi._output import check_folder, write_bytes, write_text
from fdi.campaign.estimate import batch_rows, record_batches
from fdi.campaign.executors import local_executor
from fdi.campaign.fits import FITS, CampaignFits, fit_campaign
from fdi.campaign.options import check_count
from fdi.campaign.plan import CampaignPlan, PlannedRun, budget_text, make_plan
from fdi.campaign.progress import Progress
from fdi.campaign.result import CampaignResult, diagnosis_table
from fdi.campaign.spec import CampaignSpec, load_campaign
from fdi.campaign.worker import Task, TaskItem, TaskResult, _record_failure, run_task
from fdi.datasets.card import CAMPAIGN_INFO, write_card
from fdi.datasets.manifest import MANIFEST, RUNS, build_manifest, scan_runs, write_manifest
from fdi.errors import ConfigError
from fdi.io import git_revision
from fdi.records import COMPLETED_STATUSES, RUN_STATUSES

__all__ = ["CampaignResult", "run_campaign"]

#: Attempts of a batch whose worker process died before it is recorded as failed.
_ATTEMPTS = 2
_LOCK = ".campaign.lock"
#: What a campaign writes into its folder before its runs (the claim, the spec, its
#: fits, the card and manifest of no run).
_FITTED = (
    CAMPAIGN_INFO,
    "campaign.toml",
    f"{FITS}/*.json",
    MANIFEST,
    "README.md",
)


def _holds_runs(root: Path) -> bool:
    """Whether the folder holds a run's log or failure record."""
    folder = root / RUNS
    return folder.is_dir() and any(
        p.name.endswith((".mcap", ".failed.json")) for p in folder.iterdir()
    )


def run_campaign(
    spec: CampaignSpec | str | os.PathLike[str],
    out: str | os.PathLike[str],
    *,
    executor: Executor | None = None,
    workers: int | None = None,
    limit: int | None = None,
    batch_size: int | None = None,
    batch_steps: int | None = None,
    progress: bool | Progress = True,
    stream: TextIO | None = None,
) -> CampaignResult:
    """Run a campaign (or a sample of ``limit`` of its runs) into the folder ``out``.

    Args:
        spec: A :class:`CampaignSpec`, a shipped campaign name or a spec path.
        out: The dataset folder (created; re-running into it resumes).
        executor: Where batches run; default a local process pool of ``workers``.
        workers: Processes of the default pool (default: the usable cores).
        limit: Run only a sample of ``limit`` runs that keeps every label in proportion
            (:meth:`~fdi.campaign.plan.CampaignPlan.limited`).
        batch_size: Most runs per lockstep batch (one task); default: the group's runs
            shared evenly over the workers (:func:`fdi.campaign.estimate.batch_rows`),
            at most :data:`~fdi.campaign.estimate.MAX_BATCH_ROWS` rows and
            :data:`~fdi.campaign.estimate.MAX_BATCH_STEPS` run-steps per batch.
        batch_steps: Most run-steps (runs x steps) per batch when ``batch_size`` is
            not given (default: the memory cap only); narrower batches bound the
            loop time an interruption loses, at a cost in throughput.
        progress: Report progress on ``stream`` (or give a :class:`Progress`).
        stream: Where progress goes (default ``sys.stderr``).

    Returns:
        Counts, timings and the manifest path.

    Raises:
        ConfigError: On a bad spec, a folder holding another campaign, or bad options
            (``workers``, ``limit``, ``batch_size`` or ``batch_steps`` below 1: refused
            before any folder or file is made).
    """
    t0 = time.perf_counter()
    counts = dict(workers=workers, limit=limit, batch_size=batch_size, batch_steps=batch_steps)
    for key, value in counts.items():
        check_count(value, key)
    if not isinstance(spec, CampaignSpec):
        spec = load_campaign(Path(spec))
    plan = make_plan(spec).limited(limit)
    text = budget_text(plan)
    if text is not None:
        warnings.warn(text, RuntimeWarning, stacklevel=2)
    root = Path(out)
    created = not root.exists()
    try:
        check_folder(root / RUNS)  # a read-only or full disk: one line, before the work
        return _run_into(
            root, plan, executor, workers, batch_size, batch_steps, progress, stream, t0
        )
    except BaseException:
        # failed before any run was recorded (identification, calibration, a bad
        # option): a folder this call made holds nothing worth keeping
        if created and not _holds_runs(root):
            shutil.rmtree(root, ignore_errors=True)
        raise


def _run_into(
    root: Path,
    plan: CampaignPlan,
    executor: Executor | None,
    workers: int | None,
    batch_size: int | None,
    batch_steps: int | None,
    progress: bool | Progress,
    stream: TextIO | None,
    t0: float,
) -> CampaignResult:
    """The body of :func:`run_campaign` once the folder exists."""
    (root / RUNS).mkdir(exist_ok=True)
    with _locked(root):
        _claim(root, plan)
        for stale in (root / RUNS).glob("*.partial"):
            if stale.is_file():
                stale.unlink(missing_ok=True)  # runs in flight when a campaign stopped
        found = scan_runs(root)
        done = {
            k: r
            for k, r in found.items()
            if r["status"] in RUN_STATUSES and r.get("spec_hash") == plan.spec_hash
        }
        rows: dict[str, dict[str, Any]] = dict(found)
        todo_ids = [r.run_id for r in plan.runs if r.run_id not in done]
        t_fit = time.perf_counter()
        fits = fit_campaign(plan, root, only=todo_ids, stream=_fit_stream(progress, stream))
        plan = fits.plan
        todo = [r for r in plan.runs if r.run_id not in done]
        result = CampaignResult(root=root, planned=len(plan), skipped=len(plan) - len(todo))
        result.fits_made, result.fits_cached = fits.made, fits.cached
        result.fit_s = time.perf_counter() - t_fit
        slots = workers if workers is not None else (os.cpu_count() or 1)
        tasks = _tasks(plan, todo, root, batch_size, slots, batch_steps, fits)
        bar = (
            progress
            if isinstance(progress, Progress)
            else (Progress(len(todo), stream=stream) if progress else None)
        )
        finished = False
        t_runs = time.perf_counter()
        results = _execute(tasks, executor, workers, root)
        timings: list[tuple[int, int, float]] = []  # (rows simulated, steps, s) per batch
        try:
            for res in results:
                result.worker_peak_rss_bytes = max(result.worker_peak_rss_bytes, res.peak_rss_bytes)
                result.worker_cpu_s += res.cpu_s
                if res.simulated and res.steps:
                    timings.append((res.simulated, res.steps, res.wall_s))
                counts = {"ok": 0, "diverged": 0, "failed": 0}
                for row in res.rows:
                    rows[str(row["run_id"])] = row
                    counts[str(row["status"])] = counts.get(str(row["status"]), 0) + 1
                    if row.get("n_steps") is not None and row["status"] != "failed":
                        result.run_steps += int(row["n_steps"])
                # a saturated or chattering run completed: counted with the ok ones
                finished_now = sum(counts.get(k, 0) for k in COMPLETED_STATUSES)
                result.ok += finished_now
                result.diverged += counts["diverged"]
                result.failed += counts["failed"]
                if bar is not None:
                    bar.update(finished_now, counts["failed"], counts["diverged"])
            finished = True
            if timings and executor is None:  # only local pools are measured
                record_batches(plan, timings, slots)
        finally:
            if bar is not None:
                bar.close()
            if not finished:  # interrupted: logs may exist whose rows never came back
                results.close()  # stop the workers first (and remove their partial logs)
                rows.update({k: v for k, v in scan_runs(root).items() if k not in rows})
            t_manifest = time.perf_counter()
            result.runs_s = t_manifest - t_runs
            df = build_manifest(rows.values())
            result.manifest = write_manifest(df, root / MANIFEST)
            write_card(root, df)
            result.counts = {
                (str(k[0]), str(k[1])): int(v)
                for k, v in df.groupby(["label", "status"]).size().items()
            }
            result.diagnosis = diagnosis_table(df)
            result.manifest_s = time.perf_counter() - t_manifest
            result.wall_s = time.perf_counter() - t0
            result.parent_peak_rss_bytes = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss * 1024
    return result


def _fit_stream(progress: bool | Progress, stream: TextIO | None) -> TextIO | None:
    """Where the fits' lines go: the progress stream, when progress is reported."""
    if isinstance(progress, Progress):
        return progress.stream
    return (stream if stream is not None else sys.stderr) if progress else None


@contextmanager
def _locked(root: Path, wait_s: float = 30.0) -> Iterator[None]:
    """Hold an exclusive lock on the folder: one campaign writes into it at a time.

    A campaign killed a moment ago may still have workers dying (they hold the
    lock they inherited), so the lock is waited for up to ``wait_s``.
    """
    fd = os.open(root / _LOCK, os.O_RDWR | os.O_CREAT, 0o644)
    try:
        deadline = time.monotonic() + wait_s
        while True:
            try:
                fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
                break
            except BlockingIOError as e:
                if time.monotonic() > deadline:
                    raise ConfigError(
                        f"{root}: another campaign is writing into this folder", key="out"
                    ) from e
                time.sleep(0.1)
        yield
    finally:
        os.close(fd)


def _claim(root: Path, plan: CampaignPlan) -> None:
    """Record the campaign in the folder, or refuse a folder holding another one's runs.

    A folder claimed by another spec whose attempt recorded no run (it failed in
    its identification or calibration) is taken over: its claim and fits go.
    """
    info_path = root / CAMPAIGN_INFO
    if info_path.is_file():
        try:
            info = json.loads(info_path.read_text())
        except ValueError:
            info = {}
        if info.get("spec_hash") not in (None, plan.spec_hash) and not _holds_runs(root):
            # an earlier attempt failed before any run: its claim and fits are stale
            for stale in _FITTED:
                for path in root.glob(stale):
                    path.unlink(missing_ok=True)
            info_path.unlink(missing_ok=True)
        elif info.get("spec_hash") not in (None, plan.spec_hash):
            raise ConfigError(
                f"{root} holds the runs of campaign {info.get('spec', {}).get('name')!r} with "
                f"spec hash {info.get('spec_hash')}, not this spec ({plan.spec_hash}); "
                "give another --out",
                key="out",
            )
        if info_path.is_file():
            planned = info.get("planned_runs")
            if isinstance(planned, list) and not {r.run_id for r in plan.runs} <= set(planned):
                # a larger --limit: the report reads the runs of every command so far
                ids = sorted(set(planned) | {r.run_id for r in plan.runs})
                write_text(
                    info_path, json.dumps({**info, "planned_runs": ids}, indent=2, sort_keys=True)
                )
            return
    spec = plan.spec
    info = {
        "spec": spec.to_dict(),
        "spec_hash": plan.spec_hash,
        "base_scenario": plan.base.to_dict(),
        "package_version": fdi.__version__,
        "git_revision": git_revision(),
        "created": time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime()),
        # the run ids the report reads (others in runs/ are left out): fdi.analysis.dataset_report
        "planned_runs": [r.run_id for r in plan.runs],
    }
    if spec.source and Path(spec.source).is_file():
        write_bytes(root / "campaign.toml", Path(spec.source).read_bytes())
    write_text(info_path, json.dumps(info, indent=2, sort_keys=True, default=str))


def _tasks(
    plan: CampaignPlan,
    todo: list[PlannedRun],
    root: Path,
    batch_size: int | None,
    slots: int = 1,
    batch_steps: int | None = None,
    fits: CampaignFits | None = None,
) -> list[Task]:
    groups: dict[tuple[Any, ...], list[PlannedRun]] = {}
    for r in todo:
        groups.setdefault(r.group, []).append(r)
    rev = git_revision()
    tasks: list[Task] = []
    for members in groups.values():
        size = (
            batch_size
            if batch_size is not None
            else batch_rows(len(members), members[0].scenario.n_steps, slots, batch_steps)
        )
        for start in range(0, len(members), size):
            items = tuple(
                TaskItem(
                    r.run_id,
                    r.scenario,
                    {
                        **r.facts,
                        "spec_hash": plan.spec_hash,
                        "scenario": plan.spec.scenario or plan.base.name,
                    },
                    None if fits is None else fits.fitted.get(r.run_id),
                )
                for r in members[start : start + size]
            )
            tasks.append(Task(len(tasks), str(root.resolve()), items, rev, fdi.__version__))
    return tasks


def _execute(
    tasks: list[Task], executor: Executor | None, workers: int | None, root: Path
) -> Generator[TaskResult, None, None]:
    """Results of every task as they finish; a dead worker's batches are retried."""
    if not tasks:
        return
    own = executor is None
    pool: Executor = local_executor(workers) if executor is None else executor
    attempts = {t.task_id: 0 for t in tasks}
    pending: dict[Future[TaskResult], Task] = {}
    queue = list(tasks)
    try:
        while queue or pending:
            for t in queue:
                attempts[t.task_id] += 1
                pending[pool.submit(run_task, t)] = t
            queue = []
            finished, _ = wait(list(pending), return_when=FIRST_COMPLETED)
            broken = False
            for fut in finished:
                task = pending.pop(fut)
                try:
                    yield fut.result()
                except BrokenProcessPool:
                    broken = True
                    if attempts[task.task_id] < _ATTEMPTS:
                        queue.append(task)
                    else:
                        yield _lost(task, root, "its worker process died")
                except Exception as e:  # a remote error (e.g. a Dask worker lost)
                    yield _lost(task, root, f"{type(e).__name__}: {e}")
            if broken and own:
                # Every pending future of a broken pool fails; make a new pool and resubmit.
                for fut, task in list(pending.items()):
                    fut.cancel()
                    queue.append(task)
                pending.clear()
                pool.shutdown(wait=False, cancel_futures=True)
                pool = local_executor(workers)
    except BaseException:  # interrupted (or the consumer stopped): drop what is in flight
        if own:
            # No cancel() here: the pool's own thread fails the pending futures when its
            # workers die, and (Python 3.11) raises if one was cancelled meanwhile.
            _terminate(pool)
            for stale in (root / RUNS).glob("*.partial"):  # logs the stopped workers left
                stale.unlink(missing_ok=True)
        else:
            for fut in pending:
                fut.cancel()
        raise
    if own:
        pool.shutdown(wait=True)


def _terminate(pool: Executor, wait_s: float = 120.0) -> None:
    """Stop a local pool and wait for its workers to end.

    Each worker gets SIGTERM: one in a batch's loop ends at once, one logging a
    batch whose loop has ended first writes its remaining logs
    (:mod:`fdi.campaign.worker`), so every finished run is kept. A worker still
    alive after ``wait_s``, or any when Ctrl-C comes again, is killed; the caller
    removes the partial logs left (the next invocation would too).
    """
    procs = list((getattr(pool, "_processes", None) or {}).values())
    for p in procs:
        p.terminate()
    try:
        deadline = time.monotonic() + wait_s
        told = False
        for p in procs:
            while p.is_alive() and time.monotonic() < deadline:
                p.join(timeout=0.25)
                if p.is_alive() and not told:
                    print(
                        "fdi: writing the logs of the runs that finished (Ctrl-C again to "
                        "drop them)",
                        file=sys.stderr,
                        flush=True,
                    )
                    told = True
    finally:  # timed out, or Ctrl-C again: no more waiting
        for p in procs:
            if p.is_alive():
                p.kill()
        for p in procs:
            p.join(timeout=10)
        pool.shutdown(wait=True)


def _lost(task: Task, root: Path, why: str) -> TaskResult:
    """Record every run of a task that could not run as failed."""
    rows = []
    for item in task.items:
        log = root / RUNS / f"{item.run_id}.mcap"
        if log.is_file():
            from fdi.datasets.manifest import row_from_log

            try:
                rows.append(row_from_log(log, root))
                continue
            except fdi.FdiError:
                pass
        rows.append(_record_failure(task, item, root, RuntimeError(why)))
    return TaskResult(task_id=task.task_id, rows=rows)
