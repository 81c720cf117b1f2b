"""Joint-space references planned from a timed Cartesian path.

The end-effector reference is sampled on ``t_k = k dt`` (1 ms by default) and
each sample is solved by inverse kinematics:

- a planar 2R (detected from the model, :meth:`fdi.kinematics.Planar2R.of`) uses the
  analytic IK on the chosen elbow branch; angles are unwrapped in time (the seed's
  ellipse encloses the base, so the shoulder turns through 360 deg), and
  ``qd = J^-1 xd``, ``qdd = J^-1 (xdd - Jdot qd)`` exactly;
- any other arm uses damped-least-squares IK warm-started from the previous
  sample, and ``qd``, ``qdd`` by fourth-order finite differences of ``q``
  (central inside, one-sided at the ends and at the edges of an offset window).

A :class:`CartesianOffset` adds a vector to the Cartesian reference over a time
window (the seed's reference disturbance, a step on x at 150 ms) before the IK.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import TYPE_CHECKING

import numpy as np
from numpy.typing import ArrayLike, NDArray

from fdi.errors import ConfigError, UnreachableTarget
from fdi.kinematics import Elbow, Planar2R, ik_dls
from fdi.trajectory.paths import Path
from fdi.trajectory.profiles import sample_times
from fdi.trajectory.timing import Timing

if TYPE_CHECKING:
    from fdi.robot import Robot

__all__ = [
    "CartesianOffset",
    "JointReference",
    "finite_difference",
    "plan_joint_reference",
    "reference_from_cartesian",
]

FloatArray = NDArray[np.float64]


@dataclass(frozen=True)
class CartesianOffset:
    """A constant vector added to the Cartesian reference for ``t_start <= t < t_end``.

    Attributes:
        t_start: Onset, s.
        t_end: End (exclusive), s; ``inf`` keeps it to the end.
        vector: World offset, m, e.g. ``(0.01, 0, 0)`` for a positive step on x.
    """

    t_start: float
    t_end: float = math.inf
    vector: tuple[float, float, float] = (0.0, 0.0, 0.0)

    def __post_init__(self) -> None:
        v = np.asarray(self.vector, dtype=float)
        if v.shape != (3,) or not np.all(np.isfinite(v)):
            raise ConfigError(f"offset vector must be a finite 3-vector in m, got {self.vector!r}")
        if not (math.isfinite(self.t_start) and self.t_end > self.t_start):
            raise ConfigError(
                f"offset window [{self.t_start}, {self.t_end}) s must be non-empty", key="t_end"
            )
        object.__setattr__(self, "vector", (float(v[0]), float(v[1]), float(v[2])))

    def at(self, t: ArrayLike) -> FloatArray:
        """The offset at times ``t`` ``(n,)``: shape ``(n, 3)``, m."""
        t = np.asarray(t, dtype=float)
        on = (t >= self.t_start) & (t < self.t_end)
        return on[..., None] * np.asarray(self.vector)


def _frozen(a: ArrayLike) -> FloatArray:
    out = np.array(a, dtype=float)
    out.flags.writeable = False
    return out


@dataclass(frozen=True, eq=False)
class JointReference:
    """A planned joint reference and the Cartesian reference it tracks (read-only arrays).

    Attributes:
        t: Times ``(n,)``, s.
        q: Joint positions ``(n, nv)``, rad (continuous in time, possibly beyond +-pi).
        qd: Joint velocities ``(n, nv)``, rad/s.
        qdd: Joint accelerations ``(n, nv)``, rad/s^2.
        x: End-effector reference ``(n, 3)``, world, m, including any offset.
        xd: Its velocity ``(n, 3)``, m/s.
        xdd: Its acceleration ``(n, 3)``, m/s^2.
        x_offset: The offset included in ``x`` ``(n, 3)``, m (zeros without one).
        branch: Elbow branch of a planar 2R, ``None`` for numeric IK.
        notes: How the reference was computed (IK method, derivatives, offset).
    """

    t: FloatArray
    q: FloatArray
    qd: FloatArray
    qdd: FloatArray
    x: FloatArray
    xd: FloatArray
    xdd: FloatArray
    x_offset: FloatArray
    branch: Elbow | None = None
    notes: tuple[str, ...] = field(default_factory=tuple)

    def __post_init__(self) -> None:
        for name in ("t", "q", "qd", "qdd", "x", "xd", "xdd", "x_offset"):
            object.__setattr__(self, name, _frozen(getattr(self, name)))
        n = self.t.shape[0]
        for name in ("q", "qd", "qdd", "x", "xd", "xdd", "x_offset"):
            arr = getattr(self, name)
            if arr.ndim != 2 or arr.shape[0] != n:
                raise ValueError(f"JointReference.{name}: shape {arr.shape}, expected ({n}, ...)")

    @property
    def n(self) -> int:
        """Number of samples."""
        return int(self.t.shape[0])

    @property
    def x_nominal(self) -> FloatArray:
        """The Cartesian reference without the offset, ``x - x_offset``, m."""
        return self.x - self.x_offset


def finite_difference(f: ArrayLike, h: float) -> tuple[FloatArray, FloatArray]:
    """First and second time derivatives of uniformly sampled ``f`` ``(n, ...)``, 4th order.

    Inside: ``f' = (f[-2] - 8 f[-1] + 8 f[1] - f[2]) / (12 h)`` and
    ``f'' = (-f[-2] + 16 f[-1] - 30 f[0] + 16 f[1] - f[2]) / (12 h^2)``; the two first and
    last samples use one-sided fourth-order stencils. Fewer than 6 samples fall back to
    second order (:func:`numpy.gradient`), a single sample to zeros.
    """
    f = np.asarray(f, dtype=float)
    n = f.shape[0]
    if n < 2:
        return np.zeros_like(f), np.zeros_like(f)
    if n < 6:
        d1 = np.gradient(f, h, axis=0)
        return d1, np.gradient(d1, h, axis=0)
    d1, d2 = np.empty_like(f), np.empty_like(f)
    d1[2:-2] = (f[:-4] - 8 * f[1:-3] + 8 * f[3:-1] - f[4:]) / (12 * h)
    d2[2:-2] = (-f[:-4] + 16 * f[1:-3] - 30 * f[2:-2] + 16 * f[3:-1] - f[4:]) / (12 * h * h)
    c1 = {0: (-25, 48, -36, 16, -3, 0), 1: (-3, -10, 18, -6, 1, 0)}
    c2 = {0: (45, -154, 214, -156, 61, -10), 1: (10, -15, -4, 14, -6, 1)}
    head, tail = f[:6], f[-6:][::-1]
    for i in (0, 1):
        d1[i] = np.tensordot(c1[i], head, axes=1) / (12 * h)
        d1[-1 - i] = -np.tensordot(c1[i], tail, axes=1) / (12 * h)
        d2[i] = np.tensordot(c2[i], head, axes=1) / (12 * h * h)
        d2[-1 - i] = np.tensordot(c2[i], tail, axes=1) / (12 * h * h)
    return d1, d2


def reference_from_cartesian(
    robot: Robot,
    t: ArrayLike,
    x: ArrayLike,
    xd: ArrayLike,
    xdd: ArrayLike,
    *,
    elbow: Elbow = Elbow.UP,
    offset: CartesianOffset | None = None,
    q0: ArrayLike | None = None,
    ik_tol: float = 1e-12,
) -> JointReference:
    """Solve a sampled Cartesian reference into joints (see the module docstring).

    Args:
        robot: The arm.
        t: Times ``(n,)``, s (uniform spacing for a non-2R arm).
        x: End-effector positions ``(n, 3)``, world, m (without the offset).
        xd: Velocities ``(n, 3)``, m/s.
        xdd: Accelerations ``(n, 3)``, m/s^2.
        elbow: Branch for a planar 2R (ignored otherwise).
        offset: Optional offset added to ``x`` over a window.
        q0: Initial guess: warm start of the numeric IK (default: mid-range of the
            limits, 0 where unbounded); for the 2R, the first sample is shifted by whole
            turns to lie nearest ``q0``.
        ik_tol: Residual tolerance of the numeric IK, m.

    Raises:
        UnreachableTarget: A sample cannot be reached (the message names it).
    """
    elbow = Elbow(elbow)
    t = np.asarray(t, dtype=float).reshape(-1)
    x, xd, xdd = (np.asarray(a, dtype=float).reshape(-1, 3) for a in (x, xd, xdd))
    x_off = offset.at(t) if offset is not None else np.zeros_like(x)
    xr = x + x_off
    planar = Planar2R.of(robot)
    notes: list[str] = []
    if planar is not None:
        q = np.unwrap(planar.ik(xr, elbow, times=t), axis=0)
        if q0 is not None:
            turns = np.round((np.asarray(q0, dtype=float) - q[0]) / (2 * np.pi))
            q = q + 2 * np.pi * turns
        qd, qdd = planar.rates(q, xd, xdd)
        branch: Elbow | None = elbow
        notes.append(
            f"planar 2R analytic IK (l1 = {planar.l1:.6g} m, l2 = {planar.l2:.6g} m), elbow "
            f"{elbow.value}, unwrapped; qd = J^-1 xd, qdd = J^-1 (xdd - Jdot qd)"
        )
    else:
        q = _numeric_ik(robot, t, xr, q0, ik_tol)
        qd, qdd = np.empty_like(q), np.empty_like(q)
        h = _uniform_step(t)
        # differentiate each stretch between offset edges on its own
        edges = np.flatnonzero(np.any(np.diff(x_off, axis=0) != 0.0, axis=1)) + 1
        for lo, hi in zip(np.r_[0, edges], np.r_[edges, len(t)], strict=True):
            qd[lo:hi], qdd[lo:hi] = finite_difference(q[lo:hi], h)
        branch = None
        notes.append(
            f"damped-least-squares IK (tol {ik_tol:g} m), warm-started; qd, qdd by "
            "4th-order finite differences of q"
        )
    if offset is not None:
        notes.append(
            f"Cartesian offset {offset.vector} m for {offset.t_start:g} <= t < {offset.t_end:g} s"
        )
    return JointReference(t, q, qd, qdd, xr, xd, xdd, x_off, branch, tuple(notes))


def _uniform_step(t: FloatArray) -> float:
    if len(t) < 2:
        return 1.0
    steps = np.diff(t)
    h = float(steps.mean())
    if np.max(np.abs(steps - h)) > 1e-9 * max(h, 1e-12) + 1e-12:
        raise ConfigError("numeric-IK references need uniformly spaced times", key="times")
    return h


def _numeric_ik(
    robot: Robot, t: FloatArray, x: FloatArray, q0: ArrayLike | None, tol: float
) -> FloatArray:
    if q0 is None:
        lo, hi = np.asarray(robot.q_min, float), np.asarray(robot.q_max, float)
        bounded = np.isfinite(lo) & np.isfinite(hi)
        q_prev = np.where(
            bounded, 0.5 * (np.where(bounded, lo, 0.0) + np.where(bounded, hi, 0.0)), 0.0
        )
    else:
        q_prev = np.asarray(q0, dtype=float)
    q = np.empty((len(t), robot.nv))
    for k in range(len(t)):
        try:
            q_prev = ik_dls(robot, x[k], q_prev, tol=tol, max_iter=100 if k else 500)
        except UnreachableTarget as e:
            raise UnreachableTarget(f"sample {k} (t = {t[k]:.6g} s): {e}") from e
        q[k] = q_prev
    return q


def plan_joint_reference(
    robot: Robot,
    path: Path,
    timing: Timing,
    duration: float | None = None,
    dt: float = 1e-3,
    *,
    elbow: Elbow = Elbow.UP,
    offset: CartesianOffset | None = None,
    times: ArrayLike | None = None,
    q0: ArrayLike | None = None,
) -> JointReference:
    """Plan the joint reference that makes the end effector follow ``path`` with ``timing``.

    Args:
        robot: The arm.
        path: The Cartesian path, world frame.
        timing: How the path is traversed (:class:`ProfileTiming` or :class:`NativeTiming`).
        duration: Planned time, s; default ``timing.duration(path)`` (one period for
            native timing, the profile's duration otherwise; a profile holds its end).
        dt: Sample period, s (the grid is ``k dt``, ``k = 0..ceil(duration / dt)``).
        elbow: Elbow branch for a planar 2R.
        offset: Optional Cartesian offset window (reference disturbance).
        times: Explicit sample times ``(n,)``, s, overriding ``duration`` and ``dt``.
        q0: See :func:`reference_from_cartesian`.

    Returns:
        The :class:`JointReference`.

    Raises:
        UnreachableTarget: A sample is out of reach (the message names its time).
        ConfigError: The timing does not fit the path.
    """
    if times is None:
        t = sample_times(timing.duration(path) if duration is None else duration, dt)
    else:
        t = np.asarray(times, dtype=float).reshape(-1)
    c = timing.sample(path, t)
    return reference_from_cartesian(robot, c.t, c.p, c.pd, c.pdd, elbow=elbow, offset=offset, q0=q0)
