"""The size axis of a campaign's fault grid: its unit, and sizes as a list or log-spaced.

A grid's ``sizes`` are a list, or ``{log = [lo, hi], n = N}``: ``N`` sizes
``x_i = lo (hi / lo)^(i / (N - 1))`` (log-spaced, ends included). ``unit`` says what
they measure (:class:`SizeUnit`); ``by_type`` gives a type its own axis, e.g.::

    [faults]
    sizes = {log = [1.0, 100.0], n = 8}
    unit = "sigma"
    sensor_sizes = [1.0, 10.0, 100.0]  # sensor bias, noise, drift: σ of the measurement noise
    [faults.by_type.loss_of_effectiveness]
    unit = "natural"
    sizes = {log = [0.005, 0.5], n = 8}
"""

from __future__ import annotations

import enum
import math
from typing import Any

from fdi.errors import ConfigError
from fdi.faults.spec import fault_kind

__all__ = ["SizeUnit", "size_axes", "size_values"]


class SizeUnit(enum.Enum):
    """The unit of a campaign's fault sizes."""

    #: A fraction in (0, 1] of the joint's effort limit or range (:mod:`fdi.faults.sizing`).
    FRACTION = "fraction"
    #: The type's own unit (N·m, rad, N, kg, ...), any nonzero value the type accepts.
    NATURAL = "natural"
    #: A multiple > 0 of the fault-free residual's standard deviation on the fault's
    #: joint (:func:`fdi.faults.sizing.sigma_size`; the scale is the base scenario's
    #: fitted calibration).
    SIGMA = "sigma"
    #: A multiple > 0 of the fault-free position measurement's σ on the fault's joint
    #: (:func:`fdi.faults.sizing.noise_unit`; sensor bias, noise and drift only).
    NOISE = "noise"


def size_values(value: Any, unit: SizeUnit, key: str) -> tuple[float, ...]:
    """A size axis as floats: a list, or ``{log = [lo, hi], n = N}`` (``N`` log-spaced points).

    Raises:
        ConfigError: On an empty list, a bad table, or a size outside the unit's
            range (a fraction in (0, 1], a σ multiple > 0, a finite nonzero natural size).
    """
    if isinstance(value, dict):
        if set(value) != {"log", "n"}:
            raise ConfigError(
                f"a size table takes log = [lo, hi] and n, got keys {sorted(value)}", key=key
            )
        bounds, n = value["log"], value["n"]
        if isinstance(n, bool) or not isinstance(n, int) or n < 1:
            raise ConfigError(f"must be an integer >= 1, got {n!r}", key=f"{key}.n")
        if (
            not isinstance(bounds, list | tuple)
            or len(bounds) != 2
            or not all(_real(b) and b > 0 for b in bounds)
            or not bounds[0] <= bounds[1]
        ):
            raise ConfigError(
                f"must be [lo, hi] with 0 < lo <= hi, got {bounds!r}", key=f"{key}.log"
            )
        lo, hi = float(bounds[0]), float(bounds[1])
        # x_i = lo (hi / lo)^(i / (n - 1)), 12 significant digits
        points = [lo] if n == 1 else [lo * (hi / lo) ** (i / (n - 1)) for i in range(n)]
        values = tuple(float(f"{x:.12g}") for x in points)
    elif isinstance(value, list | tuple):
        if not value:
            raise ConfigError("is empty: the fault grid would hold no run", key=key)
        for i, x in enumerate(value):
            if not _real(x):
                raise ConfigError(f"must be a number, got {x!r}", key=f"{key}[{i}]")
        values = tuple(float(x) for x in value)
    else:
        raise ConfigError(
            f"expected a list of sizes or {{log = [lo, hi], n = N}}, got {value!r}", key=key
        )
    for i, x in enumerate(values):
        if unit is SizeUnit.FRACTION and not (math.isfinite(x) and 0.0 < x <= 1.0):
            raise ConfigError(f"relative size must be in (0, 1], got {x}", key=f"{key}[{i}]")
        if unit in (SizeUnit.SIGMA, SizeUnit.NOISE) and not (math.isfinite(x) and x > 0.0):
            raise ConfigError(f"a multiple of σ must be > 0, got {x}", key=f"{key}[{i}]")
        if unit is SizeUnit.NATURAL and not (math.isfinite(x) and x != 0.0):
            raise ConfigError(f"must be finite and nonzero, got {x}", key=f"{key}[{i}]")
    return values


def _real(x: Any) -> bool:
    return not isinstance(x, bool) and isinstance(x, int | float) and math.isfinite(x)


def size_axes(by_type: Any, unit_default: SizeUnit) -> dict[str, dict[str, Any]] | None:
    """A grid's ``by_type`` checked and expanded: ``{type: {"unit": str, "sizes": [float]}}``.

    Raises:
        ConfigError: On an unknown type, key or unit, or a bad size axis.
    """
    if by_type is None:
        return None
    if not isinstance(by_type, dict):
        raise ConfigError("expected a table of fault type -> size axis", key="by_type")
    out = {}
    for name, table in by_type.items():
        key = f"by_type.{name}"
        fault_kind(name, key=key)
        if not isinstance(table, dict) or "sizes" not in table:
            raise ConfigError("expected a table with sizes (and unit)", key=key)
        extra = sorted(set(table) - {"unit", "sizes"})
        if extra:
            raise ConfigError(f"unknown key {extra[0]!r}; valid: sizes, unit", key=key)
        raw = table.get("unit", unit_default)
        try:
            unit = raw if isinstance(raw, SizeUnit) else SizeUnit(raw)
        except ValueError as e:
            raise ConfigError(
                f"unknown unit {raw!r}; valid: {', '.join(u.value for u in SizeUnit)}",
                key=f"{key}.unit",
            ) from e
        values = size_values(table["sizes"], unit, f"{key}.sizes")
        out[name] = {"unit": unit.value, "sizes": list(values)}
    return out
