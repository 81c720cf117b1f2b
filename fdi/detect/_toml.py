"""A small TOML writer for plain tables (the standard library only reads TOML).

Supports tables of ``bool``, ``int``, ``float`` (including ``inf`` and ``nan``),
``str``, arrays of those, nested tables, and arrays of tables (``[[name]]``, for a
non-empty list whose items are all tables); ``None`` entries are left out.
"""

from __future__ import annotations

import json
import math
from typing import Any

__all__ = ["dumps"]


def _scalar(value: Any) -> str:
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, int):
        return str(value)
    if isinstance(value, float):
        if math.isnan(value):
            return "nan"
        if math.isinf(value):
            return "inf" if value > 0 else "-inf"
        text = repr(value)
        return text if any(c in text for c in ".eE") else text + ".0"
    if isinstance(value, str):
        return json.dumps(value, ensure_ascii=False)
    if isinstance(value, list | tuple):
        return "[" + ", ".join(_scalar(v) for v in value) + "]"
    raise TypeError(f"cannot write {type(value).__name__} {value!r} to TOML")


def _key(key: str) -> str:
    bare = key and all(c.isalnum() or c in "_-" for c in key) and key.isascii()
    return key if bare else json.dumps(key, ensure_ascii=False)


def dumps(table: dict[str, Any]) -> str:
    """The table as TOML text: plain entries first, then one ``[section]`` per sub-table."""
    lines: list[str] = []
    _write(table, [], lines)
    return "\n".join(lines).lstrip("\n") + "\n"


def _is_table_array(value: Any) -> bool:
    return (
        isinstance(value, list | tuple) and bool(value) and all(isinstance(v, dict) for v in value)
    )


def _write(table: dict[str, Any], path: list[str], lines: list[str], array: bool = False) -> None:
    subtables = {k: v for k, v in table.items() if isinstance(v, dict)}
    arrays = {k: v for k, v in table.items() if _is_table_array(v)}
    if path:
        lines.append("")
        name = ".".join(_key(p) for p in path)
        lines.append(f"[[{name}]]" if array else f"[{name}]")
    for key, value in table.items():
        if value is None or isinstance(value, dict) or key in arrays:
            continue
        lines.append(f"{_key(key)} = {_scalar(value)}")
    for key, value in subtables.items():
        _write(value, [*path, key], lines)
    for key, items in arrays.items():
        for item in items:
            _write(item, [*path, key], lines, array=True)
