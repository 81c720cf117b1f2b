"""Fault signatures: which residual features respond to which fault class, and the fits.

Features of a residual window (see :mod:`fdi.isolate.isolator`), with the
momentum-observer residual ``r`` (N m, the torque the nominal model does not
explain, sign of a torque added to the command), the measured ``q``, ``v``, the
commanded ``tau`` and the Kalman NIS:

- ``inconsistency``: position against velocity. The loop integrates
  ``q_k = q_{k-1} + dt v_k`` (semi-implicit Euler), so
  ``c_k = q_k - q_0 - dt sum_{i=1..k} v_i`` is pure sensor noise, of variance
  ``2 var_q + k dt² var_v`` from the sensor model; a position bias, drift, freeze
  or gain error, or a velocity bias, makes it step or ramp on the faulty joint.
  Non-finite samples (dropout) are a sensor fault outright.
- ``joint pattern``: ``r`` on one joint only (the others within noise).
- ``force fit``: ``r_k ≈ J_p(q_k)^T F`` for one constant world force ``F`` at the
  tool point, fitted by least squares over the window; its relative fit residual.
- ``payload fit``: ``r_k ≈ dm J_p(q_k)^T g0`` (``g0`` the gravity vector): a mass
  ``dm`` at the tool changes ``g(q)`` by ``dm J_p^T (-g0)``, so the residual is
  ``dm J_p^T g0`` (the inertial part ``-dm J_p^T J_p a`` is left out: slow arms).
- ``command correlation``: ``r_j ≈ a + b tau_j`` with ``b`` in ``[-1, 0)`` explaining
  the variation of ``r_j`` (loss of effectiveness ``b = -k``, stuck ``b = -1``,
  saturation piecewise); ``velocity correlation``: ``r_j ≈ a + b v_j`` with ``b < 0``
  (added friction).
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

from dataclasses import dataclass

import numpy as np

from fdi.faults.spec import FaultClass

__all__ = [
    "SIGNATURES",
    "Signature",
    "force_fit",
    "inconsistency",
    "line_fit",
    "payload_fit",
]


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
    q: np.ndarray, v: np.ndarray, dt: float, var_q: np.ndarray, var_v: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """Position/velocity inconsistency and its standard deviation from the sensor model.

    ``c_k = q_k - q_0 - dt sum_{i=1..k} v_i`` with ``var(c_k) = 2 var_q + k dt² var_v``.

    Args:
        q: Measured positions, rad, ``(n, nv)`` (finite).
        v: Measured velocities, rad/s, ``(n, nv)`` (finite).
        dt: Control period, s.
        var_q: Position error variance per joint, rad², ``(nv,)``.
        var_v: Velocity error variance per joint, (rad/s)², ``(nv,)``.

    Returns:
        ``c`` and its standard deviation, both ``(n, nv)``, rad.
    """
    # c_k = q_k - q_0 - dt sum_{i=1..k} v_i
    integral = np.zeros_like(v)
    integral[1:] = np.cumsum(v[1:], axis=0) * dt
    c = q - q[0] - integral
    k = np.arange(q.shape[0], dtype=np.float64)[:, None]
    # var(c_k) = 2 var_q + k dt^2 var_v
    std = np.sqrt(2.0 * var_q + k * dt * dt * var_v)
    return c, std


def force_fit(jac_p: np.ndarray, r: np.ndarray) -> tuple[np.ndarray, float]:
    """Least-squares world force ``F`` with ``r_k ≈ J_p,k^T F`` over a window.

    Minimises ``sum_k |r_k - J_k^T F|²``: ``(sum_k J_k J_k^T) F = sum_k J_k r_k``,
    solved by ``lstsq`` (minimum norm: a planar arm leaves the out-of-plane part 0).

    Args:
        jac_p: Point Jacobians ``(n, 3, nv)`` (linear rows, world-aligned).
        r: Residuals ``(n, nv)``, N m.

    Returns:
        ``F`` (3,), N, and the relative fit residual ``|r - J^T F| / |r|`` (1 for r = 0).
    """
    a = np.einsum("kij,klj->il", jac_p, jac_p)  # sum_k J_k J_k^T
    b = np.einsum("kij,kj->i", jac_p, r)  # sum_k J_k r_k
    force = np.linalg.lstsq(a, b, rcond=1e-10)[0]
    res = r - np.einsum("kij,i->kj", jac_p, force)
    return force, _relative(res, r)


def payload_fit(jac_p: np.ndarray, g0: np.ndarray, r: np.ndarray) -> tuple[float, float]:
    """Least-squares tool mass ``dm`` with ``r_k ≈ dm phi_k``, ``phi_k = J_p,k^T g0``.

    ``dm = sum_k phi_k . r_k / sum_k |phi_k|²``.

    Args:
        jac_p: Point Jacobians of the tool ``(n, 3, nv)``.
        g0: Gravity vector, m/s², (3,) (``(0, 0, -9.81)``).
        r: Residuals ``(n, nv)``, N m.

    Returns:
        ``dm`` (kg) and the relative fit residual.
    """
    phi = np.einsum("kij,i->kj", jac_p, g0)  # phi_k = J_k^T g0
    den = float(np.sum(phi * phi))
    dm = float(np.sum(phi * r)) / den if den > 0.0 else 0.0
    return dm, _relative(r - dm * phi, r)


def line_fit(x: np.ndarray, y: np.ndarray) -> tuple[float, float, float]:
    """Fit ``y ≈ a + b x`` per window; return ``(a, b, R²)`` (R² = 0 when x or y is constant)."""
    xc, yc = x - x.mean(), y - y.mean()
    sxx, syy = float(xc @ xc), float(yc @ yc)
    if sxx <= 0.0 or syy <= 0.0:
        return float(y.mean()), 0.0, 0.0
    b = float(xc @ yc) / sxx
    r2 = b * b * sxx / syy
    return float(y.mean() - b * x.mean()), b, min(max(r2, 0.0), 1.0)


def _relative(res: np.ndarray, r: np.ndarray) -> float:
    norm = float(np.linalg.norm(r))
    return float(np.linalg.norm(res)) / norm if norm > 0.0 else 1.0
