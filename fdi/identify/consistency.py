"""Physically consistent link parameters: checks and the log-Cholesky parametrisation.

A link's ``theta = [m, h_x, h_y, h_z, I_xx, I_xy, I_yy, I_xz, I_yz, I_zz]`` (``h =
m c``, ``I`` about the joint-frame origin) is physically consistent when it is
the inertia of some mass distribution: ``m > 0`` and the rotational inertia about
the centre of mass ``I_c = I - m (|c|^2 1 - c c^T)`` has eigenvalues ``l_i > 0``
with ``l_i + l_j >= l_k`` (the triangle inequalities). Equivalently (Wensing et
al., 2017) the pseudo-inertia is positive definite::

    J = [[Sigma, h], [h^T, m]],   Sigma = tr(I) / 2 * 1 - I

The log-Cholesky parametrisation (Rucker and Wensing, 2022) writes
``J = U U^T`` with ``U = e^alpha [[e^d1, s12, s13, t1], [0, e^d2, s23, t2],
[0, 0, e^d3, t3], [0, 0, 0, 1]]``; every real ``xi = (alpha, d1, d2, d3, s12,
s23, s13, t1, t2, t3)`` gives a consistent link and every consistent link has
one ``xi``, so a fit over ``xi`` cannot leave the physical set.
"""

from __future__ import annotations

import numpy as np

__all__ = ["check_link", "from_log_cholesky", "log_cholesky_jacobian", "to_log_cholesky"]

# Pinocchio's order of the rotational inertia: I_xx, I_xy, I_yy, I_xz, I_yz, I_zz
_SYM = ((0, 0), (0, 1), (1, 1), (0, 2), (1, 2), (2, 2))
#: Smallest eigenvalue of a prior's pseudo-inertia, relative to its largest, before its logarithm.
_PD_FLOOR = 1e-9


def _inertia(theta: np.ndarray) -> np.ndarray:
    out = np.empty((3, 3))
    for value, (i, j) in zip(theta[4:10], _SYM, strict=True):
        out[i, j] = out[j, i] = value
    return out


def _pseudo_inertia(theta: np.ndarray) -> np.ndarray:
    inertia = _inertia(theta)
    j = np.empty((4, 4))
    # Sigma = tr(I) / 2 * 1 - I
    j[:3, :3] = 0.5 * np.trace(inertia) * np.eye(3) - inertia
    j[:3, 3] = j[3, :3] = theta[1:4]
    j[3, 3] = theta[0]
    return j


def check_link(theta: np.ndarray) -> str:
    """Why ``theta`` is not physically consistent, or ``""`` when it is."""
    m = float(theta[0])
    if not np.all(np.isfinite(theta)):
        return "a parameter is not finite"
    if not m > 0:
        return f"mass {m:.6g} kg is not > 0"
    c = np.asarray(theta[1:4]) / m
    # I_c = I - m (|c|^2 1 - c c^T)
    i_c = _inertia(theta) - m * (float(c @ c) * np.eye(3) - np.outer(c, c))
    lam = np.linalg.eigvalsh(i_c)
    tol = 1e-12 * max(1.0, float(np.abs(lam).max()))
    if lam[0] <= 0:
        return f"the inertia about the centre of mass has eigenvalue {lam[0]:.6g} kg m^2 <= 0"
    if lam[0] + lam[1] < lam[2] - tol:
        return (
            f"the principal inertias {lam[0]:.6g}, {lam[1]:.6g}, {lam[2]:.6g} kg m^2 break the "
            "triangle inequality l1 + l2 >= l3"
        )
    return ""


def to_log_cholesky(theta: np.ndarray) -> np.ndarray:
    """The ``xi`` of a link (a prior on the boundary is first nudged inside the physical set)."""
    j = _pseudo_inertia(np.asarray(theta, dtype=np.float64))
    lam, vec = np.linalg.eigh(j)
    floor = _PD_FLOOR * max(float(lam[-1]), 1e-12)
    if lam[0] < floor:
        j = (vec * np.maximum(lam, floor)) @ vec.T
    # J = U U^T with U upper triangular: flip to a lower Cholesky factor and back
    flip = np.eye(4)[::-1]
    u = flip @ np.linalg.cholesky(flip @ j @ flip) @ flip
    alpha = np.log(u[3, 3])
    un = u / u[3, 3]
    return np.array(
        [
            alpha,
            np.log(un[0, 0]),
            np.log(un[1, 1]),
            np.log(un[2, 2]),
            un[0, 1],
            un[1, 2],
            un[0, 2],
            un[0, 3],
            un[1, 3],
            un[2, 3],
        ]
    )


def _factor(xi: np.ndarray) -> np.ndarray:
    alpha, d1, d2, d3, s12, s23, s13, t1, t2, t3 = (float(x) for x in xi)
    return np.exp(alpha) * np.array(
        [
            [np.exp(d1), s12, s13, t1],
            [0.0, np.exp(d2), s23, t2],
            [0.0, 0.0, np.exp(d3), t3],
            [0.0, 0.0, 0.0, 1.0],
        ]
    )


def _theta_of(j: np.ndarray) -> np.ndarray:
    """``theta`` of a pseudo-inertia (a linear map)."""
    # I = tr(Sigma) 1 - Sigma, Sigma = J[:3, :3]
    tr = j[0, 0] + j[1, 1] + j[2, 2]
    return np.array(
        [
            j[3, 3],
            j[0, 3],
            j[1, 3],
            j[2, 3],
            tr - j[0, 0],
            -j[0, 1],
            tr - j[1, 1],
            -j[0, 2],
            -j[1, 2],
            tr - j[2, 2],
        ]
    )


# Entry of U each of d1..d3, s12, s23, s13, t1..t3 sits at (xi[1:] in order)
_ENTRIES = ((0, 0), (1, 1), (2, 2), (0, 1), (1, 2), (0, 2), (0, 3), (1, 3), (2, 3))


def from_log_cholesky(xi: np.ndarray) -> np.ndarray:
    """The ``theta`` of a link's ``xi`` (always physically consistent)."""
    u = _factor(xi)
    return _theta_of(u @ u.T)


def log_cholesky_jacobian(xi: np.ndarray) -> np.ndarray:
    """``d theta / d xi`` at ``xi``, ``(10, 10)``: ``dJ = dU U^T + U dU^T``."""
    u = _factor(xi)
    out = np.empty((10, 10))
    out[:, 0] = 2.0 * _theta_of(u @ u.T)  # U = e^alpha U_1: J scales as e^(2 alpha)
    for k, (i, c) in enumerate(_ENTRIES):
        du = np.zeros((4, 4))
        # the diagonal entries are e^alpha e^d, so their derivative is the entry itself
        du[i, c] = u[i, c] if k < 3 else float(np.exp(xi[0]))
        dj = du @ u.T
        out[:, k + 1] = _theta_of(dj + dj.T)
    return out
