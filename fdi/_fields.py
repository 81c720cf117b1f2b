"""Typed field checks of the configuration dataclasses, on construction and in the TOML reader.

A spec class marked :func:`validated` checks and coerces each of its fields from
the field's annotation whenever it is built, by its constructor, by
``dataclasses.replace`` or by the TOML reader (:func:`fdi._config.from_dict`,
which runs the same checks with the file and key path around them)::

    @validated
    @dataclass(frozen=True)
    class ControllerSpec:
        error_rate: SignalSource = SignalSource.MEASURED

    ControllerSpec(error_rate="observer").error_rate  # SignalSource.OBSERVER

The rules, by annotation:

- ``float``: a real number (``int`` and NumPy scalars are turned into ``float``),
  finite unless the field's metadata is :data:`ALLOW_INF` (``inf`` allowed, NaN never;
  checked after the class's own ``__post_init__``, whose messages come first);
- ``int``: an integer (NumPy integers are turned into ``int``), never a ``bool``;
- ``bool``, ``str``: that type (an ``os.PathLike`` is turned into ``str``);
- an ``Enum``: a member, or a member's value (turned into the member);
- ``X | None`` and unions: ``None``, or the first member type that accepts the value;
- ``tuple[T, ...]`` and fixed ``tuple[T1, T2]``: a tuple, list or 1-D array (turned
  into a tuple), each item checked, a fixed tuple's length too;
- a dataclass: an instance of it (the TOML reader also builds one from a table);
- ``Any``: anything.

A value of the wrong type is a :class:`~fdi.errors.ConfigTypeError` (a
``ConfigError`` and a ``TypeError``), an unknown member, a wrong length or a
non-finite number a :class:`~fdi.errors.ConfigError`; the key is the field's name
(and item index), and the message says what would be valid. Range checks that need
more than the type stay in each class's ``__post_init__``, which runs after these.
"""

from __future__ import annotations

import dataclasses
import enum
import functools
import math
import numbers
import os
import types
import typing
from collections.abc import Callable, Mapping
from typing import Any, TypeVar

import numpy as np

from fdi.errors import ConfigError, ConfigTypeError

__all__ = ["ALLOW_INF", "SPECS", "Table", "check_fields", "check_finite", "checker", "validated"]

T = TypeVar("T")

#: Field metadata of a ``float`` (or tuple of floats) that may be ``±inf``:
#: ``field(default=5.0, metadata=ALLOW_INF)``.
ALLOW_INF: Mapping[str, Any] = types.MappingProxyType({"inf": True})

#: Every class marked :func:`validated`, in the order they were defined.
SPECS: list[type] = []

#: Builds a dataclass from a parsed table (``(cls, table, key, source) -> instance``);
#: given by the TOML reader, ``None`` when a spec is built in Python.
Table = Callable[[type, dict[str, Any], str, str], Any]


class _Check:
    """One annotation's check.

    Attributes:
        fn: ``fn(value, key, source, table) -> value``, the checked (coerced) value.
        kinds: Python types the check takes as they are (a union tries the member
            whose kinds hold the value first).
        name: What the annotation accepts, for a union's message.
        exact: Types whose values pass unchanged without a look inside (a scalar's
            own type, ``NoneType`` for an optional one): the fast path of every
            construction, which skips ``fn`` for them.
    """

    __slots__ = ("exact", "fn", "kinds", "name")

    def __init__(
        self,
        fn: Callable[[Any, str, str, Table | None], Any],
        kinds: tuple[type, ...],
        name: str,
        exact: frozenset[type] = frozenset(),
    ) -> None:
        self.fn = fn
        self.kinds = kinds
        self.name = name
        self.exact = exact


#: ``exact`` of ``Any``: every type (a set that holds any type).
class _AnyType(frozenset[type]):
    def __contains__(self, item: object) -> bool:
        return True


_ANY = _AnyType()


def _fail(message: str, key: str, source: str) -> ConfigError:
    return ConfigTypeError(message, key=key, source=source)


def _got(value: Any) -> str:
    return f"{type(value).__name__} {value!r}"


@functools.cache
def checker(tp: Any) -> _Check:
    """The check of annotation ``tp`` (see the module docstring), built once per annotation.

    Raises:
        TypeError: If the annotation is not one the configuration classes may use.
    """
    origin = typing.get_origin(tp)
    args = typing.get_args(tp)
    if origin in (typing.Union, types.UnionType):
        return _union(args)
    if origin is tuple:
        return _tuple(args)
    if tp is Any:
        return _Check(lambda v, key, source, table: v, (object,), "any value", _ANY)
    if not isinstance(tp, type):
        raise TypeError(f"unsupported configuration annotation {tp!r}")
    if dataclasses.is_dataclass(tp):
        return _dataclass(tp)
    if issubclass(tp, enum.Enum):
        return _member(tp)
    if tp is float:
        return _Check(_float, (float, int, np.floating, np.integer), "float", frozenset({float}))
    if tp is int:
        return _Check(_int, (int,), "int", frozenset({int}))
    if tp is bool:
        return _Check(_bool, (bool,), "bool", frozenset({bool}))
    if tp is str:
        return _Check(_str, (str,), "str", frozenset({str}))
    raise TypeError(f"unsupported configuration annotation {tp!r}")


def _union(args: tuple[Any, ...]) -> _Check:
    none_ok = type(None) in args
    members = tuple(checker(a) for a in args if a is not type(None))
    names = ", ".join(m.name for m in members)
    names_none = names + (", None" if none_ok else "")
    direct: dict[type, _Check] = {}  # the member for a value of this type, as it is
    for m in members:
        for t in (*m.exact, *((tuple,) if tuple in m.kinds else ())):
            direct.setdefault(t, m)

    def check(value: Any, key: str, source: str, table: Table | None) -> Any:
        if value is None and none_ok:
            return None
        if len(members) == 1:
            return members[0].fn(value, key, source, table)
        first = direct.get(type(value))
        if first is not None:
            try:
                return first.fn(value, key, source, table)
            except ConfigError:
                pass
        for m in members:  # the member that takes the value as it is, first
            if isinstance(value, m.kinds) and not (isinstance(value, bool) and bool not in m.kinds):
                try:
                    return m.fn(value, key, source, table)
                except ConfigError:
                    break
        for m in members:
            try:
                return m.fn(value, key, source, table)
            except ConfigError:
                continue
        raise _fail(f"{value!r} matches none of {names}", key, source)

    kinds = tuple(k for m in members for k in m.kinds) + ((type(None),) if none_ok else ())
    exact = frozenset().union(*(m.exact for m in members)) | ({type(None)} if none_ok else set())
    return _Check(check, kinds, names_none, exact)


def _tuple(args: tuple[Any, ...]) -> _Check:
    variadic = len(args) == 2 and args[1] is Ellipsis
    parts = args[:1] if variadic else args
    items = tuple(checker(a) for a in parts)
    n = len(items)

    exact = items[0].exact if variadic else frozenset()
    exacts = tuple(c.exact for c in items)

    def check(value: Any, key: str, source: str, table: Table | None) -> Any:
        if type(value) is tuple:  # every item as it is (the common case): no copy
            if variadic:
                if exact is _ANY or (exact and all(type(v) in exact for v in value)):
                    return value
            elif len(value) == n and all(type(v) in e for v, e in zip(value, exacts, strict=True)):
                return value
        if isinstance(value, np.ndarray) and value.ndim == 1:
            value = tuple(value.tolist())
        elif not isinstance(value, tuple | list):
            raise _fail(f"expected an array, got {_got(value)}", key, source)
        if variadic:
            c = items[0].fn
            out = tuple(c(v, f"{key}[{i}]", source, table) for i, v in enumerate(value))
        else:
            if len(value) != n:
                message = f"expected an array of {n} values, got {len(value)}"
                raise ConfigError(message, key=key, source=source)
            out = tuple(
                c.fn(v, f"{key}[{i}]", source, table)
                for i, (v, c) in enumerate(zip(value, items, strict=True))
            )
        if isinstance(value, tuple) and all(a is b for a, b in zip(out, value, strict=True)):
            return value  # unchanged: keep the caller's tuple
        return out

    return _Check(check, (tuple, list, np.ndarray), "array")


def _dataclass(tp: type) -> _Check:
    def check(value: Any, key: str, source: str, table: Table | None) -> Any:
        if isinstance(value, tp):
            return value
        if table is not None:
            if not isinstance(value, dict):
                raise _fail(f"expected a table, got {_got(value)}", key, source)
            return table(tp, value, key, source)
        raise _fail(f"expected a {tp.__name__}, got {_got(value)}", key, source)

    return _Check(check, (tp, dict), f"a {tp.__name__} table", frozenset({tp}))


def _member(tp: type[enum.Enum]) -> _Check:
    valid = ", ".join(repr(m.value) for m in tp)
    name = "one of " + valid

    def check(value: Any, key: str, source: str, table: Table | None) -> Any:
        if isinstance(value, tp):
            return value
        try:
            return tp(value)
        except (ValueError, TypeError) as e:
            message = f"unknown value {value!r}; valid: {valid}"
            raise ConfigError(message, key=key, source=source) from e

    return _Check(check, (tp, str), name, frozenset({tp}))


def _float(value: Any, key: str, source: str, table: Table | None) -> Any:
    if type(value) is float:
        return value
    if isinstance(value, bool) or not isinstance(value, numbers.Real):
        raise _fail(f"expected a number, got {_got(value)}", key, source)
    return float(value)


def _has_float(tp: Any) -> bool:
    """Whether annotation ``tp`` holds a ``float`` anywhere (in a union or tuple)."""
    return tp is float or any(_has_float(a) for a in typing.get_args(tp))


def _check_finite(value: Any, key: str, allow_inf: bool) -> None:
    if type(value) is float:
        if not math.isfinite(value) and (math.isnan(value) or not allow_inf):
            finite = "a number (inf allowed)" if allow_inf else "a finite number"
            raise ConfigError(f"must be {finite}, got {value}", key=key)
    elif type(value) is tuple:
        if all(type(v) is float and v - v == 0.0 for v in value):
            return  # every item a finite float: the common case
        for i, v in enumerate(value):
            _check_finite(v, f"{key}[{i}]", allow_inf)


def _int(value: Any, key: str, source: str, table: Table | None) -> Any:
    if type(value) is int:
        return value
    if isinstance(value, bool) or not isinstance(value, numbers.Integral):
        raise _fail(f"expected an integer, got {_got(value)}", key, source)
    return int(value)


def _bool(value: Any, key: str, source: str, table: Table | None) -> Any:
    if isinstance(value, bool):
        return value
    if isinstance(value, np.bool_):
        return bool(value)
    raise _fail(f"expected bool, got {_got(value)}", key, source)


def _str(value: Any, key: str, source: str, table: Table | None) -> Any:
    if isinstance(value, str):
        return value
    if isinstance(value, os.PathLike):
        return os.fspath(value)
    raise _fail(f"expected str, got {_got(value)}", key, source)


class _Plan:
    """The checks of one class: each init field's, and which fields hold floats."""

    __slots__ = ("checks", "floats")

    def __init__(self, cls: type) -> None:
        hints = typing.get_type_hints(cls)
        checks: list[tuple[str, _Check]] = []
        floats: list[tuple[str, bool]] = []
        for f in dataclasses.fields(cls):
            if not f.init:
                continue
            tp = hints[f.name]
            try:
                checks.append((f.name, checker(tp)))
            except TypeError as e:
                raise TypeError(f"{cls.__qualname__}.{f.name}: {e}") from None
            if _has_float(tp):
                floats.append((f.name, bool(f.metadata.get("inf"))))
        self.checks = tuple(checks)
        self.floats = tuple(floats)


_PLANS: dict[type, _Plan] = {}


def _plan(cls: type) -> _Plan:
    plan = _PLANS.get(cls)
    if plan is None:
        plan = _PLANS[cls] = _Plan(cls)
    return plan


def check_fields(obj: Any) -> None:
    """Check and coerce every field of the frozen dataclass instance ``obj`` in place.

    Raises:
        ConfigError: Naming the field (``key``) and what would be valid.
        TypeError: On an annotation the checks do not support, naming the field.
    """
    for name, check in _plan(type(obj)).checks:
        value = getattr(obj, name)
        if type(value) in check.exact:
            continue
        new = check.fn(value, name, "", None)
        if new is not value:
            object.__setattr__(obj, name, new)


def check_finite(obj: Any) -> None:
    """Refuse a NaN in any float field of ``obj``, and ``±inf`` unless :data:`ALLOW_INF`.

    Raises:
        ConfigError: Naming the field (and item index).
    """
    for name, allow_inf in _plan(type(obj)).floats:
        value = getattr(obj, name)
        if type(value) is float and value - value == 0.0:  # finite: inf - inf and NaN are NaN
            continue
        _check_finite(value, name, allow_inf)


def validated(cls: type[T]) -> type[T]:
    """Mark a frozen dataclass as a spec that checks its fields on every construction.

    Put it above ``@dataclass(frozen=True)``. The type checks of :func:`check_fields`
    run before the class's own ``__post_init__`` (which may then rely on the types,
    and gives its own messages for out-of-range values), :func:`check_finite` after.

    Raises:
        TypeError: If ``cls`` is not a dataclass.
    """
    if not (isinstance(cls, type) and dataclasses.is_dataclass(cls)):
        raise TypeError(f"@validated needs a dataclass, got {cls!r}")
    post = getattr(cls, "__post_init__", None)
    if post is not None:  # the generated __init__ calls __post_init__: check there, first

        def __post_init__(self: Any) -> None:
            check_fields(self)
            post(self)
            check_finite(self)

        __post_init__.__doc__ = post.__doc__
        cls.__post_init__ = __post_init__  # type: ignore[attr-defined]
    else:
        init = cls.__init__

        @functools.wraps(init)
        def __init__(self: Any, *args: Any, **kwargs: Any) -> None:
            init(self, *args, **kwargs)
            check_fields(self)
            check_finite(self)

        cls.__init__ = __init__  # type: ignore[method-assign]
    SPECS.append(cls)
    return cls
