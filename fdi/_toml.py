"""TOML text of configuration tables (plain values in, TOML 1.0 text out), and back.

The standard library reads TOML (``tomllib``) but does not write it. This writer
covers what the project's tables hold once turned into plain values
(:func:`fdi._config.to_dict`): strings, booleans, integers, floats (written with
``repr`` so that they read back bit for bit; ``inf`` and ``nan`` as TOML spells
them), arrays, tables and arrays of tables. ``None`` has no TOML form and is an
error (drop such keys first).
"""

from __future__ import annotations

import math
import re
import sys
from collections.abc import Mapping
from typing import Any

from fdi.errors import ConfigError

if sys.version_info >= (3, 11):
    import tomllib
else:  # pragma: no cover - exercised on Python 3.10 only
    import tomli as tomllib

__all__ = ["drop_none", "dumps", "loads"]

_BARE_KEY = re.compile(r"[A-Za-z0-9_-]+")


def dumps(table: Mapping[str, Any], *, skip_none: bool = False) -> str:
    """The TOML text of a table; ``tomllib.loads`` of it gives back an equal table.

    Sub-tables become ``[a.b]`` sections and lists of tables ``[[a]]`` sections; an
    empty list is written inline (``a = []``).

    Args:
        table: Plain values (see the module docstring).
        skip_none: Leave out entries whose value is ``None`` (at any depth) instead
            of refusing them.

    Raises:
        TypeError: On ``None`` (unless skipped) or a value of another type, naming
            its key path.
    """
    lines: list[str] = []
    _table(drop_none(table) if skip_none else table, (), lines)
    return "\n".join(lines).strip("\n") + "\n"


def loads(text: str, *, source: str = "<toml>") -> dict[str, Any]:
    """Parse TOML text.

    Raises:
        ConfigError: If the text is not valid TOML (with the parser's line and column).
    """
    try:
        return tomllib.loads(text)
    except tomllib.TOMLDecodeError as e:
        raise ConfigError(f"invalid TOML: {e}", source=source) from e


def drop_none(value: Any) -> Any:
    """Tables without ``None`` entries at any depth, as TOML leaves them out; arrays as lists."""
    if isinstance(value, Mapping):
        return {k: drop_none(v) for k, v in value.items() if v is not None}
    if isinstance(value, list | tuple):
        return [drop_none(v) for v in value]
    return value


def _is_tables(value: Any) -> bool:
    return (
        isinstance(value, list | tuple)
        and bool(value)
        and all(isinstance(v, Mapping) for v in value)
    )


def _table(table: Mapping[str, Any], path: tuple[str, ...], lines: list[str]) -> None:
    sections = []
    for key, value in table.items():
        if isinstance(value, Mapping) or _is_tables(value):
            sections.append((key, value))
        else:
            lines.append(f"{_key(key)} = {_value(value, (*path, key))}")
    for key, value in sections:
        sub = (*path, key)
        header = ".".join(_key(k) for k in sub)
        if isinstance(value, Mapping):
            lines += ["", f"[{header}]"]
            _table(value, sub, lines)
        else:
            for item in value:
                lines += ["", f"[[{header}]]"]
                _table(item, sub, lines)


def _key(key: str) -> str:
    if not isinstance(key, str):
        raise TypeError(f"TOML keys are strings, got {key!r}")
    return key if _BARE_KEY.fullmatch(key) else _string(key)


_ESCAPES = {
    '"': '\\"',
    "\\": "\\\\",
    "\b": "\\b",
    "\t": "\\t",
    "\n": "\\n",
    "\f": "\\f",
    "\r": "\\r",
}


def _string(text: str) -> str:
    """A TOML basic string: quotes, backslashes and control characters escaped."""
    out = []
    for ch in text:
        if ch in _ESCAPES:
            out.append(_ESCAPES[ch])
        elif ch < " " or ch == "\x7f":
            out.append(f"\\u{ord(ch):04x}")
        else:
            out.append(ch)
    return '"' + "".join(out) + '"'


def _value(value: Any, path: tuple[str, ...]) -> str:
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, int):
        return str(value)
    if isinstance(value, float):
        if math.isnan(value):
            return "nan"
        if math.isinf(value):
            return "inf" if value > 0 else "-inf"
        return repr(value)
    if isinstance(value, str):
        return _string(value)
    if isinstance(value, list | tuple):
        return "[" + ", ".join(_value(v, path) for v in value) + "]"
    if isinstance(value, Mapping):
        items = ", ".join(f"{_key(k)} = {_value(v, (*path, k))}" for k, v in value.items())
        return "{" + items + "}"
    raise TypeError(
        f"{'.'.join(path)}: {type(value).__name__} {value!r} has no TOML form; valid: str, "
        "bool, int, float, lists and tables"
    )
