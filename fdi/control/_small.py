"""Helpers of the small-batch path: the control laws on Python floats.

A numpy call costs about 1 µs however small its arrays, and one step of the
fuzzy PID needs some 40 of them. For a batch of a few joint values (a single
run of a 2- or 6-joint arm) the same arithmetic on Python floats is several
times cheaper. Each operation is the same IEEE double operation in the same
order as the numpy path, so both paths give bit-identical results. The small
path takes only float64 ndarrays of shape ``(B, nv)``; any other input goes
through numpy (which converts, broadcasts or explains).
"""

from __future__ import annotations

import struct
from typing import Any

import numpy as np
from numpy.typing import NDArray

__all__ = ["SMALL_BATCH", "Packer", "as_floats", "floats_of", "is_plain"]

#: Batches of at most this many joint values (``B * nv``) take the small-batch path.
SMALL_BATCH = 8

_F64 = np.dtype(np.float64)
_ND = np.ndarray


def as_floats(
    shape: tuple[int, int], a: Any, b: Any, c: Any, d: Any
) -> tuple[list[float], list[float], list[float], list[float]] | None:
    """Four arrays as flat lists of floats, or ``None`` unless all are float64 of ``shape``."""
    if not (
        type(a) is _ND
        and type(b) is _ND
        and type(c) is _ND
        and type(d) is _ND
        and a.dtype is _F64
        and b.dtype is _F64
        and c.dtype is _F64
        and d.dtype is _F64
        and a.shape == shape
        and b.shape == shape
        and c.shape == shape
        and d.shape == shape
    ):
        return None
    if shape[0] == 1:
        return a.tolist()[0], b.tolist()[0], c.tolist()[0], d.tolist()[0]
    return a.ravel().tolist(), b.ravel().tolist(), c.ravel().tolist(), d.ravel().tolist()


def is_plain(x: Any, shape: tuple[int, int]) -> bool:
    """Whether ``x`` is a float64 ndarray of ``shape``."""
    return type(x) is _ND and x.dtype is _F64 and x.shape == shape


def floats_of(x: Any) -> list[float]:
    """A model's result (any array-like) as a flat list of floats."""
    if type(x) is _ND and x.dtype is _F64:
        return x.ravel().tolist()
    return np.asarray(x, dtype=float).ravel().tolist()


class Packer:
    """Writes ``n`` floats into a C-contiguous float64 array in one call (``struct``)."""

    def __init__(self, n: int) -> None:
        self.n = n
        self._pack_into = struct.Struct(f"={n}d").pack_into

    def __reduce__(self) -> tuple[type[Packer], tuple[int]]:
        return Packer, (self.n,)

    def into(self, out: NDArray[np.float64], values: list[float]) -> None:
        """``out.flat[:] = values`` (``out`` C-contiguous float64 of ``n`` elements)."""
        self._pack_into(out, 0, *values)  # type: ignore[arg-type]

    def new(self, shape: tuple[int, ...], values: list[float]) -> NDArray[np.float64]:
        """A new array of ``shape`` holding ``values`` in C order."""
        out = np.empty(shape)
        self._pack_into(out, 0, *values)  # type: ignore[arg-type]
        return out
