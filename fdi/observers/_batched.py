"""Row-wise linear algebra on batch-last stacks of small matrices, (i, j, B).

``np.matmul`` on stacks of small matrices costs about 0.15 us per matrix; a sum
of broadcast products over the inner dimension costs a few elementwise passes
over the whole stack instead. In the batch-last layout each matrix entry is a
contiguous row over the batch, so those passes run at full speed (about five
times faster than on (B, 2, 2) stacks).
"""

from __future__ import annotations

import numpy as np

__all__ = ["inv_last", "mm_last", "mv_last", "symmetrise_last"]


def mm_last(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Row-wise matrix product of batch-last stacks (i, j, B) and (j, k, B)."""
    out = a[:, 0, None, :] * b[None, 0, :, :]
    for j in range(1, a.shape[1]):
        out += a[:, j, None, :] * b[None, j, :, :]
    return out


def mv_last(a: np.ndarray, x: np.ndarray) -> np.ndarray:
    """Row-wise matrix-vector product of a batch-last stack (i, j, B) and vectors (j, B)."""
    out = a[:, 0, :] * x[0]
    for j in range(1, a.shape[1]):
        out += a[:, j, :] * x[j]
    return out


def inv_last(s: np.ndarray) -> np.ndarray:
    """Row-wise inverse of a batch-last stack (m, m, B) (closed form for m <= 2)."""
    m = s.shape[0]
    if m == 1:
        return 1.0 / s
    if m == 2:
        inv_det = 1.0 / (s[0, 0] * s[1, 1] - s[0, 1] * s[1, 0])
        out = np.empty_like(s)
        np.multiply(s[1, 1], inv_det, out=out[0, 0])
        np.multiply(s[0, 1], -inv_det, out=out[0, 1])
        np.multiply(s[1, 0], -inv_det, out=out[1, 0])
        np.multiply(s[0, 0], inv_det, out=out[1, 1])
        return out
    return np.ascontiguousarray(np.linalg.inv(s.transpose(2, 0, 1)).transpose(1, 2, 0))


def symmetrise_last(p: np.ndarray) -> None:
    """In place, row-wise ``P = (P + P^T) / 2`` of a batch-last stack (n, n, B)."""
    p += p.transpose(1, 0, 2)
    p *= 0.5
