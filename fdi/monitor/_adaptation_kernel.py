"""Compiled step of the model adaptation for B rows (:mod:`fdi.monitor.adaptation`).

The same equations as :class:`fdi.monitor.adaptation.ModelAdaptation`, per row and
joint, on its own arrays, in place (``m`` terms, ``λ`` the forgetting factor)::

    torque:  phi = [1, v_h, tanh_v] (the chosen terms) ;  tau_a = theta . phi
    update:  phi_f = phi_f + K dt (phi - phi_f)
             pf = P phi_f ;  s = λ + phi_f' pf ;  g = pf / s ;  e = -r (0 where r is NaN)
             theta = theta + g e ;  P = P - g pf' ;  P = P / λ while trace P <= trace P_0

Every sum runs over its index in increasing order, as the numpy path sums (term by
term, not ``einsum``, whose order depends on the CPU's vector instructions), and
the Coulomb column ``tanh_v`` is numpy's, taken before the kernel with its reversal
gate (``tanh(v_h / v_s)``, 0 on a joint not yet reversed:
:meth:`~fdi.monitor.adaptation.ModelAdaptation.coulomb_regressor`, the one the
reference calls): the kernels repeat the numpy path's
floating-point operations, and the estimate, ``P`` and the torque equal the
reference bit for bit (tested). A frozen row keeps its ``theta`` and ``P`` (its
``phi_f`` moves on, as in the reference). Compiled with numba on first use and
cached on disk (next to this file, or in the user's cache directory when the
package folder is not writable, or in ``NUMBA_CACHE_DIR``).
"""

from __future__ import annotations

import math

import numba
import numpy as np

__all__ = ["COULOMB", "OFFSET", "VISCOUS", "adaptation_torque", "adaptation_update", "hold_update"]

#: Codes of the regressor terms, as the kernels take them.
OFFSET, VISCOUS, COULOMB = 0, 1, 2

# Signatures given, so that importing this module compiles (or loads from the cache) every
# kernel before the first step: C-contiguous float64 arrays, rows first.
_F2, _F3, _F4 = "float64[:, ::1]", "float64[:, :, ::1]", "float64[:, :, :, ::1]"


@numba.njit(f"void({_F3}, {_F2}, {_F2}, int64[::1], {_F3}, {_F2})", cache=True)
def adaptation_torque(
    theta: np.ndarray,
    v_h: np.ndarray,
    tanh_v: np.ndarray,
    codes: np.ndarray,
    phi: np.ndarray,
    out: np.ndarray,
) -> None:
    """``out = theta . phi(v_h)`` ``(B, nv)``, N·m; fills ``phi (B, nv, m)`` for the update.

    ``tanh_v`` is the Coulomb column, ``tanh(v_h / v_s)`` or 0 on a joint not yet reversed
    (:meth:`~fdi.monitor.adaptation.ModelAdaptation.coulomb_regressor`; read only when a
    term is the Coulomb one).
    """
    batch, nv, m = theta.shape
    for b in range(batch):
        for j in range(nv):
            acc = 0.0
            for i in range(m):
                code = codes[i]
                if code == OFFSET:
                    x = 1.0
                elif code == VISCOUS:
                    x = v_h[b, j]
                else:
                    x = tanh_v[b, j]
                phi[b, j, i] = x
                # theta . phi, summed in increasing term order
                acc = theta[b, j, i] * x if i == 0 else acc + theta[b, j, i] * x
            out[b, j] = acc


@numba.njit(
    f"void({_F3}, {_F4}, {_F3}, {_F3}, {_F2}, boolean[::1], float64, float64, {_F2}, {_F2})",
    cache=True,
)
def adaptation_update(
    theta: np.ndarray,
    p: np.ndarray,
    phi: np.ndarray,
    phi_f: np.ndarray,
    residual: np.ndarray,
    frozen: np.ndarray,
    kdt: float,
    lam: float,
    trace0: np.ndarray,
    scratch: np.ndarray,
) -> None:
    """One RLS step on the momentum residual ``(B, nv)``, in place; ``scratch`` ``(2, m)``."""
    batch, nv, m = theta.shape
    pf, g = scratch[0], scratch[1]
    for b in range(batch):
        for j in range(nv):
            # phi_f = phi_f + K dt (phi - phi_f)
            for i in range(m):
                phi_f[b, j, i] += kdt * (phi[b, j, i] - phi_f[b, j, i])
            if frozen[b]:
                continue
            # pf = P phi_f ;  s = λ + phi_f' pf
            quad = 0.0
            for k in range(m):
                acc = p[b, j, k, 0] * phi_f[b, j, 0]
                for i in range(1, m):
                    acc += p[b, j, k, i] * phi_f[b, j, i]
                pf[k] = acc
                quad = phi_f[b, j, k] * acc if k == 0 else quad + phi_f[b, j, k] * acc
            s = lam + quad
            r = residual[b, j]
            e = -r if math.isfinite(r) else 0.0  # e = -r
            for k in range(m):
                g[k] = pf[k] / s
                theta[b, j, k] += g[k] * e
            # P = P - g pf' ;  P = P / λ while trace P <= trace P_0
            trace = 0.0
            for k in range(m):
                for i in range(m):
                    p[b, j, k, i] -= g[k] * pf[i]
                trace = p[b, j, k, k] if k == 0 else trace + p[b, j, k, k]
            if trace <= trace0[b, j]:
                for k in range(m):
                    for i in range(m):
                        p[b, j, k, i] /= lam


@numba.njit(
    "void(boolean[::1], float64[::1], float64[::1], boolean[::1], float64, float64, float64, "
    "boolean[::1])",
    cache=True,
)
def hold_update(
    is_open: np.ndarray,
    start: np.ndarray,
    last: np.ndarray,
    trigger: np.ndarray,
    t: float,
    gap: float,
    hold: float,
    frozen: np.ndarray,
) -> None:
    """:meth:`fdi.monitor.adaptation.ExcursionHold.update` per row, in place; fills ``frozen``."""
    for b in range(is_open.size):
        # an excursion ends after gap s without a trigger; a trigger opens or extends one
        was_open = is_open[b] and t - last[b] <= gap + 1e-12
        if trigger[b]:
            if not was_open:
                start[b] = t
            last[b] = t
            was_open = True
        is_open[b] = was_open
        frozen[b] = was_open and t - start[b] < hold


def _warm() -> None:
    """Call each kernel once on one row and joint, at import.

    numba's first call of a kernel sets up its dispatch (milliseconds in a large
    process): paid here, not by the first step.
    """
    theta, phi, phi_f = (np.zeros((1, 1, 3)) for _ in range(3))
    zeros = np.zeros((1, 1))
    adaptation_torque(theta, zeros, zeros, np.arange(3), phi, zeros)
    p = np.ones((1, 1, 3, 3))
    adaptation_update(
        theta, p, phi, phi_f, np.zeros((1, 1)), np.zeros(1, dtype=np.bool_), 0.1, 0.99,
        np.ones((1, 1)), np.zeros((2, 3)),
    )  # fmt: skip
    flags = np.zeros(1, dtype=np.bool_)
    hold_update(flags, np.zeros(1), np.zeros(1), flags.copy(), 0.0, 0.05, 0.5, flags.copy())


_warm()
