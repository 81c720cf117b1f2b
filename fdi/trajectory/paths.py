"""Cartesian paths in world coordinates, parameterised by arc length.

Every path maps an arc length ``s`` (m, from the path's start) to a point, the
unit tangent ``dp/ds`` and the curvature vector ``d2p/ds2``, vectorised over
arrays of ``s``. Closed paths (:class:`Ellipse`, :class:`Circle`) wrap ``s``
modulo their length; open ones clip it to ``[0, length]``. The ellipse and the
circle also run by their angle, ``theta = phase + omega t`` (:meth:`Ellipse.native`),
as the seed's eq. 20 does.
"""

from __future__ import annotations

import math
from abc import ABC, abstractmethod
from dataclasses import dataclass, field

import numpy as np
from numpy.typing import ArrayLike, NDArray

from fdi.errors import ConfigError
from fdi.trajectory.arclength import ArcLengthTable

__all__ = ["Circle", "Ellipse", "Line", "Path", "Polyline"]

FloatArray = NDArray[np.float64]
Vec3 = tuple[float, float, float]


def _vec3(value: ArrayLike, key: str, cls: str) -> Vec3:
    v = np.asarray(value, dtype=float)
    if v.shape != (3,) or not np.all(np.isfinite(v)):
        raise ConfigError(f"{cls}: expected a finite 3-vector in m, got {value!r}", key=key)
    return (float(v[0]), float(v[1]), float(v[2]))


def _unit(value: ArrayLike, key: str, cls: str) -> Vec3:
    v = np.asarray(_vec3(value, key, cls))
    n = float(np.linalg.norm(v))
    if abs(n - 1.0) > 1e-6:
        raise ConfigError(
            f"{cls}: {key} must be a unit vector, got {value!r} (norm {n:.6g})", key=key
        )
    return _vec3(v / n, key, cls)


def _frame(u: ArrayLike, w: ArrayLike, cls: str) -> tuple[Vec3, Vec3]:
    uu, ww = _unit(u, "u", cls), _unit(w, "w", cls)
    if abs(float(np.dot(uu, ww))) > 1e-6:
        raise ConfigError(
            f"{cls}: axes u = {uu} and w = {ww} must be orthogonal (u . w = "
            f"{float(np.dot(uu, ww)):.3g})",
            key="w",
        )
    return uu, ww


class Path(ABC):
    """A curve in world coordinates parameterised by arc length ``s`` (m)."""

    #: Whether the path ends where it starts (``s`` wraps modulo the length).
    closed: bool = False

    @property
    @abstractmethod
    def length(self) -> float:
        """Arc length of the whole path, m."""

    @abstractmethod
    def evaluate(self, s: ArrayLike) -> tuple[FloatArray, FloatArray, FloatArray]:
        """Point ``p``, tangent ``dp/ds`` and curvature vector ``d2p/ds2``, each ``(..., 3)``."""

    def _s(self, s: ArrayLike) -> FloatArray:
        s = np.asarray(s, dtype=float)
        if self.closed:
            return np.mod(s, self.length)
        return np.clip(s, 0.0, self.length)

    def point(self, s: ArrayLike) -> FloatArray:
        """Points ``p(s)``, shape ``(..., 3)``, m."""
        return self.evaluate(s)[0]

    def tangent(self, s: ArrayLike) -> FloatArray:
        """Unit tangents ``dp/ds``, shape ``(..., 3)``."""
        return self.evaluate(s)[1]

    def curvature(self, s: ArrayLike) -> FloatArray:
        """Curvature vectors ``d2p/ds2``, shape ``(..., 3)``, 1/m (norm = 1 / radius)."""
        return self.evaluate(s)[2]


@dataclass(frozen=True)
class Line(Path):
    """The straight segment from ``start`` to ``end`` (m): ``p = start + s d``, ``d`` unit."""

    start: Vec3
    end: Vec3

    def __post_init__(self) -> None:
        object.__setattr__(self, "start", _vec3(self.start, "start", "Line"))
        object.__setattr__(self, "end", _vec3(self.end, "end", "Line"))
        if self.length <= 1e-12:
            raise ConfigError(f"Line: start and end coincide at {self.start}", key="end")

    @property
    def length(self) -> float:
        """``|end - start|``, m."""
        return float(np.linalg.norm(np.subtract(self.end, self.start)))

    def evaluate(self, s: ArrayLike) -> tuple[FloatArray, FloatArray, FloatArray]:
        """See :meth:`Path.evaluate`; the curvature is 0."""
        s = self._s(s)
        d = np.subtract(self.end, self.start) / self.length
        p = np.asarray(self.start) + s[..., None] * d
        return p, np.broadcast_to(d, p.shape).copy(), np.zeros_like(p)


@dataclass(frozen=True)
class Polyline(Path):
    """Straight segments through ``points`` (m), traversed in order.

    The tangent jumps at interior vertices (the curvature vector there is an impulse,
    reported as 0): a timing law should stop at vertices if the arm must follow
    the corners exactly.
    """

    points: tuple[Vec3, ...]
    _cum: FloatArray = field(init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        pts = tuple(_vec3(p, f"points[{i}]", "Polyline") for i, p in enumerate(self.points))
        if len(pts) < 2:
            raise ConfigError(f"Polyline: needs at least 2 points, got {len(pts)}", key="points")
        seg = np.linalg.norm(np.diff(np.asarray(pts), axis=0), axis=1)
        if np.any(seg <= 1e-12):
            i = int(np.flatnonzero(seg <= 1e-12)[0])
            raise ConfigError(
                f"Polyline: points {i} and {i + 1} coincide at {pts[i]}", key=f"points[{i + 1}]"
            )
        object.__setattr__(self, "points", pts)
        object.__setattr__(self, "_cum", np.concatenate([[0.0], np.cumsum(seg)]))

    @property
    def length(self) -> float:
        """Sum of the segment lengths, m."""
        return float(self._cum[-1])

    def evaluate(self, s: ArrayLike) -> tuple[FloatArray, FloatArray, FloatArray]:
        """See :meth:`Path.evaluate`; at a vertex the tangent is the next segment's."""
        s = self._s(s)
        pts = np.asarray(self.points)
        k = np.clip(np.searchsorted(self._cum, s, side="right") - 1, 0, len(pts) - 2)
        d = (pts[k + 1] - pts[k]) / (self._cum[k + 1] - self._cum[k])[..., None]
        p = pts[k] + (s - self._cum[k])[..., None] * d
        return p, d, np.zeros_like(p)


@dataclass(frozen=True)
class Circle(Path):
    """A circle ``p = center + R (cos theta u + sin theta w)``, ``theta = phase + s / R``.

    Attributes:
        center: Centre, world, m.
        radius: Radius ``R``, m.
        u: Unit vector toward the point at ``theta = 0``.
        w: Unit vector orthogonal to ``u``, toward which ``theta`` turns.
        phase: Start angle, rad.
    """

    center: Vec3
    radius: float
    u: Vec3 = (1.0, 0.0, 0.0)
    w: Vec3 = (0.0, 0.0, 1.0)
    phase: float = 0.0
    closed = True

    def __post_init__(self) -> None:
        object.__setattr__(self, "center", _vec3(self.center, "center", "Circle"))
        if not (math.isfinite(self.radius) and self.radius > 0.0):
            raise ConfigError(f"Circle: radius must be positive, got {self.radius}", key="radius")
        u, w = _frame(self.u, self.w, "Circle")
        object.__setattr__(self, "u", u)
        object.__setattr__(self, "w", w)

    @property
    def length(self) -> float:
        """``2 pi R``, m."""
        return 2.0 * math.pi * self.radius

    def _at(self, theta: FloatArray) -> tuple[FloatArray, FloatArray, FloatArray]:
        """``p``, ``dp/dtheta``, ``d2p/dtheta2``."""
        c, s = np.cos(theta)[..., None], np.sin(theta)[..., None]
        u, w, r = np.asarray(self.u), np.asarray(self.w), self.radius
        return (
            np.asarray(self.center) + r * (c * u + s * w),
            r * (-s * u + c * w),
            -r * (c * u + s * w),
        )

    def evaluate(self, s: ArrayLike) -> tuple[FloatArray, FloatArray, FloatArray]:
        """See :meth:`Path.evaluate`: ``dp/ds = p' / R``, ``d2p/ds2 = p'' / R^2``."""
        p, d1, d2 = self._at(self.phase + self._s(s) / self.radius)
        return p, d1 / self.radius, d2 / self.radius**2

    def native(self, t: ArrayLike, omega: float) -> tuple[FloatArray, FloatArray, FloatArray]:
        """Run by the angle ``theta = phase + omega t``: ``p``, ``dp/dt``, ``d2p/dt2``."""
        p, d1, d2 = self._at(self.phase + omega * np.asarray(t, dtype=float))
        return p, omega * d1, omega**2 * d2


@dataclass(frozen=True)
class Ellipse(Path):
    """An ellipse ``p = center + a cos theta u + b sin theta w``.

    The seed's eq. 20, ``x = 0.3 cos(pi t / 4)``, ``y = 0.7 sin(pi t / 4)``, is
    ``Ellipse(center=(0, 0, 0), a=0.3, b=0.7, u=(1, 0, 0), w=(0, 0, 1))`` on
    ``arm2dof`` run with ``native(t, omega=pi / 4)``. Arc length (eq. 12),
    ``s(theta) = integral_phase^theta |p'(v)| dv``, comes from an :class:`ArcLengthTable`.

    Attributes:
        center: Centre, world, m.
        a: Semi-axis along ``u``, m.
        b: Semi-axis along ``w``, m.
        u: Unit vector of the ``a`` axis (toward the point at ``theta = 0``).
        w: Unit vector of the ``b`` axis, orthogonal to ``u``.
        phase: Start angle ``theta`` at ``s = 0`` (or ``t = 0``), rad.
    """

    center: Vec3
    a: float
    b: float
    u: Vec3 = (1.0, 0.0, 0.0)
    w: Vec3 = (0.0, 0.0, 1.0)
    phase: float = 0.0
    _table: ArcLengthTable = field(init=False, repr=False, compare=False)
    closed = True

    def __post_init__(self) -> None:
        object.__setattr__(self, "center", _vec3(self.center, "center", "Ellipse"))
        for key in ("a", "b"):
            value = getattr(self, key)
            if not (math.isfinite(value) and value > 0.0):
                raise ConfigError(
                    f"Ellipse: semi-axis {key} must be positive, got {value}", key=key
                )
        u, w = _frame(self.u, self.w, "Ellipse")
        object.__setattr__(self, "u", u)
        object.__setattr__(self, "w", w)
        a, b, phase = float(self.a), float(self.b), float(self.phase)

        def speed(v: FloatArray) -> FloatArray:
            # |p'(theta)| = sqrt(a^2 sin^2 theta + b^2 cos^2 theta)
            return np.hypot(a * np.sin(phase + v), b * np.cos(phase + v))

        object.__setattr__(self, "_table", ArcLengthTable(speed, 2.0 * math.pi))

    @property
    def length(self) -> float:
        """Perimeter, m (``4 a_max E(1 - a_min^2 / a_max^2)`` in closed form)."""
        return self._table.length

    def angle(self, s: ArrayLike) -> FloatArray:
        """Angle ``theta`` at arc length ``s`` (from the start phase), rad."""
        return self.phase + self._table.parameter(self._s(s))

    def arc_length(self, theta: ArrayLike) -> FloatArray:
        """Arc length from the start to angle ``theta`` in ``[phase, phase + 2 pi]``, m."""
        return self._table.arc_length(np.asarray(theta, dtype=float) - self.phase)

    def _at(self, theta: FloatArray) -> tuple[FloatArray, FloatArray, FloatArray]:
        """``p``, ``dp/dtheta``, ``d2p/dtheta2``."""
        c, s = np.cos(theta)[..., None], np.sin(theta)[..., None]
        au, bw = self.a * np.asarray(self.u), self.b * np.asarray(self.w)
        return np.asarray(self.center) + c * au + s * bw, -s * au + c * bw, -c * au - s * bw

    def evaluate(self, s: ArrayLike) -> tuple[FloatArray, FloatArray, FloatArray]:
        """See :meth:`Path.evaluate`.

        With ``p' = dp/dtheta``, ``sigma = |p'|``: ``dp/ds = p' / sigma`` and
        ``d2p/ds2 = (p'' - (T . p'') T) / sigma^2``.
        """
        p, d1, d2 = self._at(self.angle(s))
        sigma = np.linalg.norm(d1, axis=-1, keepdims=True)
        tangent = d1 / sigma
        normal_part = d2 - np.sum(tangent * d2, axis=-1, keepdims=True) * tangent
        return p, tangent, normal_part / sigma**2

    def native(self, t: ArrayLike, omega: float) -> tuple[FloatArray, FloatArray, FloatArray]:
        """Run by the angle ``theta = phase + omega t``: ``p``, ``dp/dt``, ``d2p/dt2``.

        ``dp/dt = omega p'(theta)``, ``d2p/dt2 = omega^2 p''(theta)``; the period is
        ``2 pi / |omega|`` (8 s for the seed's ``omega = pi / 4`` rad/s).
        """
        p, d1, d2 = self._at(self.phase + omega * np.asarray(t, dtype=float))
        return p, omega * d1, omega**2 * d2
