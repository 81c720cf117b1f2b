"""The unit of work of a campaign: one lockstep batch of runs, simulated and logged in a worker.

A :class:`Task` carries the scenarios of one batch (same robot and time grid)
and returns only small :class:`TaskResult` summaries: one manifest row per run.
Logs stream to ``<root>/runs/<run id>.mcap`` as each batch finishes (written as
``.partial`` and renamed by :func:`fdi.write_run`); a run whose log already
exists complete is not written again, so a task may be retried safely. A run
that raises leaves ``<run id>.failed.json`` with its error instead of a log.

A worker asked to stop (SIGTERM, :func:`stop_on_term`, which the campaign's
pool sends when the campaign is interrupted) exits at once while its batch is
in the loop, where no run is complete yet; once the loop has ended every run
of the batch is complete, so it first writes the remaining logs of the batch
and then exits. An interrupted campaign so keeps every run that finished,
however wide its batches.
"""

from __future__ import annotations

import json
import os
import resource
import signal
import time
import traceback
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from fdi._output import write_text
from fdi.datasets.manifest import FAILED_SUFFIX, RUNS, failure_row, row_from_log
from fdi.errors import FdiError
from fdi.io import write_run
from fdi.records import CONTROLLER_SERIES, SERIES, Run
from fdi.scenario import Scenario
from fdi.sim.fitted import Fitted
from fdi.sim.scene import scene_batches
from fdi.sim.simulate import simulate

__all__ = ["Task", "TaskItem", "TaskResult", "run_task", "stop_on_term"]


class _Phase:
    """What this worker process is doing, read by its SIGTERM handler."""

    writing = False  # the batch's loop has ended: its runs are being logged
    stop = False  # asked to stop once the logs are written


def stop_on_term() -> None:
    """Install the worker's SIGTERM handler (see the module docstring)."""
    signal.signal(signal.SIGTERM, _on_term)


def _on_term(signum: int, frame: Any) -> None:
    if _Phase.writing:
        _Phase.stop = True  # the batch's runs are complete: log them, then exit
        return
    os._exit(128 + signum)  # in the loop (or idle): nothing complete to keep


@dataclass(frozen=True)
class TaskItem:
    """One run of a task: its id, scenario, campaign facts and fit.

    Attributes:
        run_id: The run's id.
        scenario: Its scenario.
        facts: Its campaign facts.
        fitted: The fit its diagnosis runs on (:mod:`fdi.campaign.fits`); ``None``:
            the worker fits it (through its own fit cache).
    """

    run_id: str
    scenario: Scenario
    facts: dict[str, Any]
    fitted: Fitted | None = None


@dataclass(frozen=True)
class Task:
    """One lockstep batch.

    Attributes:
        task_id: Position of the task in its campaign run.
        root: The dataset folder.
        items: The runs, all in one simulation group.
        git_revision: Revision recorded in every log (the parent's, so that every
            worker records the same).
        package_version: pin-fdi version recorded in every log.
    """

    task_id: int
    root: str
    items: tuple[TaskItem, ...]
    git_revision: str
    package_version: str


@dataclass
class TaskResult:
    """What a worker sends back: manifest rows and its own peak memory.

    Attributes:
        task_id: The task.
        rows: One manifest row per run of the task.
        peak_rss_bytes: Peak resident memory of the worker process so far.
        wall_s: Time the task took, s.
        pid: The worker's process id.
        simulated: Runs the task simulated (not read from complete logs).
        steps: Control steps of each run.
        cpu_s: CPU time (user + system) of the task in its worker, s.
    """

    task_id: int
    rows: list[dict[str, Any]] = field(default_factory=list)
    peak_rss_bytes: int = 0
    wall_s: float = 0.0
    pid: int = 0
    simulated: int = 0
    steps: int = 0
    cpu_s: float = 0.0


def run_task(task: Task) -> TaskResult:
    """Simulate and log one task's runs (called in a worker process).

    Runs whose complete log exists are read, not rewritten. A failure inside the
    batched simulation is retried run by run, so that only the failing run is
    recorded as failed.
    """
    t0, cpu0 = time.perf_counter(), time.process_time()
    root = Path(task.root)
    runs_dir = root / RUNS
    runs_dir.mkdir(parents=True, exist_ok=True)
    rows: dict[str, dict[str, Any]] = {}
    todo = []
    for item in task.items:
        log = runs_dir / f"{item.run_id}.mcap"
        if log.is_file():
            try:
                rows[item.run_id] = row_from_log(log, root)
                continue
            except FdiError:
                log.unlink(missing_ok=True)
        todo.append(item)
    _simulate(task, todo, rows, root)
    ordered = [rows[i.run_id] for i in task.items if i.run_id in rows]
    return TaskResult(
        task_id=task.task_id,
        rows=ordered,
        peak_rss_bytes=resource.getrusage(resource.RUSAGE_SELF).ru_maxrss * 1024,
        wall_s=time.perf_counter() - t0,
        pid=os.getpid(),
        simulated=len(todo),
        steps=task.items[0].scenario.n_steps if task.items else 0,
        cpu_s=time.process_time() - cpu0,
    )


def _simulate(
    task: Task, items: list[TaskItem], rows: dict[str, dict[str, Any]], root: Path
) -> None:
    if not items:
        return
    by_name = {i.run_id: i for i in items}
    start_ns = time.time_ns()

    def on_run(run: Run) -> None:
        _Phase.writing = True  # the first finished run: the batch's loop has ended
        item = by_name[run.name]
        try:
            rows[item.run_id] = _write(task, item, run, root, start_ns)
        except Exception as e:  # the run's log could not be written: record it, go on
            rows[item.run_id] = _record_failure(task, item, root, e)
        finally:
            _release(run)

    try:
        try:
            fits = [i.fitted for i in items if i.fitted is not None]
            given = fits if len(fits) == len(items) else None
            simulate(
                [i.scenario for i in items], on_run=on_run, batch_size=len(items), fitted=given
            )
        finally:
            _Phase.writing = False
            if _Phase.stop:  # asked to stop while logging: every finished run is written
                os._exit(128 + signal.SIGTERM)
    except Exception as e:
        rest = [i for i in items if i.run_id not in rows]
        if len(items) == 1:
            rows[items[0].run_id] = _record_failure(task, items[0], root, e)
            return
        for item in rest:  # find the run that fails: one at a time
            _simulate(task, [item], rows, root)


def _write(task: Task, item: TaskItem, run: Run, root: Path, start_ns: int) -> dict[str, Any]:
    facts = dict(item.facts, start_ns=start_ns, end_ns=time.time_ns())
    run.metadata["campaign"] = facts
    run.metadata["git_revision"] = task.git_revision
    run.metadata["package_version"] = task.package_version
    path = write_run(
        run,
        root / RUNS / f"{item.run_id}.mcap",
        git_rev=task.git_revision,
        extra=scene_batches(run),
    )
    (root / RUNS / f"{item.run_id}{FAILED_SUFFIX}").unlink(missing_ok=True)
    return row_from_log(path, root)


def _release(run: Run) -> None:
    """Drop a logged run's arrays: the batch keeps its Run objects until it ends."""
    for name in ("t", *SERIES, *CONTROLLER_SERIES):
        if getattr(run, name, None) is not None:
            setattr(run, name, None)


def _record_failure(task: Task, item: TaskItem, root: Path, error: BaseException) -> dict[str, Any]:
    """Write ``<run id>.failed.json`` (atomically) and return its manifest row."""
    message = f"{type(error).__name__}: {error}"
    record = {
        "facts": dict(item.facts),
        "status": "failed",
        "error": message,
        "traceback": "".join(traceback.format_exception(error))[-4000:],
        "robot": item.scenario.robot,
        "duration_s": item.scenario.duration,
        "package_version": task.package_version,
        "git_revision": task.git_revision,
    }
    write_text(
        root / RUNS / f"{item.run_id}{FAILED_SUFFIX}", json.dumps(record, indent=1, default=str)
    )
    return failure_row(record)
