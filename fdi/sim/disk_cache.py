"""The on-disk cache folder: fits (:class:`fdi.sim.fit.FitCache`), plans and URDF checks.

``$FDI_CACHE_DIR``, else ``$XDG_CACHE_HOME/pin-fdi/calibrations``, else
``~/.cache/pin-fdi/calibrations``; fits go to its ``fits`` subfolder, planned
references to ``references`` and passed URDF checks to ``urdf``.
"""

from __future__ import annotations

import os
from pathlib import Path

__all__ = ["CACHE_ENV", "default_cache_dir"]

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
