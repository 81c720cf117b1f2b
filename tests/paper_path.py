"""Test helpers: the seed paper's reference trajectory and a variant its arm can follow.

``paper``: eq. 20, ``x = 0.3 cos(pi t / 4)``, ``y = 0.7 sin(pi t / 4)`` in the arm's
plane, world ``(x, z)`` for ``arm2dof``: period 8 s, perimeter 3.268567 m. On the
0.5 m + 0.3 m arm it needs the elbow to +-146 deg (limit +-90), the shoulder through
360 deg (limit +-120) and speeds to 108 deg/s and 62 deg/s (limit 30 deg/s).

``paper-feasible``: the same ellipse scaled by 1/4 (semi-axes 0.075 m and 0.175 m,
ratio 0.3:0.7) and re-centred 0.70 m in front of the shoulder, run by the same law
``omega = pi / 4`` rad/s for one 8 s period, elbow up. The tip stays at 0.625 to
0.775 m from the shoulder; on ``arm2dof`` the shoulder spans 3.5 to 36.8 deg, the
elbow -80.3 to -29.7 deg, and the peak speeds are 13.9 and 19.9 deg/s, within
80 % of the 30 deg/s limit.
"""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import ArrayLike

from fdi.kinematics import Elbow
from fdi.trajectory.paths import Ellipse
from fdi.trajectory.timing import NativeTiming

__all__ = [
    "FEASIBLE_CENTER",
    "FEASIBLE_SCALE",
    "PAPER_ELBOW",
    "PAPER_OMEGA",
    "PAPER_PERIOD",
    "PAPER_SEMI_AXES",
    "paper_ellipse",
    "paper_feasible_ellipse",
    "paper_timing",
]

#: Angular rate of eq. 20, rad/s.
PAPER_OMEGA = math.pi / 4
#: One revolution at :data:`PAPER_OMEGA`, s.
PAPER_PERIOD = 2 * math.pi / PAPER_OMEGA
#: Semi-axes ``(a, b)`` of eq. 20 along the plane's x and y, m.
PAPER_SEMI_AXES = (0.3, 0.7)
#: Elbow branch used by both variants.
PAPER_ELBOW = Elbow.UP
#: Scale of the feasible variant's semi-axes relative to the paper's.
FEASIBLE_SCALE = 0.25
#: Centre of the feasible variant relative to the shoulder, in the arm's plane
#: coordinates (world x, z for ``arm2dof``), m.
FEASIBLE_CENTER = (0.70, 0.0)


def _ellipse(
    center_xy: tuple[float, float],
    scale: float,
    origin: ArrayLike,
    x_axis: ArrayLike,
    y_axis: ArrayLike,
) -> Ellipse:
    o, ex, ey = (np.asarray(v, dtype=float).reshape(3) for v in (origin, x_axis, y_axis))
    center = o + center_xy[0] * ex + center_xy[1] * ey
    a, b = (scale * s for s in PAPER_SEMI_AXES)
    return Ellipse(center=_t3(center), a=a, b=b, u=_t3(ex), w=_t3(ey))


def _t3(v: np.ndarray) -> tuple[float, float, float]:
    return (float(v[0]), float(v[1]), float(v[2]))


def paper_ellipse(
    origin: ArrayLike = (0.0, 0.0, 0.0),
    x_axis: ArrayLike = (1.0, 0.0, 0.0),
    y_axis: ArrayLike = (0.0, 0.0, 1.0),
) -> Ellipse:
    """The ellipse of eq. 20 centred on the shoulder ``origin`` in the plane ``(x_axis, y_axis)``.

    The defaults are ``arm2dof``'s: shoulder at the world origin, plane ``(x, z)``.
    """
    return _ellipse((0.0, 0.0), 1.0, origin, x_axis, y_axis)


def paper_feasible_ellipse(
    origin: ArrayLike = (0.0, 0.0, 0.0),
    x_axis: ArrayLike = (1.0, 0.0, 0.0),
    y_axis: ArrayLike = (0.0, 0.0, 1.0),
) -> Ellipse:
    """The ``paper-feasible`` ellipse: eq. 20 scaled by 1/4, centred 0.70 m along ``x_axis``."""
    return _ellipse(FEASIBLE_CENTER, FEASIBLE_SCALE, origin, x_axis, y_axis)


def paper_timing() -> NativeTiming:
    """Eq. 20's law, ``theta = omega t`` with ``omega = pi / 4`` rad/s, one 8 s period."""
    return NativeTiming(PAPER_OMEGA)
