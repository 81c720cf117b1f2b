"""Ctrl-C during start-up, during imports that would swallow it, and in libraries that do.

Three moments of a command escape the ``except KeyboardInterrupt`` of
:func:`fdi.cli.main`:

- the import of the package itself, before ``main`` runs: ``fdi/__init__.py``
  imports this module first, which in the console command installs
  :func:`exit_on_interrupt`'s handler, so Ctrl-C there prints
  ``fdi: interrupted`` and exits with 130, as it does later;
- imports of packages that catch ``BaseException`` around their optional imports
  (trimesh, under yourdfpy): :func:`import_module` defers the signal to the end
  of the import and raises :class:`KeyboardInterrupt` there, so it cannot be lost;
- code that swallows the :class:`KeyboardInterrupt` and fails another way: numba's
  compiler, interrupted inside a ctypes callback, reports it as unraisable and then
  raises a ``RuntimeError``, and its half-built objects fail in ``__del__`` at exit.
  :func:`remember`'s handler notes the signal (:func:`interrupted`) and silences
  unraisable exceptions from then on, so ``main`` reports any exception after
  Ctrl-C as the one line ``fdi: interrupted``.
"""

from __future__ import annotations

import importlib
import os
import signal
import sys
import threading
from types import FrameType, ModuleType

__all__ = ["exit_on_interrupt", "import_module", "interrupted", "remember", "restore_default"]

#: The exit code of a command stopped by SIGINT (128 + 2), as :func:`fdi.cli.main` returns.
EXIT_INTERRUPTED = 130


def _is_console_command() -> bool:
    """Whether this process is the ``fdi`` console command (or ``python -m fdi``)."""
    argv0 = os.path.basename(sys.argv[0]) if sys.argv and sys.argv[0] else ""
    if argv0 in ("fdi", "fdi.exe"):
        return True
    # python -m fdi / -m fdi.cli: argv[0] is "-m" while the package imports
    orig = list(getattr(sys, "orig_argv", ()))
    return any(a == "-m" and b in ("fdi", "fdi.cli") for a, b in zip(orig, orig[1:], strict=False))


def _exit(signum: int, frame: FrameType | None) -> None:
    # Nothing is written yet, and an exception raised here would surface inside
    # whichever extension module is initialising (numpy wraps it in an ImportError):
    # leave at once.
    sys.stderr.write("fdi: interrupted\n")
    sys.stderr.flush()
    os._exit(EXIT_INTERRUPTED)


def exit_on_interrupt() -> None:
    """In the console command, make Ctrl-C before :func:`fdi.cli.main` a one-line exit."""
    if (
        _is_console_command()
        and threading.current_thread() is threading.main_thread()
        and signal.getsignal(signal.SIGINT) is signal.default_int_handler
    ):
        signal.signal(signal.SIGINT, _exit)


#: Whether SIGINT arrived since :func:`remember` was last called.
_received = False


def _quiet(unraisable: object) -> None:
    """Drop an unraisable exception: after Ctrl-C it is the interruption's echo."""


def _remember(signum: int, frame: FrameType | None) -> None:
    global _received
    _received = True
    sys.unraisablehook = _quiet
    raise KeyboardInterrupt


def remember() -> None:
    """From here on Ctrl-C raises :class:`KeyboardInterrupt`, noted for :func:`interrupted`."""
    global _received
    _received = False
    if threading.current_thread() is threading.main_thread():
        signal.signal(signal.SIGINT, _remember)


def interrupted() -> bool:
    """Whether SIGINT arrived since :func:`remember`."""
    return _received


def restore_default() -> None:
    """Put Python's own SIGINT handler back where :func:`exit_on_interrupt` set one."""
    if (
        threading.current_thread() is threading.main_thread()
        and signal.getsignal(signal.SIGINT) is _exit
    ):
        signal.signal(signal.SIGINT, signal.default_int_handler)


def import_module(name: str) -> ModuleType:
    """Import ``name`` with Ctrl-C deferred to the end of the import.

    Raises:
        KeyboardInterrupt: When SIGINT arrived during the import (after it completes).
    """
    if name in sys.modules or threading.current_thread() is not threading.main_thread():
        return importlib.import_module(name)
    caught: list[int] = []
    previous = signal.signal(signal.SIGINT, lambda signum, frame: caught.append(signum))
    try:
        module = importlib.import_module(name)
    finally:
        signal.signal(signal.SIGINT, previous)
    if caught:
        raise KeyboardInterrupt
    return module


exit_on_interrupt()
