"""The digest of the code and shipped arm data that the disk caches' entries were computed by.

A fit or a planned reference read back from the disk cache must be exactly what
this build would compute. Their keys hold what the result depends on as data (the
scenario's tables), and this digest stands for the rest: every ``.py`` file of the
package and the shipped ``urdf/`` and ``control/`` folders (robots and rule bases
named by name in a scenario), each by its path and bytes. A change to any of them
makes the caches miss rather than serve an entry of other code. Files saved on
purpose (:meth:`fdi.Fitted.save`) are not keyed by it.
"""

from __future__ import annotations

import functools
import hashlib
from pathlib import Path

from fdi._data import data_dir

__all__ = ["source_digest"]

_PACKAGE = Path(__file__).resolve().parent


def _files(root: Path, pattern: str) -> list[Path]:
    return sorted(p for p in root.rglob(pattern) if p.is_file() and "__pycache__" not in p.parts)


@functools.cache
def source_digest() -> str:
    """SHA-256 (first 12 hex digits) of the package's source and shipped arm data."""
    h = hashlib.sha256()
    folders = [("fdi", _PACKAGE, "*.py")]
    for kind in ("urdf", "control"):
        try:
            folders.append((kind, data_dir(kind), "*"))
        except (FileNotFoundError, ValueError):  # a build without that folder: nothing to hash
            continue
    for label, root, pattern in folders:
        for path in _files(root, pattern):
            h.update(f"{label}/{path.relative_to(root).as_posix()}\0".encode())
            h.update(path.read_bytes())
            h.update(b"\0")
    return h.hexdigest()[:12]
