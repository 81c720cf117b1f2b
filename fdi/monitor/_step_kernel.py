"""Compiled per-step glue of the diagnosis for B rows (:mod:`fdi.monitor.pipeline`).

The kinematic consistency residual and the samples kept for the next step, in one
call (``w`` the velocity weight)::

    c = (y_q[k] - y_q[k-1]) (1 / dt) - (w y_v[k] + (1 - w) y_v[k-1])    (c - y_v[k] when w = 1)
    y_q[k-1] <- y_q[k] ;  y_v[k-1] <- y_v[k]

the numpy path's floating-point operations in its order, so ``c`` equals the
reference bit for bit (tested).

The observers of one step after the dynamics terms in one call, :func:`observe_step`:
the Kalman observer's step and the momentum observer's (their own kernels,
:mod:`fdi.observers._kalman_kernel` and :mod:`fdi.observers._momentum_kernel`,
called from here), then their outputs copied into the step's records.

The command of one step in one call, :func:`command_step`: the torque the observers
see, ``tau_o = clip(tau_cmd, ±tau_max) - tau_f(v_h) - theta . phi(v_h)`` (the
adaptation's torque by its kernel, :mod:`fdi.monitor._adaptation_kernel`), and the
dynamics terms' held command (a non-finite one holds the last).

The detectors of one step in one call, :func:`detect_step`: at most one each of
the CUSUM, GLR, χ² and threshold detectors (:mod:`fdi.detect._kernels`, called
from here, so their floating-point operations are those of each detector's own
kernel), each writing its statistic into the step's record and its alarms into
the step's alarm log, and returning which of them alarmed (:mod:`fdi.monitor.fused`
gathers the arguments). Compiled with numba on first use and cached on
disk (next to this file, or in the user's cache directory when the package folder
is not writable, or in ``NUMBA_CACHE_DIR``).
"""

from __future__ import annotations

from typing import Any

import numba
import numpy as np

from fdi.detect._kernels import chi2_step, cusum_step, glr_step, threshold_step
from fdi.monitor._adaptation_kernel import adaptation_torque
from fdi.observers._kalman_kernel import kalman_step
from fdi.observers._momentum_kernel import momentum_step

__all__ = ["command_step", "consistency_step", "detect_step", "observe_step"]

_F1, _F2, _F3 = "float64[::1]", "float64[:, ::1]", "float64[:, :, ::1]"
_B3 = "boolean[:, :, ::1]"


@numba.njit(f"void({_F2}, {_F2}, {_F2}, {_F2}, {_F2}, float64, float64, boolean)", cache=True)
def consistency_step(
    c: np.ndarray,
    y_q: np.ndarray,
    y_v: np.ndarray,
    prev_q: np.ndarray,
    prev_v: np.ndarray,
    inv_dt: float,
    w: float,
    first: bool,
) -> None:
    """``c`` ``(B, nv)`` of step ``k`` (left as it is at the first step); keeps the samples."""
    batch, nv = c.shape
    w_prev = 1.0 - w
    for b in range(batch):
        for j in range(nv):
            if not first:
                x = (y_q[b, j] - prev_q[b, j]) * inv_dt
                if w == 1.0:
                    x -= y_v[b, j]
                else:
                    x -= w * y_v[b, j] + w_prev * prev_v[b, j]
                c[b, j] = x
            prev_q[b, j] = y_q[b, j]
            prev_v[b, j] = y_v[b, j]


@numba.njit(
    f"void({_F3}, {_F3}, {_F3}, {_F2}, {_F2}, {_F2}, {_F3}, {_F1}, {_F2}, {_F3}, {_F1}, {_F3}, "
    f"boolean[::1], float64, {_F2}, {_F2}, {_F2}, {_F1}, int64, {_F3}, {_F3}, {_F3}, {_F2})",
    cache=True,
)
def observe_step(  # noqa: PLR0913 (one argument per state array of the two observers)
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
    d_hat: np.ndarray,
    d_std: np.ndarray,
    residual: np.ndarray,
    kdt: np.ndarray,
    i: int,
    out_residual: np.ndarray,
    out_d_hat: np.ndarray,
    out_d_std: np.ndarray,
    out_nis: np.ndarray,
) -> None:
    """The Kalman and momentum observers' step on ``raw_k``, and their outputs recorded.

    ``a`` to ``d_std``: :func:`~fdi.observers._kalman_kernel.kalman_step`'s arguments
    (``d_hat`` its residual); ``residual``, ``kdt``: the momentum observer's
    (:func:`~fdi.observers._momentum_kernel.momentum_step`, on the same ``raw``);
    ``out_*``: the records of ``residual``, ``d_hat``, ``d_std`` ``(n, B, nv)`` and
    ``nis`` ``(n, B)``, of which slot ``i`` receives the step's.
    """
    kalman_step(a, c, d, e, dh, y, s, nis, raw, q_pp, q_dd, r, measured, dt, d_hat, d_std)
    momentum_step(residual, raw, kdt)
    out_residual[i] = residual
    out_d_hat[i] = d_hat
    out_d_std[i] = d_std
    out_nis[i] = nis


@numba.njit(
    f"void({_F2}, {_F2}, {_F2}, {_F2}, boolean, {_F2}, boolean, {_F3}, {_F2}, {_F2}, "
    f"int64[::1], {_F3}, {_F2}, {_F2}, {_F2})",
    cache=True,
)
def command_step(  # noqa: PLR0913 (one argument per array of the command's parts)
    tau_cmd: np.ndarray,
    lo: np.ndarray,
    hi: np.ndarray,
    tau_obs: np.ndarray,
    with_friction: bool,
    friction: np.ndarray,
    adapt: bool,
    theta: np.ndarray,
    v_h: np.ndarray,
    tanh_v: np.ndarray,
    codes: np.ndarray,
    phi: np.ndarray,
    torque: np.ndarray,
    tau: np.ndarray,
    tau_prev: np.ndarray,
) -> None:
    """``tau_obs`` ``(B, nv)`` from the command, and the terms' held torque ``tau``.

    ``tau_o = min(max(tau_cmd, lo), hi)`` (NaN propagates, as numpy's), less
    ``friction`` (``with_friction``) and the adaptation's ``theta . phi(v_h)``
    (``adapt``: :func:`~fdi.monitor._adaptation_kernel.adaptation_torque`'s arguments,
    its result in ``torque``); ``tau = tau_o`` where finite, else ``tau_prev``.
    """
    if adapt:
        adaptation_torque(theta, v_h, tanh_v, codes, phi, torque)
    batch, nv = tau_cmd.shape
    for b in range(batch):
        for j in range(nv):
            x = tau_cmd[b, j]
            # clip(tau_cmd, lo, hi)
            if x == x and x < lo[b, j]:
                x = lo[b, j]
            if x == x and x > hi[b, j]:
                x = hi[b, j]
            if with_friction:
                x -= friction[b, j]  # - tau_f(v_h)
            if adapt:
                x -= torque[b, j]  # - theta . phi(v_h)
            tau_obs[b, j] = x
            tau[b, j] = x if np.isfinite(x) else tau_prev[b, j]


_CUSUM = f"{_F2}, {_F1}, {_F1}, {_F2}, float64, {_F1}, boolean, {_F2}, {_F2}, {_F2}, {_B3}, {_F3}"
_GLR = (
    f"{_F2}, {_F1}, {_F1}, {_F2}, {_F1}, boolean, {_F2}, {_F3}, {_F3}, {_F3}, {_F1}, {_F2}, "
    f"{_B3}, {_F3}"
)
_CHI2 = f"{_F2}, {_F1}, {_F1}, {_F2}, float64, {_F2}, {_F3}, {_F2}, {_B3}, {_F3}"
_THRESHOLD = f"{_F2}, {_F1}, {_F1}, {_F2}, {_F1}, int64, {_F3}, int64[:, ::1], {_F2}, {_B3}, {_F3}"


@numba.njit(
    f"int64(boolean[::1], int64[::1], int64, {_CUSUM}, {_GLR}, {_CHI2}, {_THRESHOLD})",
    cache=True,
)
def detect_step(  # noqa: PLR0913 (one argument per state array of four detectors)
    use: np.ndarray,
    pos: np.ndarray,
    i: int,
    c_x: np.ndarray,
    c_off: np.ndarray,
    c_inv: np.ndarray,
    c_z: np.ndarray,
    c_k: float,
    c_h: np.ndarray,
    c_reset: bool,
    c_up: np.ndarray,
    c_lo: np.ndarray,
    c_stat: np.ndarray,
    c_alarms: np.ndarray,
    c_out: np.ndarray,
    g_x: np.ndarray,
    g_off: np.ndarray,
    g_inv: np.ndarray,
    g_z: np.ndarray,
    g_h: np.ndarray,
    g_reset: bool,
    g_csum: np.ndarray,
    g_ring: np.ndarray,
    g_sums: np.ndarray,
    g_llr: np.ndarray,
    g_inv2n: np.ndarray,
    g_stat: np.ndarray,
    g_alarms: np.ndarray,
    g_out: np.ndarray,
    x_x: np.ndarray,
    x_off: np.ndarray,
    x_inv: np.ndarray,
    x_z: np.ndarray,
    x_h: float,
    x_csum: np.ndarray,
    x_ring: np.ndarray,
    x_stat: np.ndarray,
    x_alarms: np.ndarray,
    x_out: np.ndarray,
    t_x: np.ndarray,
    t_off: np.ndarray,
    t_inv: np.ndarray,
    t_z: np.ndarray,
    t_h: np.ndarray,
    t_hold: int,
    t_ring: np.ndarray,
    t_since: np.ndarray,
    t_stat: np.ndarray,
    t_alarms: np.ndarray,
    t_out: np.ndarray,
) -> int:
    """One step of the CUSUM, GLR, χ² and threshold detectors flagged in ``use`` ``(4,)``.

    Each detector's arguments are those of its kernel in :mod:`fdi.detect._kernels`
    (but the alarms: the whole alarm log ``(n, B, channels)``, of which slot ``i``
    receives the step's), then ``out``, its statistic's record ``(n, B, channels)``,
    of which slot ``i`` receives a copy of the statistic. ``pos`` ``(4,)``:
    the ring positions in that order (the CUSUM's unused), advanced here as each
    detector's Python side advances its own.

    Returns:
        A bit mask: bit ``i`` set when detector ``i`` (in that order) raised an alarm.
    """
    mask = 0
    if use[0]:
        alarms = c_alarms[i]
        cusum_step(c_x, c_off, c_inv, c_z, c_k, c_h, c_reset, c_up, c_lo, c_stat, alarms)
        c_out[i] = c_stat
        if alarms.any():
            mask |= 1
    if use[1]:
        alarms = g_alarms[i]
        pos[1] = glr_step(
            g_x, g_off, g_inv, g_z, g_h, g_reset, g_csum, g_ring, pos[1], g_sums, g_llr,
            g_inv2n, g_stat, alarms,
        )  # fmt: skip
        g_out[i] = g_stat
        if alarms.any():
            mask |= 2
    if use[2]:
        alarms = x_alarms[i]
        chi2_step(x_x, x_off, x_inv, x_z, x_h, x_csum, x_ring, pos[2], x_stat, alarms)
        window = x_ring.shape[0]
        if window > 1:
            pos[2] = (pos[2] + 1) % window
        x_out[i] = x_stat
        if alarms.any():
            mask |= 4
    if use[3]:
        alarms = t_alarms[i]
        threshold_step(t_x, t_off, t_inv, t_z, t_h, t_hold, t_ring, pos[3], t_since, t_stat, alarms)
        debounce = t_ring.shape[0]
        if debounce > 1:
            pos[3] = (pos[3] + 1) % debounce
        t_out[i] = t_stat
        if alarms.any():
            mask |= 8
    return mask


def detect_placeholders() -> tuple[tuple[Any, ...], ...]:
    """The arguments of one absent detector of each kind (one channel, never stepped)."""
    f1, f2, f3 = np.ones(1), np.zeros((1, 1)), np.zeros((1, 1, 1))
    b3 = np.zeros((1, 1, 1), dtype=np.bool_)
    cusum = (f2, f1, f1, f2, 0.5, f1, True, f2, f2, f2, b3, f3)
    glr = (f2, f1, f1, f2, f1, True, f2, np.zeros((2, 1, 1)), f3, f3, f1, f2, b3, f3)
    chi2 = (f2, f1, f1, f2, 1.0, f2, f3, f2, b3, f3)
    threshold = (f2, f1, f1, f2, f1, 0, f3, np.zeros((1, 1), dtype=np.int64), f2, b3, f3)
    return cusum, glr, chi2, threshold


def _warm() -> None:
    """Call the kernels once at import (numba sets up its dispatch on the first call)."""
    z = np.zeros((1, 1))
    consistency_step(z, z.copy(), z.copy(), z.copy(), z.copy(), 1e3, 0.5, False)
    f1, f2 = np.zeros(1), np.zeros((1, 1))
    a, c, d, q_pp, r = (np.ones((1, 1, 1)) for _ in range(5))
    observe_step(
        a, c, d, f2.copy(), f2.copy(), f2.copy(), np.zeros((1, 1, 1)), f1.copy(), f2.copy(),
        q_pp, np.ones(1), r, np.ones(1, dtype=np.bool_), 1e-3, f2.copy(), f2.copy(), f2.copy(),
        np.ones(1), 0, np.zeros((1, 1, 1)), np.zeros((1, 1, 1)), np.zeros((1, 1, 1)), f2.copy(),
    )  # fmt: skip
    one = np.ones((1, 1))
    command_step(
        one, -one, one, f2.copy(), False, f2, True, np.ones((1, 1, 1)), f2, f2,
        np.zeros(1, dtype=np.int64), np.zeros((1, 1, 1)), f2.copy(), f2.copy(), f2.copy(),
    )  # fmt: skip
    cusum, glr, chi2, threshold = detect_placeholders()
    use = np.zeros(4, dtype=np.bool_)
    detect_step(use, np.zeros(4, dtype=np.int64), 0, *cusum, *glr, *chi2, *threshold)


_warm()
