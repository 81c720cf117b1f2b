"""Faults from the command line and from scenario tables, and back to text.

The command-line form is ``TYPE:KEY=VALUE,KEY=VALUE,...``, for example::

    actuator_bias:joint=2,t=1.0,size=5
    sensor_noise:joint=elbow,t=0.5,duration=0.2,size=0.01,channel=velocity,seed=7
    collision:link=forearm,t=2,duration=0.05,size=40,direction=[0,0,-1],point=[0.15,0,0]

A value is an integer, a number, a bracketed list of numbers, or else a word
(a joint or link name, a channel); double quotes force a word (``joint="2"``
names a joint called 2). :func:`format_fault` writes this form back, so that
``parse_fault(format_fault(spec)) == spec``.
"""

from __future__ import annotations

import re
from collections.abc import Mapping, Sequence
from typing import Any

from fdi._config import from_dict
from fdi.errors import ConfigError
from fdi.faults.spec import FaultSpec, fault_keys, fault_kind, fault_types

__all__ = ["fault_from_dict", "format_fault", "parse_fault", "parse_faults"]

_EXAMPLE = "actuator_bias:joint=2,t=1.0,size=5"
_INT = re.compile(r"[+-]?\d+")
# Order of keys in the written form: the common keys first.
_ORDER = ("joint", "t", "duration", "size")


def _valid_types() -> str:
    return ", ".join(fault_types())


def _fault_type(name: Any, key: str, source: str) -> str:
    return fault_kind(name, key=key, source=source).name


def _check_keys(fault_type: str, names: Sequence[str], prefix: str, source: str) -> None:
    """Name the first key the type does not take, with the keys it does."""
    required, optional = fault_keys(fault_type)
    valid = set(required) | set(optional)
    for name in names:
        if name not in valid:
            listing = ", ".join(required) + (
                " (optional: " + ", ".join(optional) + ")" if optional else ""
            )
            raise ConfigError(
                f"unknown key {name!r} for {fault_type}; valid keys: {listing}",
                key=prefix + name,
                source=source,
            )


def fault_from_dict(table: Mapping[str, Any], *, key: str = "", source: str = "") -> FaultSpec:
    """Build a fault from a parsed table (a scenario's ``[[fault]]`` entry).

    Args:
        table: The table, with at least ``type`` and ``t``.
        key: Key path of the table in its file, e.g. ``"faults[2]"``.
        source: File or name the table came from.

    Raises:
        ConfigError: Naming ``<key>.<entry>`` for an unknown type (listing the
            valid ones), a key the type does not take (listing those it takes),
            or a value of the wrong type or outside its range.
    """
    prefix = f"{key}." if key else ""
    if not isinstance(table, Mapping):
        raise ConfigError(
            f"expected a table, got {type(table).__name__} {table!r}", key=key, source=source
        )
    if "type" not in table:
        raise ConfigError(
            f"required key is missing; valid types: {_valid_types()}",
            key=prefix + "type",
            source=source,
        )
    fault_type = _fault_type(table["type"], prefix + "type", source)
    _check_keys(fault_type, list(table), prefix, source)
    _check_joint(table, prefix, source)
    return from_dict(FaultSpec, dict(table), key=key, source=source)


def _check_joint(table: Mapping[str, Any], prefix: str, source: str) -> None:
    joint = table.get("joint")
    if joint is not None and (isinstance(joint, bool) or not isinstance(joint, int | str)):
        raise ConfigError(
            f"expected a joint index from 1 or a joint name, got {joint!r}",
            key=prefix + "joint",
            source=source,
        )


def _value(text: str) -> Any:
    """A CLI value: integer, number, bracketed list of numbers, quoted or bare word."""
    if len(text) >= 2 and text[0] == text[-1] == '"':
        return text[1:-1]
    if text.startswith("[") and text.endswith("]"):
        inner = text[1:-1].strip()
        return [_value(x.strip()) for x in inner.split(",")] if inner else []
    if _INT.fullmatch(text):
        return int(text)
    try:
        return float(text)
    except ValueError:
        return text


def _split(body: str) -> list[str]:
    """Split on commas outside brackets and double quotes."""
    items, depth, quoted, start = [], 0, False, 0
    for i, ch in enumerate(body):
        if ch == '"':
            quoted = not quoted
        elif quoted:
            continue
        elif ch == "[":
            depth += 1
        elif ch == "]":
            depth -= 1
        elif ch == "," and depth == 0:
            items.append(body[start:i])
            start = i + 1
    items.append(body[start:])
    return [s.strip() for s in items]


def parse_fault(text: str, *, key: str = "", source: str | None = None) -> FaultSpec:
    """Parse the command-line form ``TYPE:KEY=VALUE,...`` into a fault.

    Args:
        text: The fault, e.g. ``"actuator_bias:joint=2,t=1.0,size=5"``.
        key: Key path to prefix errors with (e.g. ``"faults[0]"``).
        source: Where the text came from (default ``fault '<text>'``).

    Raises:
        ConfigError: On an empty text, an unknown type (listing the valid ones),
            an item that is not ``KEY=VALUE``, a key given twice, a key the type
            does not take (listing those it takes), or a bad value, naming the key.
    """
    src = f"fault {text!r}" if source is None else source
    prefix = f"{key}." if key else ""
    name, sep, body = text.strip().partition(":")
    name = name.strip()
    if not name:
        raise ConfigError(f"empty fault; expected TYPE:KEY=VALUE,..., e.g. {_EXAMPLE}", source=src)
    fault_type = _fault_type(name, prefix + "type", src)
    table: dict[str, Any] = {"type": fault_type}
    for item in _split(body) if sep and body.strip() else []:
        k, eq, v = item.partition("=")
        k, v = k.strip(), v.strip()
        if not eq or not k or not v:
            raise ConfigError(
                f"expected KEY=VALUE, got {item!r}; e.g. {_EXAMPLE}", key=key, source=src
            )
        if k == "type":
            raise ConfigError("the type goes before ':', not in a key", key=prefix + k, source=src)
        if k in table:
            raise ConfigError("given twice", key=prefix + k, source=src)
        table[k] = _value(v)
    _check_keys(fault_type, list(table), prefix, src)
    _check_joint(table, prefix, src)
    return from_dict(FaultSpec, table, key=key, source=src)


def _format_value(value: Any) -> str:
    if isinstance(value, str):
        if '"' in value:
            raise ConfigError(f"a name with a double quote has no command-line form: {value!r}")
        plain = value and not re.search(r'[\s,=\[\]:"]', value)
        if plain and isinstance(_value(value), str):
            return value
        return f'"{value}"'
    if isinstance(value, list | tuple):
        return "[" + ",".join(_format_value(x) for x in value) + "]"
    return repr(value)


def format_fault(spec: FaultSpec) -> str:
    """The command-line form of a fault (the inverse of :func:`parse_fault`).

    Floats are written with ``repr``, so they read back exactly.
    """
    values = spec.to_dict()
    fault_type = values.pop("type")
    names = [k for k in _ORDER if k in values] + [k for k in values if k not in _ORDER]
    return fault_type + ":" + ",".join(f"{k}={_format_value(values[k])}" for k in names)


def parse_faults(
    items: Sequence[FaultSpec | Mapping[str, Any] | str], *, key: str = "faults", source: str = ""
) -> tuple[FaultSpec, ...]:
    """Faults from specs, tables or command-line strings, errors keyed ``<key>[i]``."""
    if isinstance(items, str | Mapping):
        raise ConfigError(
            f"expected a list of faults, got {type(items).__name__}", key=key, source=source
        )
    out = []
    for i, item in enumerate(items):
        k = f"{key}[{i}]"
        if isinstance(item, FaultSpec):
            out.append(item)
        elif isinstance(item, str):
            out.append(parse_fault(item, key=k, source=source or None))
        else:
            out.append(fault_from_dict(item, key=k, source=source))
    return tuple(out)
