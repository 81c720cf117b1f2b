"""Compile fdi's numba kernels once per pytest-xdist session, while the workers collect.

On a fresh clone numba's on-disk cache is empty, and every worker importing a kernel module
would compile the same kernels (about 12 s of CPU for all of them on this 2-core machine).
The controller instead starts one process that holds an exclusive lock on a file, imports
every module of ``fdi`` that defines a ``numba.njit`` kernel (which compiles the kernels
into numba's cache, or loads them when it is warm), and exits; each worker takes a shared
lock on that file after collecting, which waits for that process, and then loads the
kernels from the cache. Without xdist (``-n 0``), or where ``fcntl`` is missing, nothing
happens: the tests compile what they use, as users do.
"""

from __future__ import annotations

import importlib.util
import os
import subprocess
import sys
import tempfile
from pathlib import Path

import pytest

try:
    import fcntl
except ImportError:  # pragma: no cover - not on this platform
    fcntl = None  # type: ignore[assignment]

#: Environment variable naming the lock file, read by the workers.
LOCK_ENV = "FDI_TEST_NUMBA_LOCK"

_PROCESS = pytest.StashKey[subprocess.Popen[bytes]]()

# The compiling process: lock, say so, import the kernel modules, exit (which unlocks). A
# module that fails to import is left to the tests that import it to report.
_SCRIPT = """
import fcntl, importlib, sys
lock = open(sys.argv[1], "w")
fcntl.flock(lock, fcntl.LOCK_EX)
print("locked", flush=True)
for name in sys.argv[2:]:
    try:
        importlib.import_module(name)
    except Exception:
        pass
"""


def kernel_modules(package: Path) -> list[str]:
    """The modules under the ``fdi`` folder ``package`` whose source calls ``numba.njit``."""
    names = []
    for file in sorted(package.rglob("*.py")):
        if "numba.njit(" in file.read_text(encoding="utf-8"):
            parts = file.relative_to(package.parent).with_suffix("").parts
            names.append(".".join(parts))
    return names


def start(config: pytest.Config) -> None:
    """Start the compiling process in the controller of an xdist session (else nothing)."""
    if fcntl is None or hasattr(config, "workerinput"):
        return
    if not getattr(config.option, "numprocesses", None) or config.option.dist == "no":
        return
    spec = importlib.util.find_spec("fdi")
    if spec is None or spec.origin is None:
        return
    package = Path(spec.origin).parent
    modules = kernel_modules(package)
    if not modules:
        return
    fd, lock = tempfile.mkstemp(prefix="fdi-numba-", suffix=".lock")
    os.close(fd)
    env = dict(os.environ)
    env["PYTHONPATH"] = os.pathsep.join(filter(None, [str(package.parent), env.get("PYTHONPATH")]))
    proc = subprocess.Popen(
        [sys.executable, "-c", _SCRIPT, lock, *modules],
        env=env,
        stdout=subprocess.PIPE,
        stderr=subprocess.DEVNULL,
    )
    if proc.stdout is not None:
        proc.stdout.readline()  # "locked", or nothing if it died: the workers then do not wait
    os.environ[LOCK_ENV] = lock
    config.stash[_PROCESS] = proc


def wait() -> None:
    """In a worker, wait until the compiling process has exited."""
    lock = os.environ.get(LOCK_ENV)
    if fcntl is None or not lock or not os.environ.get("PYTEST_XDIST_WORKER"):
        return
    try:
        with open(lock) as held:
            fcntl.flock(held, fcntl.LOCK_SH)
    except FileNotFoundError:
        return


def stop(config: pytest.Config) -> None:
    """Reap the compiling process and remove its lock file (in the controller)."""
    proc = config.stash.get(_PROCESS, None)
    if proc is None:
        return
    proc.wait()
    if proc.stdout is not None:
        proc.stdout.close()
    Path(os.environ.pop(LOCK_ENV)).unlink(missing_ok=True)
