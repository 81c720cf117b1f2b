"""The derivative loop's lag margin, and PID gains slowed to keep it on a motion.

A joint of effective inertia ``m_eff = 1 / (M(q)⁻¹)_jj`` (the inertia it moves
with the other joints held) under the derivative action alone, its command
computed from the sample one period old and applied ``d`` periods later, is the
sampled loop::

    v[k+1] = v[k] - a v[k-1-d],    a = k Kd dt / m_eff

(``k`` the rule base's largest gain factor, 1 for a fixed PID). Its
characteristic polynomial ``z^(d+2) - z^(d+1) + a`` has every root inside the
unit circle for ``a < a_c(d)``: ``a_c = 1`` without delay, ``(√5 - 1) / 2`` with
one period, 0.445 with two (:func:`critical_step`). In phase terms, the
derivative crossover ``ω_c = k Kd / m_eff`` times the loop's lag ``(d + 1) dt``
must stay below ``a_c (d + 1)``: 1.0, 1.24 and 1.34 rad. Beyond it the joint
oscillates until the effort clip holds it: the command switches between its
limits (chatter, :mod:`fdi.analysis.effort`).

``m_eff`` depends on the configuration: the Kinova Jaco2's fourth joint moves
0.0027 kg·m² at its smallest along its derived task and 0.0007 along its
identification excitations. :func:`lag_checked_gains` slows a joint's gains
(``ω`` scaled by ``s``: ``Kp s²``, ``Ki s³``, ``Kd s``, the pole pattern of
:func:`fdi.control.tuning.pole_placement_gains` kept) until ``a`` is at most
:data:`STABILITY_SHARE` of ``a_c`` on the motion's smallest ``m_eff``.
"""

from __future__ import annotations

import functools

import numpy as np
from numpy.typing import ArrayLike

from fdi.control.gains import PIDGains

__all__ = ["STABILITY_SHARE", "critical_step", "lag_checked_gains", "lag_phase"]

#: Share of the stability limit ``a_c(d)`` a joint's derivative step may use on a motion.
STABILITY_SHARE = 0.8


@functools.lru_cache(maxsize=16)
def critical_step(delay: int) -> float:
    """``a_c(d)``: the largest ``a`` for which ``z^(d+2) - z^(d+1) + a`` is stable.

    Bisected on the largest root modulus (module docstring); ``delay`` in periods, >= 0.

    Raises:
        ValueError: On a negative delay.
    """
    if delay < 0:
        raise ValueError(f"delay must be >= 0 periods, got {delay}")
    lo, hi = 0.0, 1.0 + 1e-9
    poly = np.zeros(delay + 3)
    poly[0], poly[1] = 1.0, -1.0
    for _ in range(60):
        a = 0.5 * (lo + hi)
        poly[-1] = a
        if np.max(np.abs(np.roots(poly))) < 1.0:
            lo = a
        else:
            hi = a
    return lo


def lag_phase(kd: ArrayLike, m_eff: ArrayLike, factor: float, delay: int, dt: float) -> np.ndarray:
    """``ω_c (d + 1) dt = k Kd (d + 1) dt / m_eff`` per joint, rad."""
    return factor * np.asarray(kd, dtype=float) * (delay + 1) * dt / np.asarray(m_eff, dtype=float)


def lag_checked_gains(
    gains: PIDGains,
    m_eff: ArrayLike,
    *,
    factor: float,
    delay: int,
    dt: float,
    share: float = STABILITY_SHARE,
) -> tuple[PIDGains, np.ndarray]:
    """``gains`` slowed per joint so that ``a = k Kd dt / m_eff <= share a_c(delay)``.

    Args:
        gains: The base gains.
        m_eff: Smallest effective inertia of each joint on the motion, kg·m² (or kg).
        factor: The rule base's largest ``Kp`` factor (1 for a fixed PID).
        delay: Actuator delay, periods.
        dt: Control period, s.
        share: Share of the stability limit allowed, in (0, 1].

    Returns:
        The gains and the scale ``s`` of each joint's ``ω`` (1 where nothing changed).
    """
    if not 0 < share <= 1:
        raise ValueError(f"share must be in (0, 1], got {share}")
    # a = k Kd dt / m_eff; s = min(1, share a_c / a)
    a = factor * gains.kd * dt / np.asarray(m_eff, dtype=float)
    limit = share * critical_step(delay)
    s = np.where(a > limit, limit / np.maximum(a, 1e-300), 1.0)
    slowed = PIDGains.from_values(gains.kp * s**2, gains.ki * s**3, gains.kd * s)
    return slowed, s
