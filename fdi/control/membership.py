"""Piecewise-linear membership functions: triangular and trapezoidal.

Both follow the ``trimf``/``trapmf`` conventions of MATLAB and scikit-fuzzy:

- ``trimf(a, b, c)`` rises linearly from 0 at ``a`` to 1 at ``b`` and falls to
  0 at ``c`` (``a <= b <= c``);
- ``trapmf(a, b, c, d)`` rises from 0 at ``a`` to 1 at ``b``, stays 1 up to
  ``c`` and falls to 0 at ``d`` (``a <= b <= c <= d``).

A degenerate side (``a == b`` or ``c == d``) is a vertical edge: the value is 1
on the plateau side and 0 beyond, so ``trapmf(-3, -3, -2, -1)`` is a left
shoulder that is 1 at ``x = -3``. A triangle is the trapezoid with ``b == c``,
which is how :class:`MembershipBank` evaluates many sets at once.
"""

from __future__ import annotations

import enum
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

from fdi.errors import ConfigError

__all__ = ["MFKind", "MembershipBank", "MembershipFunction", "trapmf", "trimf"]


class MFKind(enum.Enum):
    """Shape of a membership function, named as in MATLAB and scikit-fuzzy."""

    TRIMF = "trimf"
    TRAPMF = "trapmf"


_N_POINTS = {MFKind.TRIMF: 3, MFKind.TRAPMF: 4}


def trapmf(x: ArrayLike, a: float, b: float, c: float, d: float) -> NDArray[np.float64]:
    """Trapezoidal membership ``max(0, min((x - a)/(b - a), 1, (d - x)/(d - c)))``.

    Args:
        x: Points of the universe (any shape).
        a: Left foot.
        b: Left shoulder (``a <= b``); ``a == b`` is a vertical left edge.
        c: Right shoulder (``b <= c``).
        d: Right foot (``c <= d``); ``c == d`` is a vertical right edge.

    Returns:
        Membership degrees in [0, 1], shaped like ``x``.
    """
    xa = np.asarray(x, dtype=float)
    inv_l = 1.0 / (b - a) if b > a else 0.0
    inv_r = 1.0 / (d - c) if d > c else 0.0
    left = np.where(xa >= b, 1.0, (xa - a) * inv_l)
    right = np.where(xa <= c, 1.0, (d - xa) * inv_r)
    return np.clip(np.minimum(left, right), 0.0, 1.0)


def trimf(x: ArrayLike, a: float, b: float, c: float) -> NDArray[np.float64]:
    """Triangular membership, the trapezoid ``trapmf(x, a, b, b, c)``.

    Args:
        x: Points of the universe (any shape).
        a: Left foot.
        b: Peak (``a <= b <= c``).
        c: Right foot.

    Returns:
        Membership degrees in [0, 1], shaped like ``x``.
    """
    return trapmf(x, a, b, b, c)


@dataclass(frozen=True)
class MembershipFunction:
    """One triangular or trapezoidal membership function.

    Attributes:
        kind: ``trimf`` (3 points) or ``trapmf`` (4 points).
        points: Break points in non-decreasing order, in universe units.
    """

    kind: MFKind
    points: tuple[float, ...]

    def __post_init__(self) -> None:
        n = _N_POINTS[self.kind]
        if len(self.points) != n:
            raise ConfigError(
                f"{self.kind.value} needs {n} points, got {len(self.points)}: {list(self.points)}",
                key="points",
            )
        if any(q < p for p, q in zip(self.points, self.points[1:], strict=False)):
            raise ConfigError(
                f"points must be non-decreasing, got {list(self.points)}", key="points"
            )

    @property
    def trapezoid(self) -> tuple[float, float, float, float]:
        """The equivalent ``(a, b, c, d)`` of :func:`trapmf`."""
        p = self.points
        if self.kind is MFKind.TRIMF:
            return (p[0], p[1], p[1], p[2])
        return (p[0], p[1], p[2], p[3])

    def __call__(self, x: ArrayLike) -> NDArray[np.float64]:
        """Membership degrees of ``x`` (any shape)."""
        return trapmf(x, *self.trapezoid)


class MembershipBank:
    """Several membership functions evaluated together over a batch of points.

    Args:
        functions: The sets, in label order.

    Each call is a handful of numpy operations over ``(..., n_sets)``.
    """

    def __init__(self, functions: tuple[MembershipFunction, ...] | list[MembershipFunction]):
        traps = np.array([f.trapezoid for f in functions], dtype=float).reshape(-1, 4)
        a, b, c, d = traps.T
        self.n_sets = traps.shape[0]
        self._a = a.copy()
        self._b = b.copy()
        self._c = c.copy()
        self._d = d.copy()
        self._inv_l = np.divide(1.0, b - a, out=np.zeros_like(a), where=b > a)
        self._inv_r = np.divide(1.0, d - c, out=np.zeros_like(d), where=d > c)

    def __call__(self, x: ArrayLike) -> NDArray[np.float64]:
        """Degrees of every set at ``x``: shape ``x.shape + (n_sets,)``."""
        xe = np.asarray(x, dtype=float)[..., None]
        left = np.where(xe >= self._b, 1.0, (xe - self._a) * self._inv_l)
        right = np.where(xe <= self._c, 1.0, (self._d - xe) * self._inv_r)
        return np.clip(np.minimum(left, right), 0.0, 1.0)
