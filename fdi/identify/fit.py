"""The regularised, physically consistent least-squares fit of link inertias and friction.

With ``A = [Y | diag(v) | diag(tanh(v / v_s)) | ...]`` stacked over the samples (see
:mod:`fdi.identify.regressor`; with a Stribeck velocity ``v_st`` also the Stribeck
and offset columns), rows of joint ``j`` divided by ``s_j``, the RMS of
its measured torque (so each joint counts alike, whatever its torque range),
and ``N`` rows, the fit minimises::

    |A x(z) - tau|^2 / N  +  lambda |xi - xi_0|^2  +  lambda sum_k (|A_k| f_k)^2 / N

over ``z = (xi, f)``: ``xi`` the links' log-Cholesky coordinates (see
:mod:`fdi.identify.consistency`), so every link stays physically consistent;
``xi_0`` those of the URDF's nominal inertias (the prior); ``f`` the viscous,
Coulomb and Stribeck coefficients, bounded to ``f >= 0`` (a coefficient the data
would make negative stays at 0 and is listed in the report), and the offsets,
unbounded; ``A_k`` a friction column.
The first term is the weighted mean square residual relative to the torques'
own size (1 for a zero model). ``lambda`` (:data:`DEFAULT_RIDGE` = 1e-5) is
small against what the data determine (a 0.3 % torque residual costs 1e-5, a
unit change of ``xi`` as much) and decides the combinations the data cannot
see (the regressor's null space), which stay near the prior. It is also what
makes the solve converge: with 1e-6, weakly excited combinations of the UR5
drift toward the boundary of the physical set, where log-Cholesky coordinates
run off to infinity, and the solver needs ten times the iterations (measured on
4 s of ur5-nominal: 1440 against 175 evaluations, the same residual within
10 %). The problem is solved by ``scipy.optimize.least_squares`` (dogleg with
box bounds, the analytic Jacobian of the parametrisation) on the QR-reduced
system ``R x = Q^T tau``, which has the same minimiser as the full one and one
row per parameter.

The Coulomb term's velocity scale ``v_s`` enters the regressor non-linearly;
:func:`coulomb_velocity` picks it from the data, as the ``v_s`` whose plain
least-squares fit (the same weighted rows, no prior, no bounds) leaves the
smallest residual::

    v_s = argmin_{v_s in [1e-3, 1] rad/s} min_x |A(v_s) x - tau|^2      (3 significant digits)

On two fault-free 8 s runs of ``paper``'s true arm (``F_c tanh(v / 0.2)``) it finds
0.199 rad/s, and the fit's torque residual falls from 1.11 / 0.39 N·m (joints 1 / 2)
at the fixed 0.01 to 0.063 / 0.050.

The Stribeck velocity ``v_st`` is chosen the same way, one for every joint, from the
small grid :data:`STRIBECK_VELOCITIES` (:func:`friction_velocities`): for each
candidate the ``v_s`` search above runs with the Stribeck columns beside the Coulomb
ones, and the pair with the smallest residual is kept. A grid, not a continuous
search: the Stribeck columns are non-zero only below about ``2 v_st``, a small share
of any run's samples, and neighbouring values fit them alike. The literature gives
no Stribeck velocity for these arms (../shared/REFERENCES.md lists none); the grid
spans 0.02-0.1 rad/s around the simulated arms' assumed 0.05 (a quarter of the
Coulomb width 0.2 rad/s, docs/sensing.md).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy import optimize

from fdi.errors import IdentificationError
from fdi.identify.consistency import (
    check_link,
    from_log_cholesky,
    log_cholesky_jacobian,
    to_log_cholesky,
)
from fdi.identify.projection import FrictionProjection
from fdi.identify.regressor import BaseAnalysis, base_analysis, regressor
from fdi.identify.samples import Samples
from fdi.robot import Robot

__all__ = [
    "DEFAULT_RIDGE",
    "STRIBECK_VELOCITIES",
    "V_S_BOUNDS",
    "FitResult",
    "coulomb_velocity",
    "fit",
    "friction_velocities",
    "nominal_parameters",
    "planned_condition",
    "planned_regressor",
]

#: Weight of the pull toward the prior (see the module docstring).
DEFAULT_RIDGE = 1e-5
#: Range :func:`coulomb_velocity` searches, rad/s.
V_S_BOUNDS = (1e-3, 1.0)
#: Points of its log-spaced grid, before the refinement around the best one.
_V_S_GRID = 31
#: Stribeck velocities :func:`friction_velocities` chooses from, rad/s.
STRIBECK_VELOCITIES = (0.02, 0.03, 0.05, 0.07, 0.1)


@dataclass(frozen=True)
class FitResult:
    """The fitted parameters and how well they explain the data.

    Attributes:
        inertial: Per body ``[m, m c (3), I (6)]``, ``(L, 10)``.
        viscous: Per joint, N·m·s/rad.
        coulomb: Per joint, N·m.
        stribeck: Per joint, N·m (0 when the fit has no Stribeck term).
        offset: Per joint, N·m (0 when the fit has no Stribeck term).
        rms_before: Residual RMS per joint of the nominal model without friction, N·m.
        rms_after: Residual RMS per joint of the fitted model, N·m.
        base: Rank and conditioning of the weighted regressor.
        at_bound: Friction coefficients held at 0, e.g. ``"coulomb[2]"`` (joints from 1).
    """

    inertial: np.ndarray
    viscous: np.ndarray
    coulomb: np.ndarray
    stribeck: np.ndarray
    offset: np.ndarray
    rms_before: np.ndarray
    rms_after: np.ndarray
    base: BaseAnalysis
    at_bound: tuple[str, ...]


def nominal_parameters(robot: Robot) -> np.ndarray:
    """Per body ``[m, m c, I]`` of the robot's model, ``(L, 10)``."""
    model = robot.model
    return np.array(
        [model.inertias[i].toDynamicParameters() for i in range(1, model.njoints)],
        dtype=np.float64,
    )


def _rms(x: np.ndarray) -> np.ndarray:
    return np.sqrt(np.mean(x * x, axis=0))


def _torque_scale(tau: np.ndarray) -> np.ndarray:
    """``s_j``, the RMS of joint ``j``'s torque, floored so a joint that carries nothing counts."""
    scale = _rms(tau)
    return np.maximum(scale, 1e-3 * max(float(scale.max()), 1e-12))


def _weighted(a3: np.ndarray, tau: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Rows of joint ``j`` divided by ``s_j`` (:func:`_torque_scale`): ``(w, b)``."""
    scale = _torque_scale(tau)
    w = (a3 / scale[None, :, None]).reshape(-1, a3.shape[2])
    return w, (tau / scale).reshape(-1)


def planned_regressor(
    robot: Robot, q: np.ndarray, v: np.ndarray, a: np.ndarray, v_s: float
) -> np.ndarray:
    """The fit's weighted rows ``(n nv, p)`` on a planned motion, before any run.

    The weights are the RMS of the nominal model's torque along the motion (the
    measured torque is not known yet); the columns are those of :func:`fit`
    without the Stribeck and offset columns (a design is chosen for the rigid
    body and the viscous and Coulomb terms).
    """
    a3 = regressor(robot, q, v, a, v_s)
    theta = nominal_parameters(robot).reshape(-1)
    tau = np.einsum("njp,p->nj", a3[:, :, : a3.shape[2] - 2 * robot.nv], theta)
    return _weighted(a3, tau)[0]


def planned_condition(
    robot: Robot, q: np.ndarray, v: np.ndarray, a: np.ndarray, v_s: float
) -> BaseAnalysis:
    """Rank and condition number :func:`fit` would report on a planned motion (nominal torques)."""
    return base_analysis(planned_regressor(robot, q, v, a, v_s))


def _column_basis(w: np.ndarray) -> np.ndarray:
    """An orthonormal basis of the span of ``w``'s columns (rank as ``lstsq``'s default)."""
    u, sv, _ = np.linalg.svd(w, full_matrices=False)
    if sv.size == 0:
        return u
    return u[:, sv > sv[0] * np.finfo(float).eps * max(w.shape)]


def _velocity_search(
    robot: Robot,
    samples: Samples,
    bounds: tuple[float, float],
    stribeck: tuple[float, ...] | None,
) -> list[tuple[float, float]]:
    """Per Stribeck velocity (or once, for ``None``), the best ``v_s`` and its residual.

    Only the Coulomb (and Stribeck) columns depend on ``v_s`` and ``v_st``, so the other
    columns are projected out once (:class:`fdi.identify.projection.FrictionProjection`):
    each ``v_s`` costs a fit of ``nv`` (or ``2 nv``) columns, and the grid's points share
    one pass over the data.

    Returns:
        ``[(v_s, residual), ...]``, one per entry of ``stribeck`` (one for ``None``).
    """
    nv = robot.nv
    a3 = regressor(robot, samples.q, samples.v, samples.a, 1.0, None if stribeck is None else 1.0)
    n_rigid = 10 * (robot.model.njoints - 1)
    w, b = _weighted(a3, samples.tau)
    varying = n_rigid + nv + np.arange(nv if stribeck is None else 2 * nv)
    projection = FrictionProjection(
        _column_basis(np.delete(w, varying, axis=1)), b, samples.v, _torque_scale(samples.tau)
    )
    lo, hi = np.log10(bounds[0]), np.log10(bounds[1])
    found = []
    for v_st in (None,) if stribeck is None else stribeck:

        def cost(log_v_s: float, v_st: float | None = v_st) -> float:
            # |A(v_s) x - tau|^2 at the least-squares x
            return float(projection.residuals(np.array([log_v_s]), v_st)[0])

        if lo == hi:  # v_s given
            found.append((float(bounds[0]), cost(lo)))
            continue
        grid = np.linspace(lo, hi, _V_S_GRID)
        i = int(np.argmin(projection.residuals(grid, v_st)))
        best = optimize.minimize_scalar(
            cost,
            bounds=(grid[max(i - 1, 0)], grid[min(i + 1, _V_S_GRID - 1)]),
            method="bounded",
            options={"xatol": 1e-4},
        )
        found.append((float(f"{10.0 ** float(best.x):.3g}"), float(best.fun)))
    return found


def coulomb_velocity(
    robot: Robot, samples: Samples, bounds: tuple[float, float] = V_S_BOUNDS
) -> float:
    """The Coulomb velocity scale ``v_s`` the samples fit best (see the module docstring), rad/s.

    Args:
        robot: The arm (its kinematics).
        samples: Filtered samples (:func:`fdi.identify.samples.prepare_samples`).
        bounds: The range searched, rad/s.
    """
    return _velocity_search(robot, samples, bounds, None)[0][0]


def friction_velocities(
    robot: Robot,
    samples: Samples,
    bounds: tuple[float, float] = V_S_BOUNDS,
    stribeck: tuple[float, ...] = STRIBECK_VELOCITIES,
) -> tuple[float, float]:
    """``(v_s, v_st)``: the Coulomb scale and Stribeck velocity the samples fit best, rad/s.

    Args:
        robot: The arm (its kinematics).
        samples: Filtered samples (:func:`fdi.identify.samples.prepare_samples`).
        bounds: The range of ``v_s`` searched, rad/s (``(v_s, v_s)``: ``v_s`` given).
        stribeck: The candidate Stribeck velocities, rad/s (see the module docstring).
    """
    found = _velocity_search(robot, samples, bounds, tuple(stribeck))
    i = int(np.argmin([residual for _, residual in found]))
    return found[i][0], float(stribeck[i])


def fit(
    robot: Robot,
    samples: Samples,
    v_s: float,
    ridge: float = DEFAULT_RIDGE,
    v_st: float | None = None,
) -> FitResult:
    """Fit the links' inertial parameters and per-joint friction to the samples.

    Args:
        robot: The arm; its inertias are the prior.
        samples: Filtered samples (:func:`fdi.identify.samples.prepare_samples`).
        v_s: Velocity scale of the smooth Coulomb term, rad/s.
        ridge: Weight ``lambda`` of the pull toward the prior.
        v_st: Stribeck velocity, rad/s, fitting the Stribeck excess and an offset per
            joint too; ``None``: viscous and Coulomb only.

    Returns:
        The fit.

    Raises:
        IdentificationError: When the samples excite nothing, or the solver fails.
    """
    nv = robot.nv
    theta0 = nominal_parameters(robot)
    n_body = theta0.shape[0]
    n_rigid = 10 * n_body
    a3 = regressor(robot, samples.q, samples.v, samples.a, v_s, v_st)  # (n, nv, p)
    n_fric = a3.shape[2] - n_rigid  # m nv: viscous, Coulomb[, Stribeck, offset]
    tau = samples.tau
    # s_j: the RMS of joint j's torque, floored so a joint that carries nothing still counts
    w, b = _weighted(a3, tau)
    n_rows, n_cols = w.shape
    # R and c = Q^T b from one QR of [w | b]: its R is [[R, Q^T b], [0, rho]]
    r_aug: np.ndarray = np.asarray(np.linalg.qr(np.column_stack([w, b]), mode="r"))
    k = min(n_rows, n_cols)
    r_mat, c = r_aug[:k, :n_cols], r_aug[:k, n_cols]
    base = base_analysis(w)
    if base.rank == 0:
        raise IdentificationError(
            "the samples excite no parameter (the regressor is zero); identification needs "
            "runs in which the arm moves"
        )
    sqrt_n = np.sqrt(n_rows)
    xi0 = np.concatenate([to_log_cholesky(t) for t in theta0])
    fric_norm = np.linalg.norm(w[:, n_rigid:], axis=0) / sqrt_n
    root = np.sqrt(ridge)

    def params(z: np.ndarray) -> np.ndarray:
        rigid = [from_log_cholesky(z[10 * i : 10 * i + 10]) for i in range(n_body)]
        return np.concatenate([*rigid, z[n_rigid:]])

    def residual(z: np.ndarray) -> np.ndarray:
        return np.concatenate(
            [
                (r_mat @ params(z) - c) / sqrt_n,
                root * (z[:n_rigid] - xi0),
                root * fric_norm * z[n_rigid:],
            ]
        )

    n_z = n_rigid + n_fric
    reg_jac = np.zeros((n_z, n_z))
    reg_jac[np.arange(n_rigid), np.arange(n_rigid)] = root
    reg_jac[np.arange(n_rigid, n_z), np.arange(n_rigid, n_z)] = root * fric_norm

    def jacobian(z: np.ndarray) -> np.ndarray:
        dx = np.eye(n_z)  # d x / d z: block diagonal, identity on the friction
        for i in range(n_body):
            sl = slice(10 * i, 10 * i + 10)
            dx[sl, sl] = log_cholesky_jacobian(z[sl])
        return np.vstack([(r_mat @ dx) / sqrt_n, reg_jac])

    # friction start: its least-squares value with the nominal inertias, kept inside f > 0
    rest = b - w[:, :n_rigid] @ theta0.reshape(-1)
    f0, *_ = np.linalg.lstsq(w[:, n_rigid:], rest, rcond=None)
    # f_v, f_c, f_s >= 0; the offsets are free
    lower = np.concatenate([np.full(n_rigid, -np.inf), np.zeros(n_fric)])
    lower[n_rigid + 3 * nv :] = -np.inf
    f0 = np.where(np.isfinite(lower[n_rigid:]), np.maximum(f0, 1e-6), f0)
    sol = optimize.least_squares(
        residual,
        np.concatenate([xi0, f0]),
        bounds=(lower, np.full(n_z, np.inf)),
        method="dogbox",
        jac=jacobian,
        ftol=1e-12,
        xtol=1e-12,
        gtol=1e-12,
        max_nfev=20 * n_z,
    )
    if not np.all(np.isfinite(sol.x)) or sol.status < 0:
        raise IdentificationError(f"the least-squares solver failed: {sol.message}")
    x = params(sol.x)
    inertial = x[:n_rigid].reshape(n_body, 10)
    for i, t in enumerate(inertial):
        why = check_link(t)
        if why:  # cannot happen through the parametrisation, unless round-off ate a margin
            raise IdentificationError(f"fitted body {i + 1} is not physically consistent: {why}")
    fric = x[n_rigid:].reshape(-1, nv)  # one row per kind
    viscous, coulomb = fric[0], fric[1]
    stribeck, offset = (fric[2], fric[3]) if v_st is not None else (np.zeros(nv),) * 2
    bounded = [("viscous", viscous), ("coulomb", coulomb)]
    if v_st is not None:
        bounded.append(("stribeck", stribeck))
    # a bound is active when the fit ended on it (within round-off of the solver's steps)
    at_bound = tuple(
        f"{kind}[{j + 1}]" for kind, values in bounded for j in range(nv) if values[j] <= 1e-9
    )
    before = tau - np.einsum("njp,p->nj", a3[:, :, :n_rigid], theta0.reshape(-1))
    after = tau - np.einsum("njp,p->nj", a3, x)
    return FitResult(
        inertial=inertial,
        viscous=viscous,
        coulomb=coulomb,
        stribeck=stribeck,
        offset=offset,
        rms_before=_rms(before),
        rms_after=_rms(after),
        base=base,
        at_bound=at_bound,
    )
