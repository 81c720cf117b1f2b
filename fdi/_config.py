"""Build typed frozen dataclasses from parsed TOML, naming the key path of any error.

Each value is checked against its field's annotation by the same checks a spec
runs when it is built in Python (:mod:`fdi._fields`), with the file and key path
around them; nested tables become nested dataclasses, arrays of tables
``tuple[Dataclass, ...]``.
"""

from __future__ import annotations

import copy
import dataclasses
import enum
import functools
import typing
from pathlib import Path
from typing import Any, TypeVar

from fdi._fields import checker
from fdi._toml import drop_none, tomllib
from fdi.errors import ConfigError

__all__ = ["drop_none", "from_dict", "read_toml", "to_dict"]

T = TypeVar("T")


def read_toml(path: Path) -> dict[str, Any]:
    """Parse a TOML file.

    Raises:
        ConfigError: If the file is missing or is not valid TOML (the message
            carries the parser's line and column).
    """
    try:
        with open(path, "rb") as f:
            return tomllib.load(f)
    except FileNotFoundError as e:
        raise ConfigError("file not found", source=str(path)) from e
    except IsADirectoryError as e:
        raise ConfigError("is a folder, not a TOML file", source=str(path)) from e
    except PermissionError as e:
        raise ConfigError("cannot be read (permission denied)", source=str(path)) from e
    except UnicodeDecodeError as e:
        raise ConfigError(
            f"not UTF-8 text (byte {e.start} is {e.object[e.start : e.start + 1]!r}); "
            "TOML files are UTF-8",
            source=str(path),
        ) from e
    except tomllib.TOMLDecodeError as e:
        raise ConfigError(f"invalid TOML: {e}", source=str(path)) from e


def _table(cls: type, data: dict[str, Any], key: str, source: str) -> Any:
    return from_dict(cls, data, key=key, source=source)


def _convert(value: Any, tp: Any, key: str, source: str) -> Any:
    """``value`` checked against annotation ``tp`` (:mod:`fdi._fields`), tables built."""
    try:
        check = checker(tp)
    except TypeError as e:
        raise TypeError(f"unsupported configuration annotation {tp!r} at {key}") from e
    return check.fn(value, key, source, _table)


def from_dict(cls: type[T], data: dict[str, Any], *, key: str = "", source: str = "") -> T:
    """Build the frozen dataclass ``cls`` from a parsed table.

    Args:
        cls: A dataclass type whose fields carry the supported annotations.
        data: The parsed table.
        key: Key path of ``data`` inside the file (``""`` at the top level).
        source: File or name the table came from, for error messages.

    Raises:
        ConfigError: On an unknown key (listing the valid keys), a missing
            required key, or a value of the wrong type, naming the key path.
    """
    if not (dataclasses.is_dataclass(cls) and isinstance(cls, type)):
        raise TypeError(f"{cls!r} is not a dataclass")
    hints = _hints(cls)
    fields = {f.name: f for f in dataclasses.fields(cls) if f.init}
    prefix = f"{key}." if key else ""
    unknown = sorted(set(data) - set(fields))
    if unknown:
        raise ConfigError(
            f"unknown key {unknown[0]!r}; valid keys: {', '.join(sorted(fields))}",
            key=prefix + unknown[0],
            source=source,
        )
    kwargs = {}
    for name, f in fields.items():
        if name in data:
            kwargs[name] = _convert(data[name], hints[name], prefix + name, source)
        elif f.default is dataclasses.MISSING and f.default_factory is dataclasses.MISSING:
            raise ConfigError("required key is missing", key=prefix + name, source=source)
    try:
        return cls(**kwargs)
    except ConfigError as e:
        # Checks in __post_init__ name keys relative to their own table.
        full = prefix + e.key if e.key else key
        raise ConfigError(e.detail, key=full, source=e.source or source) from e
    except (ValueError, TypeError) as e:
        raise ConfigError(str(e), key=key, source=source) from e


@functools.cache
def _hints(cls: type) -> dict[str, Any]:
    """The resolved annotations of a configuration class (resolved once per class)."""
    return typing.get_type_hints(cls)


#: Field metadata key: the field is left out of :func:`to_dict` while at its default, so
#: that a key added later leaves the tables (and the hashes of them) of older settings as
#: they were.
OMIT_DEFAULT = "omit_default"


@functools.cache
def _fields_of(cls: type) -> tuple[tuple[str, bool, Any], ...]:
    """A dataclass's fields as (name, left out at its default, default), read once per class."""
    return tuple(
        (f.name, bool(f.metadata.get(OMIT_DEFAULT)), f.default) for f in dataclasses.fields(cls)
    )


def to_dict(obj: Any) -> Any:
    """Turn a configuration dataclass back into plain TOML/JSON-compatible values.

    A field whose metadata has :data:`OMIT_DEFAULT` is left out while at its default.
    """
    if dataclasses.is_dataclass(obj) and not isinstance(obj, type):
        out = {}
        for name, omit, default in _fields_of(type(obj)):
            value = getattr(obj, name)
            if not (omit and value == default):
                out[name] = to_dict(value)
        return out
    if isinstance(obj, enum.Enum):
        return obj.value
    if isinstance(obj, tuple | list):
        return [to_dict(v) for v in obj]
    return obj


def plain_copy(value: Any) -> Any:
    """A deep copy of plain values (dicts, lists, tuples of str, numbers, bools, ``None``).

    :func:`copy.deepcopy` of the same, without its memo, for the metadata a run carries;
    anything else inside is deep-copied by :func:`copy.deepcopy`.
    """
    kind = type(value)
    if kind is dict:
        return {k: plain_copy(v) for k, v in value.items()}
    if kind is list:
        return [plain_copy(v) for v in value]
    if kind is tuple:
        return tuple(plain_copy(v) for v in value)
    if value is None or isinstance(value, str | int | float):
        return value
    return copy.deepcopy(value)
