"""The on-disk cache folder of fits (:class:`fdi.sim.fit.FitCache`).

``$FDI_CACHE_DIR``, else ``$XDG_CACHE_HOME/pin-fdi/calibrations``, else
``~/.cache/pin-fdi/calibrations``; fits go to its ``fits`` subfolder.
:class:`FileCache` is a folder (read from the environment when used) of one
file per key, counting reads and writes.
"""

from __future__ import annotations

import os
from collections.abc import Callable
from pathlib import Path

__all__ = ["CACHE_ENV", "FileCache", "default_cache_dir"]

#: Environment variable naming the cache folder.
CACHE_ENV = "FDI_CACHE_DIR"


def default_cache_dir() -> Path:
    """The cache folder (see the module docstring)."""
    env = os.environ.get(CACHE_ENV)
    if env:
        return Path(env)
    xdg = os.environ.get("XDG_CACHE_HOME")
    root = Path(xdg) if xdg else Path.home() / ".cache"
    return root / "pin-fdi" / "calibrations"


class FileCache:
    """A folder of one file per key (``<key>.toml`` unless :meth:`path` says else).

    Args:
        folder: The folder; ``None``: ``default()``, read when used.
        default: The default folder.

    Attributes:
        hits: Entries read from the folder so far.
        writes: Entries written so far.
    """

    def __init__(self, folder: str | Path | None, default: Callable[[], Path]) -> None:
        self._folder = Path(folder) if folder is not None else None
        self._default = default
        self.hits = 0
        self.writes = 0

    @property
    def folder(self) -> Path:
        """The cache folder."""
        return self._folder if self._folder is not None else self._default()

    def path(self, key: str) -> Path:
        """The file of cache key ``key``."""
        return self.folder / f"{key}.toml"
