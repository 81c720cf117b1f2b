"""The analytic planar 2R: forward kinematics, inverse kinematics, Jacobian and joint rates.

The planar 2R (the seed's arm) works in its own plane coordinates ``(x, y)``:
the origin on the shoulder axis, ``x`` along the upper arm at ``q = 0`` and ``y``
a quarter turn further about the joint axis. For ``arm2dof`` these are the world
``(x, z)``. Forward kinematics::

    x = l1 cos q1 + l2 cos(q1 + q2)
    y = l1 sin q1 + l2 sin(q1 + q2)

Inverse kinematics (the seed's Sec. 3.2, corrected), with ``r^2 = x^2 + y^2``::

    cos a3 = (l1^2 + l2^2 - r^2) / (2 l1 l2)      # interior angle at the elbow
    cos a1 = (l1^2 + r^2 - l2^2) / (2 r l1)       # angle at the shoulder
    a2     = atan2(y, x)                          # direction of the target
    q1 = a2 - a1,  q2 = pi - a3                   # Elbow.DOWN  (q2 >= 0)
    q1 = a2 + a1,  q2 = -(pi - a3)                # Elbow.UP    (q2 <= 0)

each angle as atan2(sin, cos), the sines from the triangle's area (Heron), which
stays exact at the annulus bounds (straight or folded arm).

:class:`Planar2R` places these plane formulas in the world, reading the geometry
from a :class:`fdi.robot.Robot` whose model is a planar 2R.
"""

from __future__ import annotations

import enum
import math
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

import numpy as np
import pinocchio as pin
from numpy.typing import ArrayLike

from fdi.errors import RobotLoadError, UnreachableTarget
from fdi.kinematics._common import FloatArray, fmt3, where

if TYPE_CHECKING:
    from fdi.robot import Robot

__all__ = [
    "Elbow",
    "Planar2R",
    "fk_2r",
    "ik_2r",
    "jacobian_2r",
    "joint_rates_2r",
]

#: Slack on the annulus bounds, m, so targets exactly on the boundary are accepted.
_REACH_TOL = 1e-9


class Elbow(enum.Enum):
    """Branch of the planar 2R inverse kinematics.

    The sign is that of the elbow angle ``q2`` (the angle from the upper arm to
    the forearm about the joint axis). For ``arm2dof`` (positive angles turn from
    world +x toward +z) and a target in front of the base (+x), ``DOWN`` puts
    the elbow below the base-to-target line and ``UP`` above it.
    """

    #: ``q2 <= 0``: ``q1 = a2 + a1``, ``q2 = -(pi - a3)``.
    UP = "up"
    #: ``q2 >= 0``: ``q1 = a2 - a1``, ``q2 = pi - a3``.
    DOWN = "down"


def fk_2r(q: ArrayLike, l1: float, l2: float) -> FloatArray:
    """Forward kinematics of the planar 2R in its plane coordinates.

    Args:
        q: Joint angles ``(..., 2)``, rad.
        l1: Upper-arm length, m.
        l2: Forearm length, m.

    Returns:
        Tip positions ``(..., 2)``, m: ``x = l1 c1 + l2 c12``, ``y = l1 s1 + l2 s12``.
    """
    q = np.asarray(q, dtype=float)
    q1, q12 = q[..., 0], q[..., 0] + q[..., 1]
    return np.stack([l1 * np.cos(q1) + l2 * np.cos(q12), l1 * np.sin(q1) + l2 * np.sin(q12)], -1)


def jacobian_2r(q: ArrayLike, l1: float, l2: float) -> FloatArray:
    """Jacobian ``d(x, y)/d(q1, q2)`` of the planar 2R, shape ``(..., 2, 2)``.

    ``J = [[-l1 s1 - l2 s12, -l2 s12], [l1 c1 + l2 c12, l2 c12]]``, ``det J = l1 l2 sin q2``.
    """
    q = np.asarray(q, dtype=float)
    q1, q12 = q[..., 0], q[..., 0] + q[..., 1]
    s1, c1, s12, c12 = np.sin(q1), np.cos(q1), np.sin(q12), np.cos(q12)
    row0 = np.stack([-l1 * s1 - l2 * s12, -l2 * s12], -1)
    row1 = np.stack([l1 * c1 + l2 * c12, l2 * c12], -1)
    return np.stack([row0, row1], -2)


def ik_2r(
    xy: ArrayLike,
    l1: float,
    l2: float,
    elbow: Elbow = Elbow.UP,
    *,
    times: ArrayLike | None = None,
) -> FloatArray:
    """Analytic inverse kinematics of the planar 2R, vectorised.

    Args:
        xy: Targets ``(..., 2)`` in the arm's plane coordinates, m.
        l1: Upper-arm length, m.
        l2: Forearm length, m.
        elbow: Branch (see :class:`Elbow`).
        times: Optional times of the targets, shape ``xy.shape[:-1]``, s, quoted
            in the error message.

    Returns:
        Joint angles ``(..., 2)``, rad, with ``q1`` in ``(-pi, pi]`` up to the
        ``a1`` term and ``q2`` in ``[-pi, pi]``.

    Raises:
        UnreachableTarget: A target lies outside the annulus ``|l1 - l2| <= r <= l1 + l2``;
            the message names the first such point, its index and time.
    """
    elbow = Elbow(elbow)
    xy = np.asarray(xy, dtype=float)
    if xy.shape[-1:] != (2,):
        raise ValueError(f"ik_2r: targets must have shape (..., 2), got {xy.shape}")
    x, y = xy[..., 0], xy[..., 1]
    r2 = x * x + y * y
    r = np.sqrt(r2)
    r_lo, r_hi = abs(l1 - l2), l1 + l2
    bad = (r < r_lo - _REACH_TOL) | (r > r_hi + _REACH_TOL) | ~np.isfinite(r)
    if np.any(bad):
        flat = int(np.flatnonzero(bad)[0])
        index = tuple(int(i) for i in np.unravel_index(flat, r.shape))
        t = None if times is None else np.broadcast_to(np.asarray(times, float), r.shape)
        p = xy[index]
        raise UnreachableTarget(
            f"target (x, y) = ({p[0]:.6g}, {p[1]:.6g}) m{where(index, t)} is at r = "
            f"{float(r[index]):.6g} m from the shoulder, outside the reachable annulus "
            f"[|l1 - l2|, l1 + l2] = [{r_lo:.6g}, {r_hi:.6g}] m of the planar 2R "
            f"(l1 = {l1:.6g} m, l2 = {l2:.6g} m); {int(bad.sum())} of {bad.size} targets "
            "are unreachable"
        )
    # atan2(sin, cos) with cos a3 = (l1^2 + l2^2 - r^2) / (2 l1 l2),
    # cos a1 = (l1^2 + r^2 - l2^2) / (2 r l1) and both sines from the triangle's area
    # (Heron): h = 4 area = sqrt((l1+l2+r)(l2-l1+r)(l1-l2+r)(l1+l2-r)),
    # sin a3 = h / (2 l1 l2), sin a1 = h / (2 r l1); exact near the annulus bounds
    h = np.sqrt(
        np.clip(l1 + l2 + r, 0.0, None)
        * np.clip(l2 - l1 + r, 0.0, None)
        * np.clip(l1 - l2 + r, 0.0, None)
        * np.clip(l1 + l2 - r, 0.0, None)
    )
    a3 = np.arctan2(h, l1 * l1 + l2 * l2 - r2)
    a1 = np.arctan2(h, l1 * l1 + r2 - l2 * l2)
    a2 = np.arctan2(y, x)
    sign = 1.0 if elbow is Elbow.DOWN else -1.0
    # q1 = a2 - a1, q2 = pi - a3 (DOWN); mirrored signs for UP
    return np.stack([a2 - sign * a1, sign * (np.pi - a3)], -1)


def joint_rates_2r(
    q: ArrayLike, xyd: ArrayLike, xydd: ArrayLike, l1: float, l2: float
) -> tuple[FloatArray, FloatArray]:
    """Joint velocities and accelerations of the planar 2R from the tip's, analytically.

    ``qd = J^-1 xd`` and ``qdd = J^-1 (xdd - Jdot qd)``, with
    ``Jdot qd = -(l1 c1 qd1^2 + l2 c12 (qd1 + qd2)^2, l1 s1 qd1^2 + l2 s12 (qd1 + qd2)^2)``.

    Args:
        q: Joint angles ``(..., 2)``, rad.
        xyd: Tip velocity ``(..., 2)`` in plane coordinates, m/s.
        xydd: Tip acceleration ``(..., 2)``, m/s^2.
        l1: Upper-arm length, m.
        l2: Forearm length, m.

    Returns:
        ``(qd, qdd)``, each ``(..., 2)``, rad/s and rad/s^2.

    Raises:
        UnreachableTarget: At an elbow singularity (``sin q2 = 0``, the arm straight or
            folded), where ``J`` has no inverse.
    """
    q = np.asarray(q, dtype=float)
    xyd = np.asarray(xyd, dtype=float)
    xydd = np.asarray(xydd, dtype=float)
    q1, q12 = q[..., 0], q[..., 0] + q[..., 1]
    s1, c1, s12, c12 = np.sin(q1), np.cos(q1), np.sin(q12), np.cos(q12)
    det = l1 * l2 * np.sin(q[..., 1])
    singular = np.abs(det) < 1e-9 * l1 * l2
    if np.any(singular):
        flat = int(np.flatnonzero(singular)[0])
        index = tuple(int(i) for i in np.unravel_index(flat, det.shape))
        raise UnreachableTarget(
            f"joint rates undefined{where(index, None)}: q2 = {float(q[index][1]):.6g} rad is an "
            "elbow singularity (arm straight or folded, sin q2 = 0); keep the path strictly "
            f"inside the annulus [{abs(l1 - l2):.6g}, {l1 + l2:.6g}] m"
        )
    a, b = -l1 * s1 - l2 * s12, -l2 * s12
    c, d = l1 * c1 + l2 * c12, l2 * c12

    def solve(rhs: FloatArray) -> FloatArray:
        # J^-1 = [[d, -b], [-c, a]] / det
        return np.stack(
            [(d * rhs[..., 0] - b * rhs[..., 1]) / det, (-c * rhs[..., 0] + a * rhs[..., 1]) / det],
            -1,
        )

    qd = solve(xyd)
    w1, w12 = qd[..., 0], qd[..., 0] + qd[..., 1]
    jdot_qd = np.stack(
        [
            -l1 * c1 * w1**2 - l2 * c12 * w12**2,
            -l1 * s1 * w1**2 - l2 * s12 * w12**2,
        ],
        -1,
    )
    return qd, solve(xydd - jdot_qd)


@dataclass(frozen=True)
class Planar2R:
    """A planar two-revolute arm placed in the world.

    World tip position ``p = origin + x_axis X + y_axis Y`` where ``(X, Y)`` is
    :func:`fk_2r` of the geometric angles ``(q1, sign2 q2 + elbow_offset)``.

    Attributes:
        l1: Upper-arm length (shoulder axis to elbow axis, in the plane), m.
        l2: Forearm length (elbow axis to the end-effector frame, in the plane), m.
        origin: World point of the shoulder axis in the tip's plane, m.
        x_axis: World unit vector along the upper arm at ``q = 0``.
        y_axis: World unit vector ``axis x x_axis``, toward which positive ``q1`` turns.
        elbow_offset: Angle of the forearm from the upper arm at ``q = 0``, rad (0 for
            an arm that is straight at ``q = 0``).
        sign2: +1 if the elbow axis points like the shoulder axis, -1 if opposite.
    """

    l1: float
    l2: float
    origin: tuple[float, float, float] = (0.0, 0.0, 0.0)
    x_axis: tuple[float, float, float] = (1.0, 0.0, 0.0)
    y_axis: tuple[float, float, float] = (0.0, 0.0, 1.0)
    elbow_offset: float = 0.0
    sign2: float = 1.0

    @classmethod
    def from_robot(cls, robot: Robot) -> Planar2R:
        """Read the planar 2R geometry from a robot's model at ``q = 0``.

        Raises:
            RobotLoadError: The robot is not a planar 2R (two revolute joints with
                parallel axes carrying the end-effector frame).
        """
        found = cls._detect(robot)
        if isinstance(found, str):
            raise RobotLoadError(f"robot {robot.name!r} is not a planar 2R: {found}")
        return found

    @classmethod
    def of(cls, robot: Robot) -> Planar2R | None:
        """The robot's planar 2R geometry, or ``None`` when it is not a planar 2R."""
        found = cls._detect(robot)
        return None if isinstance(found, str) else found

    @classmethod
    def _detect(cls, robot: Robot) -> Planar2R | str:
        model = robot.model
        if model.nq != 2 or model.nv != 2 or model.njoints != 3:
            return f"it has nq = {model.nq}, nv = {model.nv} (needs two 1-DOF joints)"
        for j in (1, 2):
            short = model.joints[j].shortname()
            if not short.startswith("JointModelR") or short.startswith("JointModelRUB"):
                return f"joint {model.names[j]!r} is {short}, not revolute"
        if model.parents[2] != 1:
            return "the second joint is not carried by the first"
        frame = model.frames[robot.ee_frame_id]
        if frame.parentJoint != 2:
            return f"end-effector frame {robot.ee_frame!r} is not carried by the second joint"
        data = model.createData()
        q0 = pin.neutral(model)
        pin.computeJointJacobians(model, data, q0)
        pin.updateFramePlacements(model, data)
        axes = pin.getJointJacobian(model, data, 2, pin.LOCAL_WORLD_ALIGNED)[3:, :]
        k = axes[:, 0] / np.linalg.norm(axes[:, 0])
        k2 = axes[:, 1] / np.linalg.norm(axes[:, 1])
        if abs(abs(float(k @ k2)) - 1.0) > 1e-9:
            return f"joint axes {k.round(6)} and {k2.round(6)} are not parallel"
        o1 = np.array(data.oMi[1].translation)
        o2 = np.array(data.oMi[2].translation)
        tip = np.array(data.oMf[robot.ee_frame_id].translation)
        v1 = o2 - o1 - ((o2 - o1) @ k) * k
        v2 = tip - o2 - ((tip - o2) @ k) * k
        l1, l2 = float(np.linalg.norm(v1)), float(np.linalg.norm(v2))
        if l1 < 1e-9 or l2 < 1e-9:
            return f"link lengths l1 = {l1:.3g} m, l2 = {l2:.3g} m must be positive"
        ex = v1 / l1
        ey = np.cross(k, ex)
        origin = o1 + ((tip - o1) @ k) * k
        return cls(
            l1=l1,
            l2=l2,
            origin=_tuple3(origin),
            x_axis=_tuple3(ex),
            y_axis=_tuple3(ey),
            elbow_offset=math.atan2(float(v2 @ ey), float(v2 @ ex)),
            sign2=float(np.sign(k @ k2)),
        )

    @property
    def normal(self) -> FloatArray:
        """World unit normal of the arm's plane (the shoulder axis)."""
        return np.cross(self.x_axis, self.y_axis)

    def to_plane(self, p: ArrayLike) -> tuple[FloatArray, FloatArray]:
        """World points ``(..., 3)`` to plane coordinates ``(..., 2)`` and out-of-plane distance."""
        d = np.asarray(p, dtype=float) - np.asarray(self.origin)
        xy = np.stack([d @ np.asarray(self.x_axis), d @ np.asarray(self.y_axis)], -1)
        return xy, d @ self.normal

    def to_world(self, xy: ArrayLike, *, point: bool = True) -> FloatArray:
        """Plane coordinates ``(..., 2)`` to world ``(..., 3)`` (a point, or a vector if not)."""
        xy = np.asarray(xy, dtype=float)
        out = xy[..., :1] * np.asarray(self.x_axis) + xy[..., 1:] * np.asarray(self.y_axis)
        return out + np.asarray(self.origin) if point else out

    def to_geometric(self, q: ArrayLike) -> FloatArray:
        """Model joint angles to geometric ``(q1, sign2 q2 + elbow_offset)``."""
        q = np.asarray(q, dtype=float)
        return np.stack([q[..., 0], self.sign2 * q[..., 1] + self.elbow_offset], -1)

    def from_geometric(self, g: ArrayLike) -> FloatArray:
        """Geometric angles back to model joint angles."""
        g = np.asarray(g, dtype=float)
        return np.stack([g[..., 0], self.sign2 * (g[..., 1] - self.elbow_offset)], -1)

    def fk(self, q: ArrayLike) -> FloatArray:
        """World tip positions ``(..., 3)`` for joint angles ``(..., 2)``."""
        return self.to_world(fk_2r(self.to_geometric(q), self.l1, self.l2))

    def ik(
        self,
        p: ArrayLike,
        elbow: Elbow = Elbow.UP,
        *,
        times: ArrayLike | None = None,
        plane_tol: float = 1e-6,
    ) -> FloatArray:
        """Model joint angles ``(..., 2)`` reaching world points ``(..., 3)``.

        The branch is that of the geometric elbow angle (see :class:`Elbow`).

        Raises:
            UnreachableTarget: A point lies off the arm's plane by more than
                ``plane_tol`` (m) or outside the reachable annulus.
        """
        xy, off = self.to_plane(p)
        bad = np.abs(off) > plane_tol
        if np.any(bad):
            flat = int(np.flatnonzero(bad)[0])
            index = tuple(int(i) for i in np.unravel_index(flat, off.shape))
            t = None if times is None else np.broadcast_to(np.asarray(times, float), off.shape)
            pt = np.asarray(p, dtype=float)[index]
            raise UnreachableTarget(
                f"target {fmt3(pt)} m{where(index, t)} is {float(off[index]):.6g} m off the "
                f"plane of the planar 2R (through {fmt3(self.origin)} with normal "
                f"{fmt3(self.normal)}); the arm reaches only points in that plane "
                f"(tolerance {plane_tol:g} m)"
            )
        return self.from_geometric(ik_2r(xy, self.l1, self.l2, elbow, times=times))

    def rates(self, q: ArrayLike, pd: ArrayLike, pdd: ArrayLike) -> tuple[FloatArray, FloatArray]:
        """Joint velocities and accelerations for world tip velocity and acceleration.

        ``qd = J^-1 xd``, ``qdd = J^-1 (xdd - Jdot qd)`` (see :func:`joint_rates_2r`),
        with the world vectors projected on the plane.
        """
        ex, ey = np.asarray(self.x_axis), np.asarray(self.y_axis)
        pd, pdd = np.asarray(pd, dtype=float), np.asarray(pdd, dtype=float)
        xyd = np.stack([pd @ ex, pd @ ey], -1)
        xydd = np.stack([pdd @ ex, pdd @ ey], -1)
        gd, gdd = joint_rates_2r(self.to_geometric(q), xyd, xydd, self.l1, self.l2)
        # the elbow offset is constant, so rates map by the sign alone
        return (
            np.stack([gd[..., 0], self.sign2 * gd[..., 1]], -1),
            np.stack([gdd[..., 0], self.sign2 * gdd[..., 1]], -1),
        )


def _tuple3(v: Any) -> tuple[float, float, float]:
    return (float(v[0]), float(v[1]), float(v[2]))
