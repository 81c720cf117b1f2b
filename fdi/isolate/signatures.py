"""Fault signatures: which residual features respond to which fault class, and the fits.

Features of a residual window (see :mod:`fdi.isolate.isolator`), with the
momentum-observer residual ``r`` (N m, the torque the nominal model does not
explain, sign of a torque added to the command), the measured ``q``, ``v``, the
commanded ``tau`` and the Kalman NIS:

- ``inconsistency``: position against velocity. The loop integrates
  ``q_k = q_{k-1} + dt v_k`` (semi-implicit Euler), so
  ``c_k = q_k - q_0 - dt sum_{i=1..k} v_i`` is pure sensor noise, of variance
  ``2 var_q + k dt² var_v`` from the sensor model; a continuous plant (a recording)
  integrates as the trapezoid does, and its ``c_k`` weighs ``v_i`` and ``v_{i-1}``
  by halves (the consistency residual's ``w``), else every change of velocity
  ``dv`` leaves ``dt dv / 2`` in ``c``; a position bias, drift, freeze
  or gain error, or a velocity bias, makes it step or ramp on the faulty joint.
  Non-finite samples (dropout) are a sensor fault outright.
- ``joint pattern``: ``r`` on one joint only (the others within noise).
- ``force fit``: ``r_k ≈ J_p(q_k)^T F`` for one constant world force ``F`` at the
  tool point, fitted by least squares over the window; its relative fit residual.
- ``payload fit``: ``r_k ≈ dm J_p(q_k)^T (g0 - a_k)`` (``g0`` the gravity vector,
  ``a_k = J_p qdd`` the tool's acceleration from differenced velocities): a mass
  ``dm`` at the tool changes ``g(q)`` by ``-dm J_p^T g0`` and ``M(q)`` by
  ``dm J_p^T J_p``.
- ``command correlation``: an actuator fault is a static map of the command, so
  ``r_j ≈ a + c f_k + b F[tau_j]_k`` with ``b`` in ``[-1, 0)`` (loss of effectiveness
  ``b = -k``, stuck ``b = -1``), ``F`` the observer's own first-order filter started
  at the detection and ``f = F[1]`` its step response (``a`` and ``c`` absorb the
  state at the detection). A feedback controller also makes the command follow
  an external torque (``tau ≈ -d`` at low frequency), but through the closed loop,
  with a lag: the fit at zero lag must explain the residual to
  ``fit_tolerance``. ``velocity correlation``: the same with ``F[v_j]``, ``b < 0``
  (added viscous friction).
- ``NIS``: the Kalman filter's normalised innovations, mean over the window
  against ``nv``; reported, not scored (an abrupt torque raises it as much as a
  velocity-sensor jump does, so it does not separate the classes by itself).

Signature matrix (``x`` responds, ``-`` stays within noise, ``~`` transient only)::

    class / type            inconsist.  joint pattern  force fit  payload fit  tau corr.  NIS
    sensor (position)       x (step)    - / small      -          -            -          -
    sensor (velocity)       x (ramp)    ~ (one joint)  -          -            -          ~
    sensor dropout          NaN         -              -          -            -          NaN
    actuator bias           -           x one joint    (x)        -            -          ~
    actuator LoE / stuck    -           x one joint    (x)        -            x          ~
    external step / sine    -           x one joint    (x)        -            -          ~
    external impulse        -           ~ one joint    (x)        -            -          ~
    collision (tip force)   -           x several      x          -            -          ~
    payload                 -           x several      x          x            -          ~
    friction                -           x one joint    (x)        -            v corr.    ~

``(x)``: on ``arm2dof`` (nv = 2, a planar tool force has 2 components) any torque
pair is some ``J_p^T F``, so the force fit is exact for every torque fault; it
separates only by F staying constant while ``J_p(q)`` changes, and on 6-joint
arms by the 3-of-6 rank.

Indistinguishable from these residuals (the plant sees the same torque):

- actuator bias and external step on one joint: ``tau_cmd + b`` either way. The
  isolator gives them equal actuator and external scores and decides by
  :attr:`IsolatorConfig.constant_torque_class` (actuator by default), so every
  constant single-joint external torque counts as a class error.
- a loss of effectiveness under a constant command is a constant torque too
  (the same tie); it separates only when the command varies.
- a collision pushing straight down at the tool and a payload: both give
  ``J_p^T F`` with ``F`` along ``g0``; a fitted force within
  :attr:`IsolatorConfig.payload_angle` of ``g0`` counts as a payload.
- friction at rest, a frozen sensor at rest and a sensor gain at q = 0 give no
  signature at all.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from fdi import _interrupt
from fdi.faults.spec import FaultClass

__all__ = [
    "SIGNATURES",
    "Signature",
    "force_fit",
    "inconsistency",
    "observer_filter",
    "payload_fit",
    "regress",
    "use_compiled_filter",
]

#: The compiled :func:`observer_filter` (:func:`use_compiled_filter`), when loaded.
_KERNEL: list[Callable[[np.ndarray, float, np.ndarray], None]] = []


@dataclass(frozen=True)
class Signature:
    """Which features a fault class shows (the rows of the module's matrix, by class).

    Attributes:
        fault_class: The class.
        inconsistency: Position/velocity inconsistency on the faulty joint.
        single_joint: Momentum residual on one joint only.
        force_pattern: Residual of the form ``J_p^T F`` over several joints.
        gravity_pattern: Residual proportional to ``J_p^T g0``.
        command_correlation: Residual explained by the commanded torque.
    """

    fault_class: FaultClass
    inconsistency: bool
    single_joint: bool
    force_pattern: bool
    gravity_pattern: bool
    command_correlation: bool


#: The signature matrix as data, one row per class (see the module docstring).
SIGNATURES: dict[FaultClass, Signature] = {
    FaultClass.SENSOR: Signature(FaultClass.SENSOR, True, False, False, False, False),
    FaultClass.ACTUATOR: Signature(FaultClass.ACTUATOR, False, True, False, False, True),
    FaultClass.EXTERNAL: Signature(FaultClass.EXTERNAL, False, True, True, False, False),
    FaultClass.MODEL_CHANGE: Signature(FaultClass.MODEL_CHANGE, False, False, True, True, False),
}


def inconsistency(
    q: np.ndarray,
    v: np.ndarray,
    dt: float,
    var_q: np.ndarray,
    var_v: np.ndarray,
    velocity_weight: float = 1.0,
) -> tuple[np.ndarray, np.ndarray]:
    """Position/velocity inconsistency and its standard deviation from the sensor model.

    ``c_k = q_k - q_0 - dt sum_{i=1..k} (w v_i + (1 - w) v_{i-1})``: the position less
    the velocity integrated as the plant integrates it (``w = 1`` semi-implicit Euler,
    exact for the toolkit's plant; ``w = 1/2`` the trapezoid, exact to ``O(dt³)`` per
    step for a continuous plant: the weight of the consistency residual,
    :mod:`fdi.monitor.pipeline`). Each ``v_i`` with ``0 < i < k`` enters with weight 1,
    ``v_0`` with ``1 - w`` and ``v_k`` with ``w``, so
    ``var(c_k) = 2 var_q + dt² var_v ((k - 1) + w² + (1 - w)²)`` for ``k >= 1``.

    Args:
        q: Measured positions, rad, ``(n, nv)`` (finite).
        v: Measured velocities, rad/s, ``(n, nv)`` (finite).
        dt: Control period, s.
        var_q: Position error variance per joint, rad², ``(nv,)``.
        var_v: Velocity error variance per joint, (rad/s)², ``(nv,)``.
        velocity_weight: ``w`` in [0, 1].

    Returns:
        ``c`` and its standard deviation, both ``(n, nv)``, rad.
    """
    w = float(velocity_weight)
    # c_k = q_k - q_0 - dt sum_{i=1..k} (w v_i + (1 - w) v_{i-1})
    step = w * v[1:] + (1.0 - w) * v[:-1]
    integral = np.zeros_like(v)
    integral[1:] = np.cumsum(step, axis=0) * dt
    c = q - q[0] - integral
    k = np.arange(q.shape[0], dtype=np.float64)[:, None]
    # var(c_k) = 2 var_q + dt^2 var_v ((k - 1) + w^2 + (1 - w)^2), k >= 1
    terms = np.where(k >= 1, k - 1.0 + w * w + (1.0 - w) ** 2, 0.0)
    std = np.sqrt(2.0 * var_q + terms * dt * dt * var_v)
    return c, std


def _stacked_fit(columns: np.ndarray, r: np.ndarray, kdt: float | None) -> tuple[np.ndarray, float]:
    """Fit ``r ≈ sum_i c_i X_i`` for regressors ``X_i`` ``(m, n, nv)``; optionally filtered.

    With ``kdt``, each regressor goes through the observer's filter from the first
    sample and one column per joint, ``(1 - f_k) e_j`` (``f`` the filter's step
    response), absorbs the residual's state at that sample.
    """
    m, n, nv = columns.shape
    if kdt is not None:
        columns = observer_filter(columns.transpose(1, 0, 2), kdt).transpose(1, 0, 2)
        decay = 1.0 - observer_filter(np.ones(n), kdt)
        extra = np.zeros((nv, n, nv))
        extra[np.arange(nv), :, np.arange(nv)] = decay
        columns = np.concatenate([columns, extra])
    x = columns.reshape(columns.shape[0], n * nv).T
    coef = np.linalg.lstsq(x, r.reshape(n * nv), rcond=1e-10)[0]
    res = r.reshape(n * nv) - x @ coef
    return coef[:m], _relative(res, r)


def force_fit(
    jac_p: np.ndarray, r: np.ndarray, kdt: float | None = None
) -> tuple[np.ndarray, float]:
    """Least-squares world force ``F`` with ``r_k ≈ J_p,k^T F`` over a window.

    Minimises ``sum_k |r_k - J_k^T F|²``, i.e. ``(sum_k J_k J_k^T) F = sum_k J_k r_k``,
    by ``lstsq`` (minimum norm: a planar arm leaves the out-of-plane part 0).

    Args:
        jac_p: Point Jacobians ``(n, 3, nv)`` (linear rows, world-aligned).
        r: Residuals ``(n, nv)``, N m.
        kdt: The momentum observer's ``K dt``: fit ``r`` to the filtered ``J_k^T F``
            plus the decay of the residual's state at the first sample (a window
            starting while the residual still rises). ``None``: the plain fit.

    Returns:
        ``F`` (3,), N, and the relative fit residual ``|r - J^T F| / |r|`` (1 for r = 0).
    """
    # columns X_i,k = J_k^T e_i
    return _stacked_fit(jac_p.transpose(1, 0, 2), r, kdt)


def payload_fit(
    jac_p: np.ndarray,
    g0: np.ndarray,
    r: np.ndarray,
    kdt: float | None = None,
    tool_accel: np.ndarray | None = None,
) -> tuple[float, float]:
    """Least-squares tool mass ``dm`` with ``r_k ≈ dm phi_k``, ``phi_k = J_p,k^T (g0 - a_k)``.

    A point mass ``dm`` at the tool adds ``dm J_p^T J_p`` to ``M(q)`` and ``-dm J_p^T g0``
    to ``g(q)``, so the residual (nominal minus true) is ``dm J_p^T (g0 - a)`` with ``a``
    the tool's acceleration (``J_p qdd``, the ``Jdot v`` part left out). The plain fit
    is ``dm = sum_k phi_k . r_k / sum_k |phi_k|²``.

    Args:
        jac_p: Point Jacobians of the tool ``(n, 3, nv)``.
        g0: Gravity vector, m/s², (3,) (``(0, 0, -9.81)``).
        r: Residuals ``(n, nv)``, N m.
        kdt: As for :func:`force_fit`.
        tool_accel: Tool accelerations ``a_k`` ``(n, 3)``, m/s² (default 0: a static arm).

    Returns:
        ``dm`` (kg) and the relative fit residual.
    """
    acc = g0[None, :] if tool_accel is None else g0[None, :] - tool_accel
    phi = np.einsum("kij,ki->kj", jac_p, np.broadcast_to(acc, (r.shape[0], 3)))  # J^T (g0 - a)
    coef, rho = _stacked_fit(phi[None], r, kdt)
    return float(coef[0]), rho


def observer_filter(x: np.ndarray, kdt: float) -> np.ndarray:
    """A series filtered like the momentum residual, from 0 (first axis is time).

    ``y_0 = 0``, ``y_k = y_{k-1} + K dt (x_{k-1} - y_{k-1})``. Once
    :func:`use_compiled_filter` has run (a compiled diagnosis runs it), by the
    compiled loop of :mod:`fdi.isolate._filter_kernel`, bit for bit this one's.

    Args:
        x: Series ``(n,)`` or ``(n, m)``.
        kdt: The observer's ``K dt`` in (0, 1].
    """
    x = np.asarray(x, dtype=np.float64)
    if _KERNEL and x.ndim >= 1 and x.size > 0:
        flat = np.ascontiguousarray(x.reshape(x.shape[0], -1))
        out = np.empty_like(flat)
        _KERNEL[0](flat, float(kdt), out)
        return out.reshape(x.shape)
    y = np.empty_like(x)
    # The filter b = (0, K dt), a = (1, K dt - 1) in the transposed direct form, with
    # scipy.signal.lfilter's arithmetic (to the bit) and without its import (about 1 s):
    # y_k = z + 0 x_k, z <- K dt x_k - (K dt - 1) y_k
    a1 = kdt - 1.0
    z = np.zeros(x.shape[1:])
    for k in range(x.shape[0]):
        y[k] = z + 0.0 * x[k]
        z = kdt * x[k] - a1 * y[k]
    return y


def use_compiled_filter(on: bool = True) -> None:
    """Run :func:`observer_filter` by its compiled loop (``on``) or by numpy.

    The kernel module (and numba) is imported on the first call with ``on``; the two
    give the same output bit for bit, so the switch holds for the whole process.
    """
    if not on:
        _KERNEL.clear()
    elif not _KERNEL:
        # compiled at import: Ctrl-C waits for its end
        _KERNEL.append(_interrupt.import_module("fdi.isolate._filter_kernel").filter_columns)


def regress(columns: list[np.ndarray], y: np.ndarray) -> tuple[np.ndarray, float]:
    """Least squares ``y ≈ X c`` on columns ``(n,)``; return ``c`` and ``|y - X c| / |y|``."""
    x = np.stack(columns, axis=1)
    coef = np.linalg.lstsq(x, y, rcond=1e-12)[0]
    return coef, _relative(y - x @ coef, y)


def _relative(res: np.ndarray, r: np.ndarray) -> float:
    norm = float(np.linalg.norm(r))
    return float(np.linalg.norm(res)) / norm if norm > 0.0 else 1.0
