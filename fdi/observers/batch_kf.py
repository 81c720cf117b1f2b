"""A linear Kalman filter vectorised over a batch of independent rows.

It runs filterpy's ``KalmanFilter`` equations on every row at once, with the
model matrices shared by the batch and the noise covariances shared or per
row::

    predict:  x = F x + B u ;  P = F P F^T + Q
    update:   y = z - H x ;  S = H P H^T + R ;  K = P H^T S^-1
              x = x + K y ;  P = (I - K H) P (I - K H)^T + K R K^T     (Joseph form, as filterpy)
              nis = y^T S^-1 y                  (normalised innovation squared)

The covariance is symmetrised after each step. Rows whose measurement is
masked out skip the update: they keep the prediction, and their ``y`` and
``nis`` are NaN. Products of small per-row matrices are written as sums of
broadcast products over the inner dimension, much faster than ``np.matmul``
on stacks of small matrices.
"""

from __future__ import annotations

import numpy as np

from fdi.observers._batched import bmm, bmv, inv, symmetrise

__all__ = ["BatchKalmanFilter"]


class BatchKalmanFilter:
    """filterpy's ``KalmanFilter`` over a batch (see the module docstring).

    Args:
        F: State transition, (n, n).
        H: Measurement matrix, (m, n).
        B: Control matrix, (n, p), or ``None`` for no input.
        Q: Process noise, (n, n) shared or (batch, n, n) per row.

    Attributes:
        x: Posterior (after :meth:`update`) or prior (after :meth:`predict`) states, (batch, n).
        P: Their covariances, (batch, n, n).
        y: Innovations of the last update, (batch, m).
        S: Innovation covariances, (batch, m, m).
        SI: Their inverses, (batch, m, m).
        K: Kalman gains, (batch, n, m).
        nis: Normalised innovations squared ``y^T S^-1 y``, (batch,).
    """

    def __init__(
        self,
        F: np.ndarray,
        H: np.ndarray,
        B: np.ndarray | None = None,
        Q: np.ndarray | None = None,
    ) -> None:
        self.F = np.array(F, dtype=np.float64)
        self.H = np.array(H, dtype=np.float64)
        n = self.F.shape[0]
        if self.F.shape != (n, n) or self.H.ndim != 2 or self.H.shape[1] != n:
            raise ValueError(
                f"F must be square (n, n) and H (m, n); got F {self.F.shape}, H {self.H.shape}"
            )
        self.B = None if B is None else np.array(B, dtype=np.float64)
        if self.B is not None and (self.B.ndim != 2 or self.B.shape[0] != n):
            raise ValueError(f"B must be (n, p) with n = {n}, got {self.B.shape}")
        self.Q = np.zeros((n, n)) if Q is None else np.array(Q, dtype=np.float64)
        self.dim_x, self.dim_z = n, self.H.shape[0]
        self._ft, self._ht = self.F.T.copy(), self.H.T.copy()
        self._bt = None if self.B is None else self.B.T.copy()
        self._eye = np.eye(n)
        self.reset(np.zeros((1, n)), np.eye(n))

    @property
    def batch(self) -> int:
        """Number of rows."""
        return int(self.x.shape[0])

    def reset(self, x0: np.ndarray, P0: np.ndarray) -> None:
        """Set the states ``x0`` (batch, n) and covariances ``P0`` ((n, n) or (batch, n, n))."""
        x0 = np.array(x0, dtype=np.float64)
        n, m = self.dim_x, self.dim_z
        if x0.ndim != 2 or x0.shape[1] != n:
            raise ValueError(f"x0 must be (batch, {n}), got {x0.shape}")
        b = x0.shape[0]
        self.x = x0
        self.P = np.array(np.broadcast_to(P0, (b, n, n)), dtype=np.float64)
        self.y = np.zeros((b, m))
        self.S = np.zeros((b, m, m))
        self.SI = np.zeros((b, m, m))
        self.K = np.zeros((b, n, m))
        self.nis = np.zeros(b)

    def predict(self, u: np.ndarray | None = None, Q: np.ndarray | None = None) -> None:
        """``x = F x + B u``, ``P = F P F^T + Q``; ``u`` (batch, p); ``Q`` replaces ``self.Q``."""
        b, n = self.x.shape
        # x = F x + B u
        x = self.x @ self._ft
        if u is not None and self._bt is not None:
            x += u @ self._bt
        # P = F P F^T + Q, as (F (P F^T)^T)^T with shared 2-D products
        pft = (self.P.reshape(b * n, n) @ self._ft).reshape(b, n, n)
        fpft = (pft.transpose(0, 2, 1).reshape(b * n, n) @ self._ft).reshape(b, n, n)
        P = fpft.transpose(0, 2, 1) + (self.Q if Q is None else Q)
        symmetrise(P)
        self.x, self.P = x, P

    def update(self, z: np.ndarray, R: np.ndarray, mask: np.ndarray | None = None) -> None:
        """Correct with measurements ``z`` (batch, m) of covariance ``R`` ((m, m) or (batch, m, m)).

        Args:
            z: Measurements.
            R: Measurement noise covariance.
            mask: Rows to update, (batch,) bool; the others keep the prediction.
        """
        b, n = self.x.shape
        m = self.dim_z
        x_prior, p_prior = self.x, self.P
        # y = z - H x
        y = z - x_prior @ self._ht
        # S = H P H^T + R
        pht = (p_prior.reshape(b * n, n) @ self._ht).reshape(b, n, m)
        hpht = (pht.transpose(0, 2, 1).reshape(b * m, n) @ self._ht).reshape(b, m, m)
        S = hpht.transpose(0, 2, 1) + R
        SI = inv(S)
        # K = P H^T S^-1
        K = bmm(pht, SI)
        # x = x + K y
        x = x_prior + bmv(K, y)
        # P = (I - K H) P (I - K H)^T + K R K^T
        i_kh = self._eye - (K.reshape(b * n, m) @ self.H).reshape(b, n, n)
        P = bmm(bmm(i_kh, p_prior), i_kh.transpose(0, 2, 1))
        kt = K.transpose(0, 2, 1)
        P += bmm(bmm(K, np.broadcast_to(R, (b, m, m))), kt)
        symmetrise(P)
        # nis = y^T S^-1 y
        nis = np.einsum("bi,bi->b", y, bmv(SI, y))
        if mask is not None and not mask.all():
            skip = ~mask
            x[skip] = x_prior[skip]
            P[skip] = p_prior[skip]
            y[skip] = np.nan
            nis[skip] = np.nan
        self.x, self.P, self.y, self.S, self.SI, self.K, self.nis = x, P, y, S, SI, K, nis
