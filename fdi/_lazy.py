"""Names of a package loaded on first access (PEP 562 module ``__getattr__``).

A package that re-exports many names keeps ``import`` of one of its pieces cheap
by importing each name's module only when the name is first looked up::

    __getattr__, __dir__ = lazy_names(__name__, {"fdi.sim.simulate": ("simulate",)}, __all__)

Type checkers see the names through an ``if TYPE_CHECKING:`` block of the same imports.
"""

from __future__ import annotations

import importlib
import sys
from collections.abc import Callable, Iterable, Mapping
from typing import Any

__all__ = ["lazy_names"]


def lazy_names(
    package: str,
    names: Mapping[str, str] | Mapping[str, tuple[str, ...]],
    public: Iterable[str],
    *,
    subpackages: Iterable[str] = (),
) -> tuple[Callable[[str], Any], Callable[[], list[str]]]:
    """The ``__getattr__`` and ``__dir__`` of ``package``.

    Args:
        package: The package's ``__name__``.
        names: Name -> the module that defines it, or module -> the names it defines.
        public: The package's ``__all__``.
        subpackages: Subpackages (or submodules) that load as attributes on first use.
    """
    table: dict[str, str] = {}
    for key, value in names.items():  # name -> module, or module -> names
        table.update({key: value} if isinstance(value, str) else dict.fromkeys(value, key))
    subs, listed = frozenset(subpackages), tuple(public)
    module = sys.modules[package]

    def __getattr__(name: str) -> Any:
        if name in table:
            return getattr(importlib.import_module(table[name]), name)
        if name in subs:
            return importlib.import_module(f"{package}.{name}")
        raise AttributeError(f"module {package!r} has no attribute {name!r}")

    def __dir__() -> list[str]:
        return sorted(set(vars(module)) | set(listed))

    return __getattr__, __dir__
