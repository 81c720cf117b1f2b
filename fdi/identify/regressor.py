"""The stacked joint-torque regressor with friction columns, and its base parameters.

Per sample, the rigid-body dynamics are linear in the links' dynamic parameters
and the friction coefficients::

    tau = Y(q, v, a) theta + diag(v) f_v + diag(tanh(v / v_s)) f_c
          [+ diag(exp(-(v / v_st)^2) tanh(v / v_s)) f_s + f_o]      (the Stribeck family)

``Y`` is Pinocchio's ``computeJointTorqueRegressor`` (``nv x 10 L`` for ``L``
moving bodies), ``theta`` stacks each body's ``[m, m c_x, m c_y, m c_z, I_xx,
I_xy, I_yy, I_xz, I_yz, I_zz]`` (``c`` and ``I`` in the joint frame, ``I``
about its origin). ``f_v`` (N·m·s/rad) and ``f_c`` (N·m) are per joint; the
smooth Coulomb term is the one of the plant's ``friction`` fault,
``coulomb tanh(v / epsilon)``. With a Stribeck velocity ``v_st`` the columns
also carry the Stribeck excess ``f_s`` (N·m, the friction above Coulomb near
rest, decaying over ``v_st``) and a constant offset ``f_o`` (N·m) per joint:
the true arm's friction (``fdi.sim.true_arm.Friction``) without its load
dependence and drift, and still linear in the coefficients once ``v_s`` and
``v_st`` are chosen.

Base parameters: columns of the stacked regressor are normalised to unit norm
(so units do not decide), then a QR factorisation with column pivoting orders
them by how much each adds; the rank is the number of diagonal entries of ``R``
above ``RANK_TOL`` times the first. The base regressor is those columns; its
condition number (of the normalised columns) says how well the base
parameters are excited.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pinocchio as pin
import scipy.linalg

from fdi.robot import Robot

__all__ = [
    "DEFAULT_V_S",
    "RANK_TOL",
    "BaseAnalysis",
    "base_analysis",
    "friction_columns",
    "regressor",
]

#: Velocity scale of the smooth Coulomb term, rad/s: the plant's friction fault default
#: (``fdi.faults.spec.FRICTION_EPSILON``), so the model matches the simulated arm.
DEFAULT_V_S = 0.01
#: Relative size of a pivot of R below which a column adds nothing identifiable.
RANK_TOL = 1e-7


def friction_columns(v: np.ndarray, v_s: float, v_st: float | None = None) -> np.ndarray:
    """Per joint friction regressor ``(..., nv, m)``, ``m`` = 2 or 4 (see the module docstring).

    Column ``i`` of joint ``j`` multiplies that joint's ``i``-th coefficient:
    ``[v, tanh(v / v_s)]``, with ``v_st`` also ``[exp(-(v / v_st)^2) tanh(v / v_s), 1]``.

    Args:
        v: Joint velocities ``(..., nv)``, rad/s.
        v_s: Velocity scale of the smooth Coulomb term, rad/s.
        v_st: Stribeck velocity, rad/s; ``None``: viscous and Coulomb only.
    """
    tanh = np.tanh(v / v_s)
    cols = [v, tanh]
    if v_st is not None:
        # exp(-(v / v_st)^2) tanh(v / v_s), and the offset's constant 1
        cols += [np.exp(-np.square(v / v_st)) * tanh, np.ones_like(v)]
    return np.stack(cols, axis=-1)


def regressor(
    robot: Robot,
    q: np.ndarray,
    v: np.ndarray,
    a: np.ndarray,
    v_s: float,
    v_st: float | None = None,
) -> np.ndarray:
    """Stacked regressor ``[Y | diag(v) | diag(tanh(v / v_s)) | ...]`` of ``n`` samples.

    Args:
        robot: The arm (its kinematics; its inertias do not enter).
        q: Joint positions ``(n, nv)``.
        v: Joint velocities ``(n, nv)``.
        a: Joint accelerations ``(n, nv)``.
        v_s: Velocity scale of the smooth Coulomb term, rad/s.
        v_st: Stribeck velocity, rad/s, adding the Stribeck and offset columns
            ``diag(exp(-(v / v_st)^2) tanh(v / v_s))`` and ``I``; ``None``: without them.

    Returns:
        ``(n, nv, 10 L + m nv)`` (``m`` = 2, or 4 with ``v_st``): row ``[k, j]`` gives
        joint ``j``'s torque at sample ``k``; the friction columns are grouped by kind
        (every joint's viscous column, then every joint's Coulomb column, ...).
    """
    model, data = robot.model, robot.model.createData()
    n, nv = q.shape
    n_body = model.njoints - 1
    fric = friction_columns(v, v_s, v_st)  # (n, nv, m)
    m = fric.shape[2]
    out = np.zeros((n, nv, 10 * n_body + m * nv))
    rigid = out[:, :, : 10 * n_body]
    for k in range(n):
        rigid[k] = pin.computeJointTorqueRegressor(model, data, q[k], v[k], a[k])
    joints = np.arange(nv)
    for i in range(m):
        out[:, joints, 10 * n_body + i * nv + joints] = fric[:, :, i]
    return out


@dataclass(frozen=True)
class BaseAnalysis:
    """What the data can identify.

    Attributes:
        rank: Number of base parameters (identifiable combinations).
        n_params: Number of standard parameters (columns).
        condition_number: Of the base regressor's unit-norm columns.
        base_columns: The columns the pivoted QR picked, in pivot order.
    """

    rank: int
    n_params: int
    condition_number: float
    base_columns: tuple[int, ...]


def base_analysis(w: np.ndarray) -> BaseAnalysis:
    """Rank and conditioning of a stacked regressor ``w`` (rows x parameters)."""
    norms = np.linalg.norm(w, axis=0)
    scale = np.where(norms > 0, norms, 1.0)
    wn = w / scale
    r, piv = scipy.linalg.qr(wn, mode="r", pivoting=True)
    r = r[: min(wn.shape)]  # the rows below are zero
    diag = np.abs(np.diag(r))
    rank = int(np.sum(diag > RANK_TOL * diag[0])) if diag.size and diag[0] > 0 else 0
    cols = tuple(int(c) for c in piv[:rank])
    if rank:
        # wn[:, cols] = Q R[:, :rank]: the same singular values
        sv = np.linalg.svd(r[:, :rank], compute_uv=False)
        cond = float(sv[0] / sv[-1])
    else:
        cond = float("inf")
    return BaseAnalysis(rank, int(w.shape[1]), cond, cols)
