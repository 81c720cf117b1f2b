"""Compiled step of the Kalman disturbance observer for B rows (:mod:`fdi.observers.kalman`).

The same equations as :meth:`fdi.observers.KalmanObserver.step`, per row, with
the blocks of ``P = [[A, C], [C^T, D]]`` stored batch-last ``(nv, nv, B)`` and
updated in place::

    predict:  A = A + dt (C + C^T) + dt² D + Q_pp ;  C = C + dt D ;  D = D + diag(q_d) dt
    update:   y = e + dt (raw_k - d_hat) ;  S = A + R ;  K_p = A S^-1 ;  K_d = C^T S^-1
              e = (I - K_p) y ;  d_hat = d_hat + K_d y ;  nis = y^T S^-1 y
              A = A - K_p A ;  C = C - K_p C ;  D = D - K_d C ;  A, D symmetrised

Every product sums over its inner index in increasing order, the order of
:func:`fdi.observers._batched.mm_last`, and ``S^-1`` is the closed form of
:func:`~fdi.observers._batched.inv_last` for ``nv <= 2``: on those arms the
kernel repeats the numpy path's floating-point operations. For ``nv > 2``
``S^-1`` is an LU factorisation with partial pivoting (as LAPACK's ``gesv``,
unblocked), equal to numpy's inverse up to rounding.

Compiled with numba on first use and cached on disk (next to this file, or in
the user's cache directory when the package folder is not writable, or in
``NUMBA_CACHE_DIR``).
"""

from __future__ import annotations

import numba
import numpy as np

__all__ = ["kalman_step", "measurement_cov"]


# Signatures given, so that importing this module compiles (or loads from the cache) every
# kernel, before the first step: C-contiguous float64 arrays, batch-last blocks (i, j, B).
_F1, _F2, _F3 = "float64[::1]", "float64[:, ::1]", "float64[:, :, ::1]"


@numba.njit(f"void({_F3}, int64, {_F2}, {_F2})", cache=True)
def _inverse(s: np.ndarray, b: int, si: np.ndarray, lu: np.ndarray) -> None:
    """``si = S^-1`` of row ``b`` of the batch-last stack ``s (m, m, B)``, scratch ``lu``."""
    m = s.shape[0]
    if m == 1:
        si[0, 0] = 1.0 / s[0, 0, b]
        return
    if m == 2:
        inv_det = 1.0 / (s[0, 0, b] * s[1, 1, b] - s[0, 1, b] * s[1, 0, b])
        si[0, 0] = s[1, 1, b] * inv_det
        si[0, 1] = s[0, 1, b] * -inv_det
        si[1, 0] = s[1, 0, b] * -inv_det
        si[1, 1] = s[0, 0, b] * inv_det
        return
    # [S | I] reduced by Gaussian elimination with partial pivoting, then back-substituted
    for i in range(m):
        for j in range(m):
            lu[i, j] = s[i, j, b]
            lu[i, m + j] = 1.0 if i == j else 0.0
    for col in range(m):
        piv, big = col, abs(lu[col, col])
        for i in range(col + 1, m):
            if abs(lu[i, col]) > big:
                piv, big = i, abs(lu[i, col])
        if piv != col:
            for j in range(2 * m):
                lu[col, j], lu[piv, j] = lu[piv, j], lu[col, j]
        for i in range(col + 1, m):
            f = lu[i, col] / lu[col, col]
            if f != 0.0:
                for j in range(col + 1, 2 * m):
                    lu[i, j] -= f * lu[col, j]
    for k in range(m):
        for i in range(m - 1, -1, -1):
            acc = lu[i, m + k]
            for j in range(i + 1, m):
                acc -= lu[i, j] * si[j, k]
            si[i, k] = acc / lu[i, i]


@numba.njit(f"void({_F3}, {_F1}, {_F3})", cache=True)
def measurement_cov(mass: np.ndarray, var_v: np.ndarray, r: np.ndarray) -> None:
    """``R = M diag(s_v²) M^T`` per row, in place: ``mass (B, nv, nv)``, ``r (nv, nv, B)``."""
    batch, nv = mass.shape[0], mass.shape[1]
    for b in range(batch):
        for i in range(nv):
            for k in range(nv):
                # R_ik = sum_j (M_ij s_v,j²) M_kj
                acc = (mass[b, i, 0] * var_v[0]) * mass[b, k, 0]
                for j in range(1, nv):
                    acc += (mass[b, i, j] * var_v[j]) * mass[b, k, j]
                r[i, k, b] = acc


@numba.njit(
    f"void({_F3}, {_F3}, {_F3}, {_F2}, {_F2}, {_F2}, {_F3}, {_F1}, {_F2}, {_F3}, {_F1}, {_F3}, "
    f"boolean[::1], float64, {_F2}, {_F2})",
    cache=True,
)
def kalman_step(
    a: np.ndarray,
    c: np.ndarray,
    d: np.ndarray,
    e: np.ndarray,
    dh: np.ndarray,
    y: np.ndarray,
    s: np.ndarray,
    nis: np.ndarray,
    raw: np.ndarray,
    q_pp: np.ndarray,
    q_dd: np.ndarray,
    r: np.ndarray,
    measured: np.ndarray,
    dt: float,
    residual: np.ndarray,
    d_std: np.ndarray,
) -> None:
    """One predict and correct of every row, in place (see the module docstring).

    Args:
        a: The block ``A`` (momentum) of ``P``, ``(nv, nv, B)``, (N m s)².
        c: The block ``C`` (momentum, disturbance) of ``P``, ``(nv, nv, B)``.
        d: The block ``D`` (disturbance) of ``P``, ``(nv, nv, B)``, (N m)².
        e: Measured minus estimated momentum, ``(nv, B)``, N m s.
        dh: Disturbance estimate ``d_hat``, ``(nv, B)``, N m.
        y: Out: the innovation, ``(nv, B)``, N m s (NaN: no update).
        s: Out: the innovation covariance, ``(nv, nv, B)``.
        nis: Out: ``y^T S^-1 y``, ``(B,)`` (NaN: no update).
        raw: The one-step residual ``raw_k``, ``(B, nv)``, N m.
        q_pp: The momentum block of ``Q``, ``(nv, nv, B)``.
        q_dd: ``q_d dt`` per joint, ``(nv,)``, (N m)².
        r: The measurement covariance ``R``, ``(nv, nv, B)``.
        measured: Rows with a finite measurement, ``(B,)``; the others skip the update.
        dt: Control period, s.
        residual: Out: ``d_hat`` batch-first, ``(B, nv)``, N m.
        d_std: Out: ``sqrt(diag D)`` batch-first, ``(B, nv)``, N m.
    """
    nv, batch = e.shape
    dt2 = dt * dt
    ap = np.empty((nv, nv))
    cp = np.empty((nv, nv))
    dp = np.empty((nv, nv))
    si = np.empty((nv, nv))
    kp = np.empty((nv, nv))
    kd = np.empty((nv, nv))
    yb = np.empty(nv)
    lu = np.empty((nv, 2 * nv))
    for b in range(batch):
        # predict: A = A + dt (C + C^T) + dt^2 D + Q_pp ; C = C + dt D ; D = D + Q_dd
        for i in range(nv):
            for j in range(nv):
                ap[i, j] = (
                    ((c[i, j, b] + c[j, i, b]) * dt + a[i, j, b]) + dt2 * d[i, j, b]
                ) + q_pp[i, j, b]
                cp[i, j] = c[i, j, b] + dt * d[i, j, b]
                dp[i, j] = d[i, j, b]
            dp[i, i] = d[i, i, b] + q_dd[i]
        # y = e + dt (raw - d_hat)
        for i in range(nv):
            yb[i] = (raw[b, i] - dh[i, b]) * dt + e[i, b]
        # S = A + R
        for i in range(nv):
            for j in range(nv):
                s[i, j, b] = ap[i, j] + r[i, j, b]
        if not measured[b]:
            # no correction: the posterior is the prior (e = z - p_prior = y)
            for i in range(nv):
                e[i, b] = yb[i]
                y[i, b] = np.nan
                residual[b, i] = dh[i, b]
                for j in range(nv):
                    a[i, j, b] = ap[i, j]
                    c[i, j, b] = cp[i, j]
                    d[i, j, b] = dp[i, j]
                d_std[b, i] = np.sqrt(dp[i, i])
            nis[b] = np.nan
            continue
        _inverse(s, b, si, lu)
        # K_p = A S^-1 ; K_d = C^T S^-1
        for i in range(nv):
            for k in range(nv):
                acc_p = ap[i, 0] * si[0, k]
                acc_d = cp[0, i] * si[0, k]
                for j in range(1, nv):
                    acc_p += ap[i, j] * si[j, k]
                    acc_d += cp[j, i] * si[j, k]
                kp[i, k] = acc_p
                kd[i, k] = acc_d
        # e = (I - K_p) y ; d_hat = d_hat + K_d y ; nis = y^T S^-1 y
        quad = 0.0
        for i in range(nv):
            acc_p = kp[i, 0] * yb[0]
            acc_d = kd[i, 0] * yb[0]
            acc_s = si[i, 0] * yb[0]
            for j in range(1, nv):
                acc_p += kp[i, j] * yb[j]
                acc_d += kd[i, j] * yb[j]
                acc_s += si[i, j] * yb[j]
            e[i, b] = yb[i] - acc_p
            dh[i, b] = dh[i, b] + acc_d
            residual[b, i] = dh[i, b]
            y[i, b] = yb[i]
            quad += yb[i] * acc_s
        nis[b] = quad
        # A = A - K_p A ; C = C - K_p C ; D = D - K_d C  (into a, c, d)
        for i in range(nv):
            for k in range(nv):
                acc_a = kp[i, 0] * ap[0, k]
                acc_c = kp[i, 0] * cp[0, k]
                acc_d = kd[i, 0] * cp[0, k]
                for j in range(1, nv):
                    acc_a += kp[i, j] * ap[j, k]
                    acc_c += kp[i, j] * cp[j, k]
                    acc_d += kd[i, j] * cp[j, k]
                a[i, k, b] = ap[i, k] - acc_a
                c[i, k, b] = cp[i, k] - acc_c
                d[i, k, b] = dp[i, k] - acc_d
        # A = (A + A^T) / 2 ; D = (D + D^T) / 2
        for i in range(nv):
            for k in range(i, nv):
                sym_a = (a[i, k, b] + a[k, i, b]) * 0.5
                sym_d = (d[i, k, b] + d[k, i, b]) * 0.5
                a[i, k, b] = sym_a
                a[k, i, b] = sym_a
                d[i, k, b] = sym_d
                d[k, i, b] = sym_d
            d_std[b, i] = np.sqrt(d[i, i, b])


def _warm() -> None:
    """Call each kernel once on one row of one joint, at import.

    numba's first call of a kernel with an argument type sets up its dispatch
    (milliseconds in a large process): paid here, not by the first step.
    """
    measurement_cov(np.ones((1, 1, 1)), np.ones(1), np.ones((1, 1, 1)))
    for measured in (True, False):
        a, c, d, q_pp, r = (np.ones((1, 1, 1)) for _ in range(5))
        e, dh, y, raw = (np.zeros((1, 1)) for _ in range(4))
        s = np.zeros((1, 1, 1))
        kalman_step(
            a, c, d, e, dh, y, s, np.zeros(1), raw, q_pp, np.ones(1), r,
            np.array([measured]), 1e-3, np.zeros((1, 1)), np.zeros((1, 1)),
        )  # fmt: skip


_warm()
