"""The plugin registries: detectors, observers and fault kinds, with one API.

Each family has one :class:`Registry` (:data:`fdi.DETECTORS`,
:data:`fdi.OBSERVERS`, :data:`fdi.FAULTS`) with the same verbs, and every
entry, shipped or a plugin, is known by its name, the string scenario files,
calibration files, events and the command line use::

    fdi.DETECTORS.names()                  # ("threshold", "cusum", "glr", "chi2", ...)
    fdi.DETECTORS.register(MyDetector)     # a class of the detector protocol, or an entry
    with fdi.OBSERVERS.registered(entry):  # for the length of a block
        ...
    fdi.FAULTS.get("actuator_bias")        # the entry; an unknown name lists the valid ones
    fdi.FAULTS.unregister("my_fault")      # returns the entry it removes

A registration the family refuses (a name that is taken, a shipped name, a
missing method or a wrong signature) is a :class:`~fdi.errors.PluginError`
naming the entry. Another installed package adds entries through the entry
point group of the family::

    [project.entry-points."fdi.detectors"]
    peak = "my_package.detectors:Peak"

Each group is loaded once, in name order: by the ``fdi`` command at start, by
:func:`load_plugins`, and by a registry the first time it is asked for a name it
lacks. An entry point that does not import or register is a
:class:`~fdi.errors.PluginError` naming it and its package.
"""

from __future__ import annotations

import importlib
from collections.abc import Callable, Iterator, Mapping
from contextlib import contextmanager
from importlib.metadata import EntryPoint, entry_points
from types import MappingProxyType
from typing import Any, Generic, TypeVar

from fdi.errors import ConfigError, PluginError

__all__ = ["GROUPS", "Registry", "load_plugins", "registry"]

E = TypeVar("E")

#: Entry point group -> the module and name of the family's registry.
GROUPS = {
    "fdi.observers": ("fdi.observers.registry", "OBSERVERS"),
    "fdi.detectors": ("fdi.detect.kinds", "DETECTORS"),
    "fdi.faults": ("fdi.faults.spec", "FAULTS"),
}


def _where(ep: EntryPoint) -> str:
    dist = f" of package {ep.dist.name} {ep.dist.version}" if ep.dist is not None else ""
    return f"entry point {ep.name} = {ep.value!r} in group {ep.group}{dist}"


class Registry(Generic[E]):
    """The entries of one plugin family, by name, in registration order.

    Args:
        family: What an entry is, for messages (``"detector"``).
        group: Its entry point group (``"fdi.detectors"``).
        name_of: The name of an entry.
        admit: Turns what is registered into an entry, checking it (a class of the
            detector protocol into its entry, say); raises :class:`PluginError`
            naming it. Default: the object itself.
        added: Called with each entry once it is registered (an observer declares
            its log channel).
        removed: Called with each entry once it is removed.
        shipped_in: The module whose import ships the toolkit's entries
            (:meth:`ship`), imported on the registry's first use, so that the
            entries are there whichever module was imported first.
    """

    def __init__(
        self,
        family: str,
        group: str,
        *,
        name_of: Callable[[E], str],
        admit: Callable[[Any, Registry[E]], E] | None = None,
        added: Callable[[E], None] | None = None,
        removed: Callable[[E], None] | None = None,
        shipped_in: str | None = None,
    ) -> None:
        self.family = family
        self.group = group
        self._name_of = name_of
        self._admit = admit
        self._added = added
        self._removed = removed
        self._table: dict[str, E] = {}
        self._shipped: frozenset[str] = frozenset()
        self._loaded = False
        self._shipped_in = shipped_in

    @property
    def _entries(self) -> dict[str, E]:
        """The entries by name, after the import of ``shipped_in`` (once)."""
        module, self._shipped_in = self._shipped_in, None
        if module is not None:
            try:
                importlib.import_module(module)  # it calls ship(), which reads this
            except BaseException:
                self._shipped_in = module
                raise
        return self._table

    def ship(self, entries: tuple[Any, ...]) -> tuple[E, ...]:
        """Register the toolkit's own entries; their names can be neither taken nor replaced."""
        done = tuple(self.register(e) for e in entries)
        self._shipped = self._shipped | {self._name_of(e) for e in done}
        return done

    @property
    def shipped(self) -> tuple[str, ...]:
        """The names of the toolkit's own entries, in registration order."""
        return tuple(n for n in self._entries if n in self._shipped)

    def register(self, entry: Any, *, replace: bool = False) -> E:
        """Add ``entry``; returns the entry as registered.

        Args:
            entry: An entry of the family (or what its ``admit`` accepts).
            replace: Replace a plugin's entry of the same name.

        Raises:
            PluginError: If the family refuses the entry or its name is taken (a
                shipped name always is), naming it and what would be valid.
        """
        item = self._admit(entry, self) if self._admit is not None else entry
        name = self._name_of(item)
        if not isinstance(name, str) or not name:
            raise PluginError(f"{self.family} {entry!r}: its name must be a non-empty string")
        where = f"{self.family} {name!r}" + (
            f" ({entry.__module__}.{entry.__qualname__})" if isinstance(entry, type) else ""
        )
        if name in self._shipped:
            raise PluginError(
                f"is taken by a shipped {self.family}; choose another than "
                + ", ".join(self.shipped),
                key="name",
                source=where,
            )
        previous = self._entries.get(name)
        if previous is not None and not replace:
            raise PluginError(
                "is registered already; unregister it first or pass replace=True",
                key="name",
                source=where,
            )
        if previous is not None:
            self.unregister(name)
        self._entries[name] = item
        if self._added is not None:
            try:
                self._added(item)
            except Exception:
                del self._entries[name]
                raise
        return item

    def unregister(self, name: str) -> E:
        """Remove the entry ``name``; returns it.

        Raises:
            ConfigError: For a name no entry has, listing the registered ones.
        """
        if name not in self._entries:
            raise ConfigError(
                f"no {self.family} {name!r} is registered; registered: {', '.join(self._entries)}",
                key="name",
            )
        item = self._entries.pop(name)
        self._shipped = self._shipped - {name}
        if self._removed is not None:
            self._removed(item)
        return item

    @contextmanager
    def registered(self, entry: Any, *, replace: bool = False) -> Iterator[E]:
        """Register ``entry`` for a ``with`` block, then remove it (restoring what it replaced)."""
        name = self._name_of(self._admit(entry, self) if self._admit is not None else entry)
        previous = self._entries.get(name) if replace else None
        item = self.register(entry, replace=replace)
        try:
            yield item
        finally:
            if self._entries.get(name) is item:
                self.unregister(name)
                if previous is not None:
                    self.register(previous)

    @property
    def by_name(self) -> Mapping[str, E]:
        """The entries by name, in registration order (a read-only view)."""
        return MappingProxyType(self._entries)

    def names(self) -> tuple[str, ...]:
        """The registered names, in registration order."""
        return tuple(self._entries)

    def entries(self) -> tuple[E, ...]:
        """The registered entries, in registration order."""
        return tuple(self._entries.values())

    def get(self, name: str, *, key: str = "", source: str = "") -> E:
        """The entry ``name`` (loading the family's entry points on the first miss).

        Raises:
            ConfigError: On an unknown name, listing the registered ones (``key``
                and ``source`` name where it was read).
        """
        item = self._entries.get(name) if isinstance(name, str) else None
        if item is None and isinstance(name, str) and not self._loaded:
            self.load_plugins()
            item = self._entries.get(name)
        if item is None:
            raise ConfigError(
                f"unknown {self.family} {name!r}; valid: {', '.join(map(repr, self._entries))}",
                key=key,
                source=source,
            )
        return item

    def __contains__(self, name: object) -> bool:
        return name in self._entries

    def __len__(self) -> int:
        return len(self._entries)

    def load_plugins(self) -> tuple[str, ...]:
        """Register the entries of the family's entry points (the first call only).

        Returns:
            The names of the entry points registered by this call (none after the first).

        Raises:
            PluginError: An entry point that does not import, or that the family
                refuses (a name taken, a missing method), naming it and its package.
        """
        if self._loaded:
            return ()
        self._loaded = True
        done = []
        for ep in sorted(entry_points(group=self.group), key=lambda e: e.name):
            try:
                entry = ep.load()
            except Exception as e:  # whatever the plugin's import raises
                raise PluginError(
                    f"{_where(ep)}: cannot be imported: {type(e).__name__}: {e}"
                ) from e
            try:
                self.register(entry)
            except Exception as e:  # the family's refusal, e.g. a name taken
                raise PluginError(f"{_where(ep)}: {e}") from e
            done.append(ep.name)
        return tuple(done)


def registry(group: str) -> Registry[Any]:
    """The registry of an entry point group (one of :data:`GROUPS`)."""
    if group not in GROUPS:
        raise ValueError(f"unknown plugin group {group!r}; valid: {', '.join(GROUPS)}")
    module, name = GROUPS[group]
    found: Registry[Any] = getattr(importlib.import_module(module), name)
    return found


def load_plugins() -> dict[str, tuple[str, ...]]:
    """Register the entry points of ``fdi.observers``, ``fdi.detectors`` and ``fdi.faults``.

    Each group is loaded once per process; later calls register nothing.

    Returns:
        Per group, the names of the entry points this call registered.

    Raises:
        PluginError: An entry point that does not import or register, naming it.
    """
    return {group: registry(group).load_plugins() for group in GROUPS}
