"""A detector threshold given once for every channel or once per channel."""

from __future__ import annotations

import math
from typing import TypeAlias

import numpy as np
from numpy.typing import NDArray

from fdi.errors import ConfigError

__all__ = ["Levels", "check_levels", "levels"]

#: A threshold: one value for every channel, or a tuple with one value per channel.
Levels: TypeAlias = float | tuple[float, ...]


def check_levels(value: Levels, key: str = "threshold") -> None:
    """Check that every value of a threshold is > 0 (``inf`` allowed, NaN not).

    Raises:
        ConfigError: Naming the key (and the channel index of a tuple entry).
    """
    values = value if isinstance(value, tuple) else (value,)
    if isinstance(value, tuple) and not value:
        raise ConfigError("needs one value per channel, got an empty array", key=key)
    for i, x in enumerate(values):
        if not (isinstance(x, int | float) and not math.isnan(x) and x > 0):
            where = f"{key}[{i}]" if isinstance(value, tuple) else key
            raise ConfigError(f"must be > 0, got {x!r}", key=where)


def levels(value: Levels, nv: int, name: str) -> NDArray[np.float64]:
    """The threshold per channel ``(nv,)``.

    Raises:
        ValueError: If a per-channel threshold has another number of channels.
    """
    if isinstance(value, tuple):
        if len(value) != nv:
            raise ValueError(
                f"detector {name!r} has a threshold for {len(value)} channels, "
                f"reset asked for nv = {nv}"
            )
        return np.array(value, dtype=np.float64)
    return np.full(nv, float(value))
