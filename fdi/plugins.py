"""Load the plugins of every installed package: ``fdi.load_plugins()``.

See :mod:`fdi._entry_points` for how a package declares its detectors, observers
and fault kinds. The ``fdi`` command loads them at start; a Python program gets
them when a scenario names one (the tables load their group on the first name
they lack) or, for listings, by calling :func:`load_plugins` first.
"""

from __future__ import annotations

from fdi.detect.registry import load_detector_plugins
from fdi.faults.registry import load_fault_plugins
from fdi.observers.table import load_observer_plugins

__all__ = ["load_plugins"]


def load_plugins() -> dict[str, tuple[str, ...]]:
    """Register the entry points of ``fdi.observers``, ``fdi.detectors`` and ``fdi.faults``.

    Each group is loaded once per process; later calls register nothing.

    Returns:
        Per group, the names of the entry points this call registered.

    Raises:
        PluginError: An entry point that does not import or register, naming it.
    """
    return {
        "fdi.observers": load_observer_plugins(),
        "fdi.detectors": load_detector_plugins(),
        "fdi.faults": load_fault_plugins(),
    }
