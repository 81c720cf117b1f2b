"""The friction velocity search's cost, with the columns that do not depend on it projected out.

The fit's weighted rows are ``[F | C(v_s, v_st)]``: ``F`` the columns that do not
depend on the velocity scales (the rigid body, viscous and offset columns), ``C``
the Coulomb (and Stribeck) columns, one per joint and kind, each non-zero only on
its joint's rows. With ``B`` an orthonormal basis of ``F``'s span and
``P = I - B B^T`` the projector off it, the plain least-squares residual is (variable
projection)::

    min_x |[F | C] x - b|^2 = min_c |P C c - P b|^2 = |P b|^2 - g^T G^+ g
    G = (P C)^T (P C) = C^T C - K^T K,   K = B^T C,   g = C^T P b

``C^T C`` is block diagonal (joint ``j``'s columns meet only on its rows) and
``K``'s column of joint ``j`` is ``B_j^T c_j`` with ``B_j`` the rows of ``B`` of that
joint, so an evaluation costs one pass over ``B`` per joint's columns: ``N r m``
multiply-adds for ``N`` rows, ``r`` basis vectors and ``m`` (1 or 2) kinds, instead
of projecting ``N x m nv`` dense columns and solving them. Several ``v_s`` at once
share that pass (:meth:`FrictionProjection.residuals`).

``G^+`` keeps the eigen-directions of ``G`` above ``10 m nv eps max diag(C^T C)``:
below, the difference ``C^T C - K^T K`` is round-off (the columns lie in ``F``'s
span to working precision) and they explain nothing the data can resolve.
"""

from __future__ import annotations

import numpy as np

__all__ = ["FrictionProjection"]

#: ``v_s`` values evaluated in one pass over the basis (bounds the work arrays).
_CHUNK = 16


class FrictionProjection:
    """``min_x |[F | C(v_s, v_st)] x - b|^2`` for many ``v_s``, ``F``'s part factored once.

    Args:
        basis: Orthonormal basis ``B`` of the fixed columns' span, ``(n nv, r)``; row
            ``k nv + j`` is joint ``j`` at sample ``k``.
        b: The weighted torques ``b``, ``(n nv,)``, in the same row order.
        v: Joint velocities ``(n, nv)``, rad/s.
        scale: Row weights ``s_j`` (rows of joint ``j`` divided by it), ``(nv,)``.
    """

    def __init__(self, basis: np.ndarray, b: np.ndarray, v: np.ndarray, scale: np.ndarray):
        n, nv = v.shape
        r = basis.shape[1]
        self._v = np.ascontiguousarray(v.T)  # (nv, n)
        self._scale = np.asarray(scale, dtype=np.float64).reshape(nv)
        b_off = b - basis @ (basis.T @ b)  # P b
        self._b_off = np.ascontiguousarray(b_off.reshape(n, nv).T)  # (nv, n)
        self._bb = float(b_off @ b_off)  # |P b|^2
        self._basis = np.ascontiguousarray(basis.reshape(n, nv, r).transpose(1, 0, 2))  # B_j
        self._decay: dict[float, np.ndarray] = {}

    def residuals(self, log_v_s: np.ndarray, v_st: float | None = None) -> np.ndarray:
        """The residual ``min_x |[F | C] x - b|^2`` at each ``v_s = 10^log_v_s``.

        Args:
            log_v_s: ``log10`` of the Coulomb velocity scales, rad/s, any shape.
            v_st: Stribeck velocity, rad/s (Coulomb and Stribeck columns per joint);
                ``None``: Coulomb columns only.

        Returns:
            The residuals, the shape of ``log_v_s``.
        """
        x = np.asarray(log_v_s, dtype=np.float64)
        flat = x.reshape(-1)
        out = np.empty(flat.size)
        for lo in range(0, flat.size, _CHUNK):
            out[lo : lo + _CHUNK] = self._chunk(flat[lo : lo + _CHUNK], v_st)
        return out.reshape(x.shape)

    def _stribeck_decay(self, v_st: float) -> np.ndarray:
        """``exp(-(v / v_st)^2)``, ``(nv, n)``, kept per ``v_st``."""
        if v_st not in self._decay:
            self._decay[v_st] = np.exp(-np.square(self._v / v_st))
        return self._decay[v_st]

    def _chunk(self, log_v_s: np.ndarray, v_st: float | None) -> np.ndarray:
        nv, n = self._v.shape
        k, m = log_v_s.size, 1 if v_st is None else 2
        # joint j's columns on its rows: tanh(v_j / v_s) / s_j [, exp(-(v_j / v_st)^2) tanh / s_j]
        u = np.empty((nv, k, m, n))
        v_s = 10.0**log_v_s
        u[:, :, 0] = np.tanh(self._v[:, None, :] / v_s[None, :, None]) / self._scale[:, None, None]
        if v_st is not None:
            u[:, :, 1] = self._stribeck_decay(v_st)[:, None, :] * u[:, :, 0]
        flat = u.reshape(nv, k * m, n)
        kb = flat @ self._basis  # (nv, k m, r): B_j^T c per joint's column
        g = (flat @ self._b_off[:, :, None])[..., 0]  # (nv, k m): C^T P b
        ctc = u @ u.transpose(0, 1, 3, 2)  # (nv, k, m, m): the blocks of C^T C
        p = nv * m
        # K per v_s with columns in (joint, kind) order: (k, r, nv m)
        kk = kb.reshape(nv, k, m, -1).transpose(1, 3, 0, 2).reshape(k, -1, p)
        gram = -(kk.transpose(0, 2, 1) @ kk)  # -K^T K
        blocks = ctc.transpose(1, 0, 2, 3)  # (k, nv, m, m)
        for j in range(nv):
            gram[:, j * m : (j + 1) * m, j * m : (j + 1) * m] += blocks[:, j]  # + C_j^T C_j
        gv = g.reshape(nv, k, m).transpose(1, 0, 2).reshape(k, p)
        lam, vec = np.linalg.eigh(gram)
        y = np.einsum("kij,ki->kj", vec, gv)  # eigenvector coordinates of g
        diag = np.einsum("kjaa->kja", blocks).reshape(k, p)
        tol = 10.0 * p * np.finfo(float).eps * diag.max(axis=1, initial=0.0)
        keep = lam > tol[:, None]
        # |P b|^2 - g^T G^+ g
        explained = np.sum(np.where(keep, y * y / np.where(keep, lam, 1.0), 0.0), axis=1)
        return self._bb - explained
