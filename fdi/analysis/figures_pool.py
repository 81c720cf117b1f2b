"""Figures drawn side by side in forked worker processes, one PNG per job, in order.

Drawing a figure is Python-bound (matplotlib's ticks and text layout: about 0.4 s
of CPU for each of ``fdi run``'s eight figures here), so the figures of one call
can be spread over worker processes, at most one per job. The
workers are forked from the caller, so they inherit its imports and the runs to
draw (nothing is pickled but each job's index and the written path), and they
ignore Ctrl-C: the caller stops them when it is interrupted. A job that fails in
a worker is run again in the caller, so that its exception is raised as the
serial path raises it. Where ``fork`` is missing, or with one worker or one job,
the jobs run in the caller, in order. The files are those the serial path writes:
each job is the same call either way.
"""

from __future__ import annotations

import multiprocessing
import signal
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

from fdi.errors import ConfigError

__all__ = ["FigureJob", "run_jobs"]

#: One figure to write: a function, its positional and its keyword arguments; the
#: function returns the written path.
FigureJob = tuple[Callable[..., Path], tuple[Any, ...], dict[str, Any]]

# The jobs of the pool being run, read by its forked workers (set before they fork).
_JOBS: Sequence[FigureJob] = ()


def run_jobs(jobs: Sequence[FigureJob], workers: int = 1) -> list[Path]:
    """Run every job, in up to ``workers`` forked processes; their paths in job order.

    Args:
        jobs: The figures to write.
        workers: Processes to draw in (1: here, in order).

    Raises:
        ConfigError: If ``workers`` is below 1.
    """
    global _JOBS
    if isinstance(workers, bool) or not isinstance(workers, int) or workers < 1:
        raise ConfigError(f"must be an integer >= 1, got {workers!r}", key="workers")
    n = min(workers, len(jobs))
    if n < 2 or "fork" not in multiprocessing.get_all_start_methods():
        return [f(*args, **kwargs) for f, args, kwargs in jobs]
    _JOBS = jobs
    pool = multiprocessing.get_context("fork").Pool(n, initializer=_ignore_interrupt)
    try:
        # the last jobs (the diagnosis figures) are the longest: handed out first
        order = list(reversed(range(len(jobs))))
        done = dict(zip(order, pool.map(_run, order, chunksize=1), strict=True))
        pool.close()
    except BaseException:
        pool.terminate()
        raise
    finally:
        pool.join()
        _JOBS = ()
    out: list[Path] = []
    for i, (f, args, kwargs) in enumerate(jobs):
        path = done[i]
        out.append(path if path is not None else f(*args, **kwargs))  # its error, here
    return out


def _ignore_interrupt() -> None:
    signal.signal(signal.SIGINT, signal.SIG_IGN)


def _run(index: int) -> Path | None:
    """Job ``index`` of the pool; ``None`` when it raised (the caller runs it again)."""
    f, args, kwargs = _JOBS[index]
    try:
        return f(*args, **kwargs)
    except Exception:  # re-raised by the caller's own run of the job
        return None
