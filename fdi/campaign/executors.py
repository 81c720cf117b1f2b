"""Executors a campaign runs on: a local process pool, or a Dask cluster.

Any :class:`concurrent.futures.Executor` works; these are the two the command
line makes. Local workers die with their parent (Linux ``PR_SET_PDEATHSIG``), so
a killed campaign leaves no orphan writing into its folder.
"""

from __future__ import annotations

import ctypes
import multiprocessing
import os
import signal
import sys
from concurrent.futures import Executor, ProcessPoolExecutor
from typing import Any

from fdi.errors import ConfigError

__all__ = ["dask_executor", "default_workers", "local_executor"]

_PR_SET_PDEATHSIG = 1


def default_workers() -> int:
    """Worker processes of the local pool: the cores this process may use."""
    try:
        return max(1, len(os.sched_getaffinity(0)))
    except AttributeError:  # pragma: no cover - not on Linux
        return max(1, os.cpu_count() or 1)


def _init_worker() -> None:
    """Pin BLAS to one thread, leave Ctrl-C to the parent, die with the parent.

    Ctrl-C sends SIGINT to the whole process group: the parent stops the pool and
    keeps the finished runs, so a worker ignores it rather than print a traceback.
    The parent stops a worker with SIGTERM, on which it first writes the logs of
    a batch whose loop has ended (:func:`fdi.campaign.worker.stop_on_term`).
    """
    from fdi.campaign.worker import stop_on_term

    for var in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
        os.environ.setdefault(var, "1")
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    stop_on_term()
    if sys.platform.startswith("linux"):
        try:
            libc = ctypes.CDLL("libc.so.6", use_errno=True)
            libc.prctl(_PR_SET_PDEATHSIG, signal.SIGKILL)
        except OSError:  # pragma: no cover - no libc: workers then outlive a killed parent
            pass


def local_executor(workers: int | None = None) -> ProcessPoolExecutor:
    """A process pool of ``workers`` processes (default :func:`default_workers`).

    Raises:
        ConfigError: If ``workers`` < 1.
    """
    n = default_workers() if workers is None else workers
    if n < 1:
        raise ConfigError(f"must be >= 1, got {n}", key="workers")
    method = "fork" if sys.platform.startswith("linux") else "spawn"
    return ProcessPoolExecutor(
        max_workers=n, mp_context=multiprocessing.get_context(method), initializer=_init_worker
    )


def dask_executor(address: str, *, timeout: str = "10s") -> tuple[Executor, Any]:
    """An executor on the Dask cluster at ``address``, and its client (close it after).

    Uses ``dask.distributed.Client(address).get_executor(pure=False)``, so that
    identical tasks are not merged.

    Args:
        address: The scheduler's address, e.g. ``tcp://10.0.0.5:8786``.
        timeout: How long to try to connect (a Dask duration).

    Raises:
        ConfigError: If Dask is not installed (naming the extra to install) or the
            scheduler cannot be reached.
    """
    try:
        from dask.distributed import Client
    except ImportError as e:
        raise ConfigError(
            "--dask needs Dask's distributed scheduler: pip install 'pin-fdi[dask]'", key="dask"
        ) from e
    try:
        client = Client(address, timeout=timeout)
    except (OSError, TimeoutError) as e:
        raise ConfigError(f"cannot reach the Dask scheduler at {address!r}: {e}", key="dask") from e
    return client.get_executor(pure=False), client
