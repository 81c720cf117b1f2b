"""Plugins of other installed packages: the ``fdi.detectors|observers|faults`` entry points.

A package adds a detector, an observer or a fault kind by naming its table entry
(a :class:`~fdi.detect.DetectorEntry`, :class:`~fdi.observers.ObserverEntry` or
:class:`~fdi.faults.FaultKind` object) as an entry point of the family's group::

    [project.entry-points."fdi.detectors"]
    peak = "my_package.detectors:PEAK"

Each group is loaded once, in name order: by the ``fdi`` command at start, by
:func:`fdi.plugins.load_plugins`, and by a table the first time it is asked for
a name it lacks. A plugin that does not import or register is a
:class:`~fdi.errors.PluginError` naming the entry point and its package.
"""

from __future__ import annotations

from collections.abc import Callable
from importlib.metadata import EntryPoint, entry_points
from typing import Any

from fdi.errors import PluginError

__all__ = ["GROUPS", "load_group"]

#: The entry point groups, one per plugin family.
GROUPS = ("fdi.detectors", "fdi.observers", "fdi.faults")

_LOADED: set[str] = set()


def _where(ep: EntryPoint) -> str:
    dist = f" of package {ep.dist.name} {ep.dist.version}" if ep.dist is not None else ""
    return f"entry point {ep.name} = {ep.value!r} in group {ep.group}{dist}"


def load_group(group: str, register: Callable[[Any], Any], entry_type: type) -> tuple[str, ...]:
    """Register every entry point of ``group`` with ``register``, the first time only.

    Args:
        group: One of :data:`GROUPS`.
        register: The family's registration function.
        entry_type: The class its entries are instances of.

    Returns:
        The names of the entry points registered by this call (none after the first).

    Raises:
        PluginError: An entry point that does not import, is not an ``entry_type``,
            or is refused by the table (a name or code taken).
    """
    if group in _LOADED:
        return ()
    _LOADED.add(group)
    done = []
    for ep in sorted(entry_points(group=group), key=lambda e: e.name):
        try:
            entry = ep.load()
        except Exception as e:  # whatever the plugin's import raises
            raise PluginError(f"{_where(ep)}: cannot be imported: {type(e).__name__}: {e}") from e
        if not isinstance(entry, entry_type):
            raise PluginError(
                f"{_where(ep)}: names a {type(entry).__name__}, not a {entry_type.__name__}"
            )
        try:
            register(entry)
        except Exception as e:  # the table's refusal, e.g. a name taken
            raise PluginError(f"{_where(ep)}: cannot be registered: {e}") from e
        done.append(ep.name)
    return tuple(done)
