"""The regular diagnosis step for B rows in three compiled calls around Pinocchio.

A regular step ``k > 0`` of :class:`~fdi.monitor.pipeline.BatchDiagnosis`
(:mod:`fdi.monitor.regular` gathers the arguments) runs, per row and joint::

    intake_step:   v_h <- y_v where finite ;  q_k, v_k held ;  a_{k-1} = (v_k - v_{k-1}) (1 / dt)
    (Pinocchio)    RNEA(q_{k-1}, v_{k-1}, a_{k-1}) ;  M(q_k) every mass_every steps
    measure_step:  raw_k = RNEA - tau_{k-1} ;  R = M diag(s_v²) M^T when M(q_k) is new
                   the Kalman and momentum observers ;  their outputs recorded (slot i)
                   r <- r - c_f,  c_f <- c_f + K dt (b - c_f)     (re-based on joint offsets)
                   frozen = hold(alarm_primary | excursion, t) | isolated ;  RLS update on r
                   excursion = any_j |r_j - offset_j| scale_j^-1 > hold_level
                   c = (y_q[k] - y_q[k-1]) (1 / dt) - (w y_v[k] + (1 - w) y_v[k-1])
                   the detectors' inputs, the detectors (slot i) ;  alarm_primary
    command_step:  tau_o = clip(tau_cmd, ±tau_max) - tau_f(v_h) - theta . phi(v_h) ;  tau_k held
                   the isolator's history: y_q, y_v, tau_cmd, r, nis of step k

Each part is the kernel that the per-part path calls
(:mod:`fdi.observers._terms_kernel`, :mod:`fdi.observers._kalman_kernel`,
:mod:`fdi.observers._momentum_kernel`, :mod:`fdi.monitor._adaptation_kernel`,
:mod:`fdi.monitor._step_kernel`), or the numpy expression it replaces written out
with the same floating-point operations in the same order, on the same state: the
results equal one call per part bit for bit (tested). Compiled with numba on first
use and cached on disk (next to this file, or in the user's cache directory when
the package folder is not writable, or in ``NUMBA_CACHE_DIR``).
"""

from __future__ import annotations

import math
from collections.abc import Callable
from typing import Any

import numba
import numpy as np
from numba.core import cgutils, types
from numba.extending import intrinsic

from fdi.monitor._adaptation_kernel import adaptation_update, hold_update
from fdi.monitor._step_kernel import (
    command_step,
    consistency_step,
    detect_placeholders,
    detect_step,
    observe_step,
)
from fdi.observers._kalman_kernel import measurement_cov
from fdi.observers._terms_kernel import measure_step as terms_step

__all__ = [
    "COMMAND",
    "CONSISTENCY",
    "CONSTANTS",
    "D_HAT",
    "D_STD",
    "MEASURE",
    "NIS",
    "RESIDUAL",
    "command_record_step",
    "detect_placeholders",
    "intake_step",
    "measure_step",
]

#: Codes of the outputs a detector's input buffer is filled from, in its column order.
RESIDUAL, D_HAT, D_STD, CONSISTENCY, NIS = 0, 1, 2, 3, 4

_F1, _F2, _F3, _F4 = (
    "float64[::1]",
    "float64[:, ::1]",
    "float64[:, :, ::1]",
    "float64[:, :, :, ::1]",
)
_B1, _B3, _I1 = "boolean[::1]", "boolean[:, :, ::1]", "int64[::1]"

#: The arrays :func:`measure_step` reads from its table, in order: ``kind name`` (``f``
#: float64, ``b`` boolean, ``i`` int64; the digit: dimensions, C-contiguous).
MEASURE = (
    # the terms and the Kalman observer (its step's arguments), the momentum observer
    "f2 raw", "b1 measured", "f3 mass", "f3 a", "f3 c", "f3 d", "f2 e", "f2 dh", "f2 y",
    "f3 s", "f1 nis", "f3 q_pp", "f1 q_dd", "f3 r", "f1 var_v", "f2 d_hat", "f2 d_std",
    "f2 momentum", "f1 kdt",
    # the records of residual, d_hat, d_std (n, B, nv) and nis (n, B)
    "f3 out_residual", "f3 out_d_hat", "f3 out_d_std", "f2 out_nis",
    # the re-basing, the adaptation and its hold, the excursion test
    "f2 c_f", "f2 offset", "f3 theta", "f4 p", "f3 phi", "f3 phi_f", "f2 trace0",
    "f2 scratch", "b1 open", "f1 start", "f1 last", "b1 trigger", "b1 held", "b1 frozen",
    "b1 primary_alarm", "b1 excursion", "b1 isolated", "f1 z_offset", "f1 z_inv",
    # the consistency residual's record and last samples; the detectors' inputs
    "f3 consistency", "f2 prev_q", "f2 prev_v", "f2 buf_a", "i1 codes_a", "f2 buf_b",
    "i1 codes_b", "b3 primary_log", "b1 use", "i1 pos",
    # the CUSUM, GLR, chi2 and threshold detectors (detect_step's arrays, in its order)
    "f2 c_x", "f1 c_off", "f1 c_inv", "f2 c_z", "f1 c_h", "f2 c_up", "f2 c_lo", "f2 c_stat",
    "b3 c_alarms", "f3 c_out",
    "f2 g_x", "f1 g_off", "f1 g_inv", "f2 g_z", "f1 g_h", "f2 g_csum", "f3 g_ring",
    "f3 g_sums", "f3 g_llr", "f1 g_inv2n", "f2 g_stat", "b3 g_alarms", "f3 g_out",
    "f2 x_x", "f1 x_off", "f1 x_inv", "f2 x_z", "f2 x_csum", "f3 x_ring", "f2 x_stat",
    "b3 x_alarms", "f3 x_out",
    "f2 t_x", "f1 t_off", "f1 t_inv", "f2 t_z", "f1 t_h", "f3 t_ring", "i2 t_since",
    "f2 t_stat", "b3 t_alarms", "f3 t_out",
    # the normalisation: v_h, its state (MotionScale), s(t), the residual before it
    "f2 v_h", "f2 v_prev", "f2 v_f", "f2 a_f", "f2 cv2", "f2 ca2", "f2 scale", "f2 r_iso",
)  # fmt: skip

#: The numbers :func:`measure_step` reads from its constants, in order.
CONSTANTS = (
    "dt", "inv_dt", "w", "rebase_kdt", "adapt", "adapt_kdt", "lam", "gap", "hold",
    "z_test", "z_level", "c_k", "c_reset", "g_reset", "x_h", "t_hold", "normalise",
    "scale_inv_dt", "scale_kdt",
)  # fmt: skip

#: The arrays :func:`command_record_step` reads from its table, in order.
COMMAND = (
    "f2 lo", "f2 hi", "f2 tau_obs", "f3 theta", "f2 v_h", "i1 codes", "f3 phi", "f2 torque",
    "f3 h_q", "f3 h_v", "f3 h_tau", "f3 h_r", "f2 h_nis", "f3 residual", "f2 nis",
)  # fmt: skip


def _pointer_typing(typingctx: Any, address: Any) -> tuple[Any, Callable[..., Any]]:  # noqa: ARG001
    """The address ``int64`` as a ``void *`` (numba's typing and code of :func:`_pointer`)."""

    def codegen(context: Any, builder: Any, signature: Any, args: Any) -> Any:  # noqa: ARG001
        return builder.inttoptr(args[0], cgutils.voidptr_t)

    return types.voidptr(types.int64), codegen


#: ``_pointer(address)``: an ``int64`` data address as a ``void *``, inside a kernel.
_pointer: Any = intrinsic(_pointer_typing)


# A table row: the array's data address, then its shape (rows of fewer dimensions pad with 0).
@numba.njit(inline="always")
def _f1(tab: np.ndarray, k: int) -> np.ndarray:
    return numba.carray(_pointer(tab[k, 0]), (tab[k, 1],), np.float64)


@numba.njit(inline="always")
def _f2(tab: np.ndarray, k: int) -> np.ndarray:
    return numba.carray(_pointer(tab[k, 0]), (tab[k, 1], tab[k, 2]), np.float64)


@numba.njit(inline="always")
def _f3(tab: np.ndarray, k: int) -> np.ndarray:
    return numba.carray(_pointer(tab[k, 0]), (tab[k, 1], tab[k, 2], tab[k, 3]), np.float64)


@numba.njit(inline="always")
def _f4(tab: np.ndarray, k: int) -> np.ndarray:
    shape = (tab[k, 1], tab[k, 2], tab[k, 3], tab[k, 4])
    return numba.carray(_pointer(tab[k, 0]), shape, np.float64)


@numba.njit(inline="always")
def _b1(tab: np.ndarray, k: int) -> np.ndarray:
    return numba.carray(_pointer(tab[k, 0]), (tab[k, 1],), np.bool_)


@numba.njit(inline="always")
def _b3(tab: np.ndarray, k: int) -> np.ndarray:
    return numba.carray(_pointer(tab[k, 0]), (tab[k, 1], tab[k, 2], tab[k, 3]), np.bool_)


@numba.njit(inline="always")
def _i1(tab: np.ndarray, k: int) -> np.ndarray:
    return numba.carray(_pointer(tab[k, 0]), (tab[k, 1],), np.int64)


@numba.njit(inline="always")
def _i2(tab: np.ndarray, k: int) -> np.ndarray:
    return numba.carray(_pointer(tab[k, 0]), (tab[k, 1], tab[k, 2]), np.int64)


@numba.njit(
    f"void({_F2}, {_F2}, boolean, {_F2}, {_F2}, {_F2}, {_F2}, {_F2}, {_F2}, {_B1}, float64)",
    cache=True,
)
def intake_step(
    y_q: np.ndarray,
    y_v: np.ndarray,
    hold_v: bool,
    v_held: np.ndarray,
    q: np.ndarray,
    v: np.ndarray,
    q0: np.ndarray,
    v0: np.ndarray,
    acc: np.ndarray,
    measured: np.ndarray,
    inv_dt: float,
) -> None:
    """``v_h`` (``hold_v``) and the terms' intake of step ``k > 0`` (before RNEA), in place.

    ``v_h`` takes each finite ``y_v``; then :func:`~fdi.observers._terms_kernel.measure_step`
    on the terms' buffers (``q``, ``v`` step ``k``'s, ``q0``, ``v0`` step ``k - 1``'s).
    """
    if hold_v:
        batch, nv = y_v.shape
        for b in range(batch):
            for j in range(nv):
                x = y_v[b, j]
                if math.isfinite(x):
                    v_held[b, j] = x
    terms_step(y_q, y_v, q, v, q0, v0, measured, acc, inv_dt, False)


@numba.njit(cache=True)
def _fill(
    buf: np.ndarray,
    codes: np.ndarray,
    i: int,
    residual: np.ndarray,
    d_hat: np.ndarray,
    d_std: np.ndarray,
    consistency: np.ndarray,
    nis: np.ndarray,
) -> None:
    """A detector input ``buf (B, channels)``: slot ``i`` of the outputs ``codes`` names."""
    batch, nv = residual.shape[1], residual.shape[2]
    col = 0
    for code in codes:
        if code == NIS:
            for b in range(batch):
                buf[b, col] = nis[i, b]
            col += 1
            continue
        src = residual
        if code == D_HAT:
            src = d_hat
        elif code == D_STD:
            src = d_std
        elif code == CONSISTENCY:
            src = consistency
        for b in range(batch):
            for j in range(nv):
                buf[b, col + j] = src[i, b, j]
        col += nv


@numba.njit(
    f"int64(int64[:, ::1], {_F1}, {_F2}, {_F2}, {_F2}, {_F2}, int64, float64, boolean, boolean, "
    "boolean, boolean)",
    cache=True,
)
def measure_step(  # noqa: PLR0915 (the step's parts in order)
    tab: np.ndarray,
    const: np.ndarray,
    rnea: np.ndarray,
    tau: np.ndarray,
    y_q: np.ndarray,
    y_v: np.ndarray,
    i: int,
    t: float,
    mass_due: bool,
    rebased: bool,
    watch: bool,
    track_primary: bool,
) -> int:
    """Step ``k > 0`` after RNEA, up to the detectors' alarms (the module docstring's lines).

    Args:
        tab: The arrays of :data:`MEASURE`, a row each: data address, then shape. The
            caller keeps them alive, unmoved, while the table is in use.
        const: The numbers of :data:`CONSTANTS`.
        rnea: Pinocchio's ``RNEA(q_{k-1}, v_{k-1}, a_{k-1})`` ``(B, nv)``, N·m.
        tau: The terms' held ``tau_{k-1}`` ``(B, nv)``, N·m.
        y_q: Step ``k``'s measured positions ``(B, nv)``, rad (NaN: lost).
        y_v: Its velocities ``(B, nv)``, rad/s.
        i: The records' slot of the step.
        t: The step's time, s.
        mass_due: ``M(q_k)`` is new: ``R`` from it first.
        rebased: Take the re-basing's filtered offset ``c_f`` off the recorded residual.
        watch: The detectors watch this step.
        track_primary: ``primary_alarm`` from the primary detector's alarms of the step.

    Returns:
        :func:`~fdi.monitor._step_kernel.detect_step`'s mask (0 when not watching).
    """
    raw, measured, mass = _f2(tab, 0), _b1(tab, 1), _f3(tab, 2)
    a, c, d, e, dh, y = _f3(tab, 3), _f3(tab, 4), _f3(tab, 5), _f2(tab, 6), _f2(tab, 7), _f2(tab, 8)
    s, nis, q_pp, q_dd, r = _f3(tab, 9), _f1(tab, 10), _f3(tab, 11), _f1(tab, 12), _f3(tab, 13)
    var_v, d_hat, d_std, momentum, kdt = (
        _f1(tab, 14),
        _f2(tab, 15),
        _f2(tab, 16),
        _f2(tab, 17),
        _f1(tab, 18),
    )
    out_r, out_dh, out_ds, out_nis = _f3(tab, 19), _f3(tab, 20), _f3(tab, 21), _f2(tab, 22)
    dt, inv_dt, w = const[0], const[1], const[2]
    batch, nv = raw.shape
    # raw_k = RNEA(q_{k-1}, v_{k-1}, a_{k-1}) - tau_{k-1}
    for b in range(batch):
        for j in range(nv):
            raw[b, j] = rnea[b, j] - tau[b, j]
    if mass_due:
        measurement_cov(mass, var_v, r)  # R = M diag(s_v^2) M^T
    observe_step(
        a, c, d, e, dh, y, s, nis, raw, q_pp, q_dd, r, measured, dt, d_hat, d_std, momentum,
        kdt, i, out_r, out_dh, out_ds, out_nis,
    )  # fmt: skip
    rec = out_r[i]
    if rebased:
        c_f, offset, rebase_kdt = _f2(tab, 23), _f2(tab, 24), const[3]
        # c_f = c_f + K dt (b - c_f) ;  r <- r - c_f
        for b in range(batch):
            for j in range(nv):
                c_f[b, j] += rebase_kdt * (offset[b, j] - c_f[b, j])
                rec[b, j] -= c_f[b, j]
    primary_alarm, excursion = _b1(tab, 37), _b1(tab, 38)
    if const[4] != 0.0:  # the adaptation
        theta, p, phi, phi_f = _f3(tab, 25), _f4(tab, 26), _f3(tab, 27), _f3(tab, 28)
        trace0, scratch = _f2(tab, 29), _f2(tab, 30)
        is_open, start, last, trigger = _b1(tab, 31), _f1(tab, 32), _f1(tab, 33), _b1(tab, 34)
        held, frozen, isolated = _b1(tab, 35), _b1(tab, 36), _b1(tab, 39)
        # frozen = hold(alarm_primary | excursion, t) | isolated
        for b in range(batch):
            trigger[b] = primary_alarm[b] or excursion[b]
        hold_update(is_open, start, last, trigger, t, const[7], const[8], held)
        for b in range(batch):
            frozen[b] = held[b] or isolated[b]
        adaptation_update(theta, p, phi, phi_f, rec, frozen, const[5], const[6], trace0, scratch)
    if const[16] != 0.0:  # the normalisation (MotionScale.update), r_iso <- r ; r <- r / s
        v_h, v_prev, v_f, a_f = _f2(tab, 94), _f2(tab, 95), _f2(tab, 96), _f2(tab, 97)
        cv2, ca2, scale, r_iso = _f2(tab, 98), _f2(tab, 99), _f2(tab, 100), _f2(tab, 101)
        scale_inv_dt, scale_kdt = const[17], const[18]
        for b in range(batch):
            for j in range(nv):
                r_iso[b, j] = rec[b, j]
                x = v_h[b, j]
                acc = (x - v_prev[b, j]) * scale_inv_dt
                v_prev[b, j] = x
                # x_f,k = x_f,k-1 + K dt (x_k - x_f,k-1)
                v_f[b, j] += scale_kdt * (x - v_f[b, j])
                a_f[b, j] += scale_kdt * (acc - a_f[b, j])
                # s = sqrt(1 + c_v² v_f² + c_a² a_f²)
                vf, af = v_f[b, j], a_f[b, j]
                scale[b, j] = math.sqrt(1.0 + cv2[b, j] * (vf * vf) + ca2[b, j] * (af * af))
                rec[b, j] /= scale[b, j]
    if const[9] != 0.0:
        z_off, z_inv, z_level = _f1(tab, 40), _f1(tab, 41), const[10]
        # any_j |r_j - offset_j| / scale_j > hold_level
        for b in range(batch):
            over = False
            for j in range(nv):
                if abs(rec[b, j] - z_off[j]) * z_inv[j] > z_level:
                    over = True
            excursion[b] = over
    consistency = _f3(tab, 42)
    consistency_step(consistency[i], y_q, y_v, _f2(tab, 43), _f2(tab, 44), inv_dt, w, False)
    if not watch:
        return 0
    _fill(_f2(tab, 45), _i1(tab, 46), i, out_r, out_dh, out_ds, consistency, out_nis)
    _fill(_f2(tab, 47), _i1(tab, 48), i, out_r, out_dh, out_ds, consistency, out_nis)
    mask = detect_step(
        _b1(tab, 50), _i1(tab, 51), i,
        _f2(tab, 52), _f1(tab, 53), _f1(tab, 54), _f2(tab, 55), const[11], _f1(tab, 56),
        const[12] != 0.0, _f2(tab, 57), _f2(tab, 58), _f2(tab, 59), _b3(tab, 60), _f3(tab, 61),
        _f2(tab, 62), _f1(tab, 63), _f1(tab, 64), _f2(tab, 65), _f1(tab, 66), const[13] != 0.0,
        _f2(tab, 67), _f3(tab, 68), _f3(tab, 69), _f3(tab, 70), _f1(tab, 71), _f2(tab, 72),
        _b3(tab, 73), _f3(tab, 74),
        _f2(tab, 75), _f1(tab, 76), _f1(tab, 77), _f2(tab, 78), const[14], _f2(tab, 79),
        _f3(tab, 80), _f2(tab, 81), _b3(tab, 82), _f3(tab, 83),
        _f2(tab, 84), _f1(tab, 85), _f1(tab, 86), _f2(tab, 87), _f1(tab, 88), int(const[15]),
        _f3(tab, 89), _i2(tab, 90), _f2(tab, 91), _b3(tab, 92), _f3(tab, 93),
    )  # fmt: skip
    if track_primary:
        log = _b3(tab, 49)[i]
        for b in range(batch):
            hit = False
            for j in range(log.shape[1]):
                if log[b, j]:
                    hit = True
            primary_alarm[b] = hit
    return mask


@numba.njit(
    f"void(int64[:, ::1], {_F2}, boolean, {_F2}, boolean, {_F2}, {_F2}, {_F2}, boolean, "
    f"int64, int64, int64, {_F2}, {_F2})",
    cache=True,
)
def command_record_step(
    tab: np.ndarray,
    tau_cmd: np.ndarray,
    with_friction: bool,
    friction: np.ndarray,
    adapt: bool,
    tanh_v: np.ndarray,
    tau: np.ndarray,
    tau_prev: np.ndarray,
    record: bool,
    slot: int,
    i: int,
    r_slot: int,
    y_q: np.ndarray,
    y_v: np.ndarray,
) -> None:
    """:func:`~fdi.monitor._step_kernel.command_step`, then the isolator's history of the step.

    ``tab``: the arrays of :data:`COMMAND` (as :func:`measure_step`'s); the others as
    :func:`~fdi.monitor._step_kernel.command_step`'s. ``record``: slot ``slot`` of the
    history rings (:class:`fdi.monitor.history.History`) takes ``y_q``, ``y_v``,
    ``tau_cmd``, slot ``r_slot`` of the residual entry (the residual record, or the
    residual before normalisation as one slot) and slot ``i`` of the NIS record.
    """
    command_step(
        tau_cmd, _f2(tab, 0), _f2(tab, 1), _f2(tab, 2), with_friction, friction, adapt,
        _f3(tab, 3), _f2(tab, 4), tanh_v, _i1(tab, 5), _f3(tab, 6), _f2(tab, 7), tau, tau_prev,
    )  # fmt: skip
    if record:
        _f3(tab, 8)[slot] = y_q
        _f3(tab, 9)[slot] = y_v
        _f3(tab, 10)[slot] = tau_cmd
        _f3(tab, 11)[slot] = _f3(tab, 13)[r_slot]
        _f2(tab, 12)[slot] = _f2(tab, 14)[i]
