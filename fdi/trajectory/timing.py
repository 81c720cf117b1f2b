"""Timing laws: how a path is traversed in time.

:class:`ProfileTiming` runs the arc length with a velocity profile::

    p = p(s(t)),  dp/dt = T sd,  d2p/dt2 = K sd^2 + T sdd

with ``T = dp/ds`` and ``K = d2p/ds2``. :class:`NativeTiming` runs an ellipse or
circle by its angle ``theta = phase + omega t``, the seed's law (eq. 20, ``omega = pi/4``
rad/s, period 8 s).
"""

from __future__ import annotations

import math
from abc import ABC, abstractmethod
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

from fdi.errors import ConfigError
from fdi.trajectory.paths import Circle, Ellipse, Path
from fdi.trajectory.profiles import Profile

__all__ = ["CartesianSamples", "NativeTiming", "ProfileTiming", "Timing"]

FloatArray = NDArray[np.float64]


@dataclass(frozen=True, eq=False)
class CartesianSamples:
    """End-effector reference at sample times.

    Attributes:
        t: Times ``(n,)``, s.
        p: Positions ``(n, 3)``, world, m.
        pd: Velocities ``(n, 3)``, m/s.
        pdd: Accelerations ``(n, 3)``, m/s^2.
    """

    t: FloatArray
    p: FloatArray
    pd: FloatArray
    pdd: FloatArray


class Timing(ABC):
    """A law ``t -> (p, dp/dt, d2p/dt2)`` for a path."""

    @abstractmethod
    def duration(self, path: Path) -> float:
        """The natural duration of the motion on ``path``, s."""

    @abstractmethod
    def sample(self, path: Path, t: ArrayLike) -> CartesianSamples:
        """The reference at times ``t`` (s)."""


@dataclass(frozen=True)
class ProfileTiming(Timing):
    """Run the arc length ``s`` from 0 with a velocity profile.

    Attributes:
        profile: The motion law of ``s``; its distance must not exceed an open
            path's length (a closed path wraps, so laps are allowed).
    """

    profile: Profile

    def _check(self, path: Path) -> None:
        if not path.closed and self.profile.distance > path.length + 1e-9:
            raise ConfigError(
                f"profile distance {self.profile.distance:.6g} m exceeds the length "
                f"{path.length:.6g} m of the open {type(path).__name__}",
                key="distance",
            )

    def duration(self, path: Path) -> float:
        """The profile's duration, s."""
        self._check(path)
        return self.profile.duration

    def sample(self, path: Path, t: ArrayLike) -> CartesianSamples:
        """``p = p(s)``, ``dp/dt = T sd``, ``d2p/dt2 = K sd^2 + T sdd``."""
        self._check(path)
        t = np.asarray(t, dtype=float)
        s, sd, sdd = self.profile.evaluate(t)
        p, tangent, curv = path.evaluate(s)
        sd, sdd = sd[..., None], sdd[..., None]
        return CartesianSamples(t, p, tangent * sd, curv * sd**2 + tangent * sdd)


@dataclass(frozen=True)
class NativeTiming(Timing):
    """Run an :class:`Ellipse` or :class:`Circle` at the constant angular rate ``omega``.

    Attributes:
        omega: ``d theta / dt``, rad/s (negative runs backwards).
        turns: Number of revolutions making up :meth:`duration`.
    """

    omega: float
    turns: float = 1.0

    def __post_init__(self) -> None:
        if not (math.isfinite(self.omega) and self.omega != 0.0):
            raise ConfigError(f"omega must be finite and nonzero, got {self.omega}", key="omega")
        if not (math.isfinite(self.turns) and self.turns > 0.0):
            raise ConfigError(f"turns must be positive, got {self.turns}", key="turns")

    @property
    def period(self) -> float:
        """``2 pi / |omega|``, s."""
        return 2.0 * math.pi / abs(self.omega)

    def duration(self, path: Path) -> float:
        """``turns * 2 pi / |omega|``, s."""
        self._native(path)
        return self.turns * self.period

    @staticmethod
    def _native(path: Path) -> Ellipse | Circle:
        if not isinstance(path, Ellipse | Circle):
            raise ConfigError(
                f"native timing runs an Ellipse or Circle by its angle, got {type(path).__name__}; "
                "use ProfileTiming with a Trapezoidal or SCurve profile",
                key="timing",
            )
        return path

    def sample(self, path: Path, t: ArrayLike) -> CartesianSamples:
        """``theta = phase + omega t``; see :meth:`Ellipse.native`."""
        t = np.asarray(t, dtype=float)
        p, pd, pdd = self._native(path).native(t, self.omega)
        return CartesianSamples(t, p, pd, pdd)
