"""The PID law, written once for numpy arrays ``(B, nv)`` and for Python floats.

Per joint, with the error ``e``, the derivative signal ``d`` (``v_ref - v_meas``
or ``-v_meas``), the gains of this step and the integral state ``I`` (which holds
``∫ Ki e dt``)::

    inc = Ki e dt                                    (Ki dt folded into one gain when fixed)
    u   = Kp e + Kd d + tau_c + I
    inc = 0  where clamping and sign(e) (u + inc) > tau_max     (conditional integration)
    u   = u + inc ;  I = I + inc
    tau = clip(u, -tau_max, tau_max)

:class:`fdi.control.pid.PID` runs it on arrays for a batch, and element by
element on floats for a batch of a few joint values (a numpy call costs about
1 µs whatever its size); the fuzzy PID only supplies the gains. The operations
are the same IEEE double operations in the same order on both kinds of
operands, so both give bit-identical results.
"""

from __future__ import annotations

from typing import Any, Protocol

import numpy as np

__all__ = ["ARRAYS", "FLOATS", "Operations", "pid_law"]


class Operations(Protocol):
    """The two operations of the law that numpy arrays and floats spell differently."""

    def sign(self, x: Any) -> Any:
        """``sign(x)``: -1, 0 or 1."""
        ...

    def clip(self, u: Any, lim: Any) -> Any:
        """``clip(u, -lim, lim)`` (NaN stays NaN)."""
        ...


class _Arrays:
    @staticmethod
    def sign(x: Any) -> Any:
        return np.sign(x)

    @staticmethod
    def clip(u: Any, lim: Any) -> Any:
        out = np.minimum(u, lim)
        return np.maximum(out, np.negative(lim), out=out)


class _Floats:
    @staticmethod
    def sign(x: float) -> int:
        return (x > 0.0) - (x < 0.0)

    @staticmethod
    def clip(u: float, lim: float) -> float:
        if u > lim:
            return lim
        if u < -lim:
            return -lim
        return u


#: The law's operations on float64 arrays.
ARRAYS: Operations = _Arrays()
#: The law's operations on Python floats.
FLOATS: Operations = _Floats()


def pid_law(
    ops: Operations,
    e: Any,
    d: Any,
    kp: Any,
    ki: Any,
    kd: Any,
    dt: Any,
    tau_c: Any,
    integral: Any,
    lim: Any,
    clamping: bool,
) -> tuple[Any, Any]:
    """One step of the PID law (see the module docstring) on arrays or on floats.

    Args:
        ops: :data:`ARRAYS` or :data:`FLOATS`, after the operands.
        e: Position error ``q_ref - q_meas``, rad.
        d: What ``Kd`` multiplies: ``v_ref - v_meas`` or ``-v_meas``, rad/s.
        kp: Proportional gain, N·m/rad.
        ki: Integral gain, N·m/(rad·s), or ``Ki dt`` (N·m/rad) when ``dt`` is ``None``.
        kd: Derivative gain, N·m·s/rad.
        dt: Control period, s, or ``None`` when ``ki`` holds ``Ki dt``.
        tau_c: Model compensation, N·m, or ``None``.
        integral: Integral state ``∫ Ki e dt``, N·m.
        lim: Effort limit ``tau_max`` > 0, N·m.
        clamping: Conditional integration (anti-windup).

    Returns:
        ``(tau, integral)``: the command within the limits and the new integral state.
    """
    # inc = Ki e dt
    inc = ki * e if dt is None else ki * e * dt
    # u = Kp e + Kd d + tau_c + I
    u = kp * e + kd * d
    if tau_c is not None:
        u = u + tau_c
    u = u + integral
    if clamping:
        # Hold the integral where e pushes an output beyond the limit further out:
        # sign(e) (u + inc) > tau_max.
        inc = inc * ((u + inc) * ops.sign(e) <= lim)
    u = u + inc
    # tau = clip(u, -tau_max, tau_max)
    return ops.clip(u, lim), integral + inc
