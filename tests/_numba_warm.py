"""Compile fdi's numba kernels once per pytest-xdist session, while the workers run tests.

On a fresh clone numba's on-disk cache is empty, and every worker importing a kernel module
would compile the same kernels (about 46 s of CPU for all of them on this 2-core machine,
most of it in the chain ``fdi.monitor._step_kernel`` -> ``fdi.monitor._regular_kernel``).
The controller instead starts one process that holds an exclusive lock on one file per
kernel module (a module of ``fdi`` that defines a ``numba.njit`` kernel), imports the
modules one at a time, those another kernel module imports first, which compiles each
module's kernels into numba's cache (or loads them when it is warm), and releases a
module's lock as soon as that module is imported. Collecting the tests imports no kernel
module, so the workers start running tests at once: each worker puts a finder first on
``sys.meta_path`` that, at the first import of a kernel module, takes a shared lock on that
module's file, which waits for the compiling process to have cached it, and then lets the
import load the kernels from the cache. Tests that use no kernel never wait.

A process that a test starts before the kernels it needs are cached compiles them itself,
as it would without this module. Without xdist (``-n 0``), or where ``fcntl`` is missing,
nothing happens: the tests compile what they use, as users do.
"""

from __future__ import annotations

import importlib.abc
import importlib.util
import os
import re
import subprocess
import sys
import tempfile
from collections.abc import Sequence
from pathlib import Path
from types import ModuleType

import pytest

try:
    import fcntl
except ImportError:  # pragma: no cover - not on this platform
    fcntl = None  # type: ignore[assignment]

#: Environment variable naming the folder of the lock files, ``<module>.lock``, read by
#: the workers.
LOCK_ENV = "FDI_TEST_NUMBA_LOCKS"

_PROCESS = pytest.StashKey[subprocess.Popen[bytes]]()

# The compiling process: lock every module's file, say so, then import the modules in the
# order given, unlocking each one's file after its import. A module that fails to import is
# unlocked too and left to the tests that import it to report.
_SCRIPT = """
import fcntl, importlib, os, sys
folder, names = sys.argv[1], sys.argv[2:]
locks = {}
for name in names:
    locks[name] = open(os.path.join(folder, name + ".lock"), "w")
    fcntl.flock(locks[name], fcntl.LOCK_EX)
print("locked", flush=True)
for name in names:
    try:
        importlib.import_module(name)
    except Exception:
        pass
    locks.pop(name).close()
"""


def kernel_modules(package: Path) -> list[str]:
    """The modules under the ``fdi`` folder ``package`` whose source calls ``numba.njit``.

    Ordered so that a module comes after the kernel modules its source names (imports),
    and otherwise by name.
    """
    sources = {}
    for file in sorted(package.rglob("*.py")):
        text = file.read_text(encoding="utf-8")
        if "numba.njit(" in text:
            parts = file.relative_to(package.parent).with_suffix("").parts
            sources[".".join(parts)] = text
    names: list[str] = []

    def visit(name: str, path: tuple[str, ...]) -> None:
        if name in names or name in path:
            return
        for other in sorted(sources):
            if other != name and re.search(rf"\b{re.escape(other)}\b", sources[name]):
                visit(other, (*path, name))
        names.append(name)

    for name in sources:
        visit(name, ())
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
    folder = tempfile.mkdtemp(prefix="fdi-numba-locks-")
    env = dict(os.environ)
    env["PYTHONPATH"] = os.pathsep.join(filter(None, [str(package.parent), env.get("PYTHONPATH")]))
    proc = subprocess.Popen(
        [sys.executable, "-c", _SCRIPT, folder, *modules],
        env=env,
        stdout=subprocess.PIPE,
        stderr=subprocess.DEVNULL,
    )
    if proc.stdout is not None:
        proc.stdout.readline()  # "locked", or nothing if it died: the workers then do not wait
    os.environ[LOCK_ENV] = folder
    config.stash[_PROCESS] = proc


class _WaitForKernels(importlib.abc.MetaPathFinder):
    """Before the first import of a kernel module, wait until it is in numba's cache."""

    def __init__(self, folder: Path) -> None:
        self.folder = folder
        self.waiting = {lock.stem for lock in folder.glob("*.lock")}

    def find_spec(
        self, fullname: str, path: Sequence[str] | None, target: ModuleType | None = None
    ) -> None:
        """Wait on ``fullname``'s lock file if it has one; leave the import to the others."""
        if fullname not in self.waiting:
            return None
        self.waiting.discard(fullname)
        try:
            with open(self.folder / f"{fullname}.lock") as held:
                fcntl.flock(held, fcntl.LOCK_SH)
        except FileNotFoundError:
            pass
        return None


def install() -> None:
    """In a worker, make the first import of each kernel module wait for its compilation."""
    folder = os.environ.get(LOCK_ENV)
    if fcntl is None or not folder or not os.environ.get("PYTEST_XDIST_WORKER"):
        return
    sys.meta_path.insert(0, _WaitForKernels(Path(folder)))


def stop(config: pytest.Config) -> None:
    """Reap the compiling process and remove its lock files (in the controller)."""
    proc = config.stash.get(_PROCESS, None)
    if proc is None:
        return
    proc.wait()
    if proc.stdout is not None:
        proc.stdout.close()
    folder = Path(os.environ.pop(LOCK_ENV))
    for lock in folder.glob("*.lock"):
        lock.unlink(missing_ok=True)
    folder.rmdir()
