"""The friction velocity search against a plain least-squares reference written here.

The reference builds every column of ``A(v_s, v_st)`` (rigid body and all friction
kinds), weights joint ``j``'s rows by ``1 / s_j`` (its torque's RMS, floored at 1e-3
of the largest), solves with ``numpy.linalg.lstsq`` and searches ``v_s`` as the
module docstring of :mod:`fdi.identify.fit` states: 31 log-spaced points over
``[1e-3, 1]`` rad/s, bounded Brent between the best point's neighbours (``xatol``
1e-4 in ``log10 v_s``), three significant digits.
"""

from __future__ import annotations

from collections.abc import Iterator

import numpy as np
import pinocchio as pin
import pytest
from scipy import optimize

import fdi
from fdi._blas import one_blas_thread
from fdi.identify.fit import (
    STRIBECK_VELOCITIES,
    V_S_BOUNDS,
    _column_basis,
    coulomb_velocity,
    friction_velocities,
)
from fdi.identify.projection import FrictionProjection
from fdi.identify.regressor import base_analysis, regressor
from fdi.identify.samples import Samples

#: The arm's friction the torques carry: Coulomb width and Stribeck velocity, rad/s.
TRUE_V_S, TRUE_V_ST = 0.15, 0.04
#: Relative agreement of a residual with the reference's (both are round-off of one number).
RESIDUAL_RTOL = 1e-9


def _samples(robot: fdi.Robot, n: int = 300, still: int | None = None) -> Samples:
    """Random states of ``robot``; torques of its nominal model, friction and noise (seeded).

    ``still``: a joint held at rest (``v = a = 0``) throughout.
    """
    rng = np.random.default_rng(20)
    nv = robot.nv
    q = rng.uniform(-2.0, 2.0, (n, nv))
    v = rng.normal(0.0, 0.4, (n, nv))
    a = rng.normal(0.0, 2.0, (n, nv))
    if still is not None:
        v[:, still] = a[:, still] = 0.0
    tau = np.array([robot.inverse_dynamics(q[k], v[k], a[k]) for k in range(n)])
    tanh = np.tanh(v / TRUE_V_S)
    # viscous 2, Coulomb 3, Stribeck excess 1 N·m, offset 0.2 N·m
    tau += 2.0 * v + (3.0 + np.exp(-np.square(v / TRUE_V_ST))) * tanh + 0.2
    tau += rng.normal(0.0, 0.05, tau.shape)
    return Samples(q, v, a, tau, ("synthetic",), (n,), ("tau_applied",))


def _weights(tau: np.ndarray) -> np.ndarray:
    """``s_j``: the RMS of joint ``j``'s torque, floored at 1e-3 of the largest."""
    rms = np.sqrt(np.mean(tau**2, axis=0))
    return np.maximum(rms, 1e-3 * rms.max())


def _rigid(robot: fdi.Robot, samples: Samples) -> np.ndarray:
    """Pinocchio's joint-torque regressor per sample, ``(n, nv, 10 L)``."""
    model, data = robot.model, robot.model.createData()
    return np.array(
        [
            pin.computeJointTorqueRegressor(model, data, q, v, a)
            for q, v, a in zip(samples.q, samples.v, samples.a, strict=True)
        ]
    )


def _plain_residual(rigid: np.ndarray, samples: Samples, v_s: float, v_st: float | None) -> float:
    """``min_x |A(v_s, v_st) x - tau|^2`` over the weighted rows, by ``lstsq`` on every column.

    ``A = [Y | diag(v) | diag(tanh(v / v_s))]``, with ``v_st`` also
    ``[diag(exp(-(v / v_st)^2) tanh(v / v_s)) | I]``.
    """
    n, nv = samples.v.shape
    v = samples.v
    kinds = [v, np.tanh(v / v_s)]
    if v_st is not None:
        kinds += [np.exp(-np.square(v / v_st)) * kinds[1], np.ones_like(v)]
    fric = np.zeros((n, nv, len(kinds) * nv))
    for i, col in enumerate(kinds):
        fric[:, np.arange(nv), i * nv + np.arange(nv)] = col
    s = _weights(samples.tau)
    w = (np.concatenate([rigid, fric], axis=2) / s[None, :, None]).reshape(n * nv, -1)
    b = (samples.tau / s).reshape(-1)
    x, *_ = np.linalg.lstsq(w, b, rcond=None)
    r = w @ x - b
    return float(r @ r)


def _plain_search(rigid: np.ndarray, samples: Samples, v_st: float | None) -> tuple[float, float]:
    """The reference's ``(v_s, residual)`` for one Stribeck velocity (or none)."""

    def cost(log_v_s: float) -> float:
        return _plain_residual(rigid, samples, 10.0**log_v_s, v_st)

    grid = np.linspace(np.log10(V_S_BOUNDS[0]), np.log10(V_S_BOUNDS[1]), 31)
    i = int(np.argmin([cost(g) for g in grid]))
    best = optimize.minimize_scalar(
        cost,
        bounds=(grid[max(i - 1, 0)], grid[min(i + 1, 30)]),
        method="bounded",
        options={"xatol": 1e-4},
    )
    return float(f"{10.0 ** float(best.x):.3g}"), float(best.fun)


@pytest.fixture(scope="module")
def ur5() -> fdi.Robot:
    return fdi.Robot.load("ur5")


@pytest.fixture(autouse=True)
def _one_blas_thread() -> Iterator[None]:
    with one_blas_thread():  # as the identification runs (a threaded lstsq is 40x slower here)
        yield


@pytest.mark.parametrize("v_st", [None, 0.02, 0.05, 0.1])
def test_projected_residuals_equal_the_plain_fit_s(ur5: fdi.Robot, v_st: float | None) -> None:
    samples = _samples(ur5)
    n_rigid, nv = 10 * (ur5.model.njoints - 1), ur5.nv
    a3 = regressor(ur5, samples.q, samples.v, samples.a, 1.0, None if v_st is None else 1.0)
    s = _weights(samples.tau)
    w = (a3 / s[None, :, None]).reshape(-1, a3.shape[2])
    b = (samples.tau / s).reshape(-1)
    varying = n_rigid + nv + np.arange(nv if v_st is None else 2 * nv)
    projection = FrictionProjection(_column_basis(np.delete(w, varying, axis=1)), b, samples.v, s)
    log_v_s = np.linspace(-3.0, 0.0, 19)  # more than one pass's chunk of 16
    got = projection.residuals(log_v_s, v_st)
    rigid = _rigid(ur5, samples)
    want = [_plain_residual(rigid, samples, 10.0**x, v_st) for x in log_v_s]
    np.testing.assert_allclose(got, want, rtol=RESIDUAL_RTOL)
    # the point nearest the torques' own width 0.15 rad/s (10^(-5/6) = 0.147) fits best
    assert int(np.argmin(got)) == 13


def test_a_joint_at_rest_leaves_its_columns_out_like_lstsq(ur5: fdi.Robot) -> None:
    # joint 3 never moves: its viscous, Coulomb and Stribeck columns are zero, so the
    # projected Gram matrix is singular; lstsq's minimum-norm answer is the reference
    samples = _samples(ur5, still=2)
    n_rigid, nv = 10 * (ur5.model.njoints - 1), ur5.nv
    a3 = regressor(ur5, samples.q, samples.v, samples.a, 1.0, 1.0)
    s = _weights(samples.tau)
    w = (a3 / s[None, :, None]).reshape(-1, a3.shape[2])
    b = (samples.tau / s).reshape(-1)
    varying = n_rigid + nv + np.arange(2 * nv)
    projection = FrictionProjection(_column_basis(np.delete(w, varying, axis=1)), b, samples.v, s)
    got = projection.residuals(np.array([-1.0, np.log10(TRUE_V_S)]), TRUE_V_ST)
    rigid = _rigid(ur5, samples)
    want = [_plain_residual(rigid, samples, v_s, TRUE_V_ST) for v_s in (0.1, TRUE_V_S)]
    np.testing.assert_allclose(got, want, rtol=RESIDUAL_RTOL)
    assert np.all(np.isfinite(got)) and got[1] < got[0]


def test_the_search_finds_what_a_plain_lstsq_search_finds(ur5: fdi.Robot) -> None:
    samples = _samples(ur5)
    rigid = _rigid(ur5, samples)
    plain = _plain_search(rigid, samples, None)
    assert coulomb_velocity(ur5, samples) == plain[0]
    found = [_plain_search(rigid, samples, v_st) for v_st in STRIBECK_VELOCITIES]
    i = int(np.argmin([r for _, r in found]))
    # the same v_s to its three digits and the same Stribeck velocity from the grid
    assert friction_velocities(ur5, samples) == (found[i][0], STRIBECK_VELOCITIES[i])
    # and near the torques' own: v_s 0.15, v_st 0.04 (between the grid's 0.03 and 0.05)
    assert abs(found[i][0] - TRUE_V_S) < 0.01 and STRIBECK_VELOCITIES[i] in (0.03, 0.05)


def test_base_analysis_condition_number_is_numpy_s(ur5: fdi.Robot) -> None:
    samples = _samples(ur5, n=100)
    a3 = regressor(ur5, samples.q, samples.v, samples.a, TRUE_V_S, TRUE_V_ST)
    w = a3.reshape(-1, a3.shape[2])
    base = base_analysis(w)
    wn = w / np.where(np.linalg.norm(w, axis=0) > 0, np.linalg.norm(w, axis=0), 1.0)
    assert np.linalg.matrix_rank(wn[:, list(base.base_columns)]) == base.rank
    assert base.condition_number == pytest.approx(
        np.linalg.cond(wn[:, list(base.base_columns)]), rel=1e-10
    )
