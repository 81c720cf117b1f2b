"""Locate the data folders shipped with the package (urdf/, control/, datasets/).

In a wheel they live in ``fdi/_data/<kind>``; in an editable checkout they are
the top-level folders beside ``fdi/``.
"""

from __future__ import annotations

from pathlib import Path

from fdi.errors import ConfigError

__all__ = ["data_dir", "list_names", "resolve_file"]

_KINDS = ("urdf", "control", "datasets")


def data_dir(kind: str) -> Path:
    """Return the folder holding the shipped data of one kind.

    Args:
        kind: One of ``"urdf"``, ``"control"``, ``"datasets"``.

    Returns:
        The existing folder.

    Raises:
        ValueError: If ``kind`` is not one of the shipped kinds.
        FileNotFoundError: If neither the wheel nor the checkout location exists.
    """
    if kind not in _KINDS:
        raise ValueError(f"unknown data kind {kind!r}; valid: {', '.join(_KINDS)}")
    here = Path(__file__).resolve().parent
    for candidate in (here / "_data" / kind, here.parent / kind):
        if candidate.is_dir():
            return candidate
    raise FileNotFoundError(f"shipped data folder {kind!r} not found beside {here}")


def list_names(kind: str, suffix: str) -> list[str]:
    """Names (file stems) of the shipped files of one kind with a given suffix, sorted."""
    return sorted(p.stem for p in data_dir(kind).glob(f"*{suffix}"))


def resolve_file(
    folder: Path, name_or_path: str | Path, what: str, *, suffix: str = ".toml"
) -> Path:
    """The file a user means by a shipped name or a path.

    Args:
        folder: Where the shipped files of this kind live.
        name_or_path: A shipped name (a file stem in ``folder``) or a path.
        what: What the file is, for the message (e.g. ``"scenario"``).
        suffix: The files' suffix.

    Raises:
        ConfigError: If it is neither an existing path nor a shipped name; the
            message lists the shipped names.
    """
    path = Path(name_or_path)
    if path.suffix == suffix or path.exists():
        return path
    candidate = folder / f"{name_or_path}{suffix}"
    if candidate.is_file():
        return candidate
    names = sorted(p.stem for p in folder.glob(f"*{suffix}")) if folder.is_dir() else []
    raise ConfigError(
        f"unknown {what} {str(name_or_path)!r}; shipped {what}s: {', '.join(names) or '(none)'}; "
        f"or give a path to a {suffix} file"
    )
