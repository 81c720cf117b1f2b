"""Effort guard rails of one run: time at the effort limit and chatter there, per joint.

A loop whose command sits at the actuators' limit, or switches between the two
limits from one step to the next, can still track and never diverge (the clip
bounds the state), so tracking error alone reads it as healthy. With
``τ_j[k]`` the controller's command of joint ``j`` at step ``k`` (``tau_cmd``,
before the clip), ``τ_max,j`` its effort limit, ``n`` samples and period ``dt``:

* a step is *at the limit* when ``|τ_j[k]| >= (1 - near) τ_max,j`` (``near``
  defaults to 0.02: within 2 % of the limit, or beyond it);
* ``saturation_share_j = #{k : at the limit} / n``;
* ``chatter_hz_j = #{k >= 1 : sign τ_j[k] != sign τ_j[k-1] and (step k or step
  k-1 is at the limit)} / ((n - 1) dt)``: sign changes of the command per second
  at or next to the limit. A command alternating between ``+τ_max`` and
  ``-τ_max`` on every step gives ``1 / dt`` (1000/s at 1 kHz); a command that
  saturates in one direction and comes back gives at most a few per second.

A joint is ``"chattering"`` when ``chatter_hz > chatter_max_hz`` (default
5/s), else ``"saturated"`` when ``saturation_share > saturation_share_max``
(default 0.01: more than 1 % of the steps at the limit), else ``"ok"``. The
run's effort status is the worst of its joints' (``chattering`` worse than
``saturated`` worse than ``ok``). Joints without a finite, positive effort limit
have no share and no chatter (``None``) and are ``"ok"``.

The rates are over the steps judged: all of a run's, or, in a run with injected
faults, those outside every fault's window (from its onset to ``post_window_s``
after its end, or to the end of the run for a permanent fault; see
:func:`fault_free_steps`): a fault that drives an actuator to its limit is
what the fault does, not a broken loop. ``judged_steps`` counts them; a pair
``(k - 1, k)`` counts for the chatter when both steps are judged, and the rate
divides by those pairs' time.

Every value is a Python ``float``, ``int``, ``str``, ``None`` or a list/dict of them.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass
from typing import Any

import numpy as np
from numpy.typing import ArrayLike

from fdi.analysis.metrics import disturbance_windows
from fdi.errors import ConfigError
from fdi.records import Event

__all__ = [
    "EFFORT_STATUSES",
    "EffortSettings",
    "effort_guard",
    "effort_warning",
    "fault_free_steps",
]

#: Event kinds of an injected fault's onset and end (see fdi.sim.assemble).
_FAULT = ("fault_onset", "fault_end")
#: Tolerance when comparing event times with sample times, s.
_EPS = 1e-9

#: Effort statuses from best to worst.
EFFORT_STATUSES = ("ok", "saturated", "chattering")


@dataclass(frozen=True)
class EffortSettings:
    """Levels of :func:`effort_guard`.

    Attributes:
        near: A step is at the limit when ``|τ| >= (1 - near) τ_max``; in [0, 1).
        saturation_share_max: Largest share of steps at the limit of a joint
            called ``"ok"``; in [0, 1].
        chatter_max_hz: Largest rate of sign changes at the limit of a joint not
            called ``"chattering"``, 1/s, >= 0.
    """

    near: float = 0.02
    saturation_share_max: float = 0.01
    chatter_max_hz: float = 5.0

    def __post_init__(self) -> None:
        if not (math.isfinite(self.near) and 0.0 <= self.near < 1.0):
            raise ConfigError(f"must be in [0, 1), got {self.near}", key="near")
        share = self.saturation_share_max
        if not (math.isfinite(share) and 0.0 <= share <= 1.0):
            raise ConfigError(f"must be in [0, 1], got {share}", key="saturation_share_max")
        if not (math.isfinite(self.chatter_max_hz) and self.chatter_max_hz >= 0.0):
            raise ConfigError(
                f"must be finite and >= 0, got {self.chatter_max_hz}", key="chatter_max_hz"
            )


def effort_guard(
    tau_cmd: ArrayLike,
    effort_max: ArrayLike,
    dt: float,
    *,
    settings: EffortSettings | None = None,
    judged: ArrayLike | None = None,
) -> dict[str, Any]:
    """Saturation share, chatter rate and status per joint (definitions in the module docstring).

    Args:
        tau_cmd: The controller's command ``(n, nv)``, N·m (N for a prismatic joint).
        effort_max: Effort limit per joint ``(nv,)``, same units; ``inf`` or
            ``<= 0`` means none.
        dt: Control period, s, > 0.
        settings: Levels; defaults to :class:`EffortSettings()`.
        judged: The steps to judge, booleans ``(n,)``; default all.

    Returns:
        ``{"status": str, "saturation_share": [..], "chatter_hz": [..],
        "joint_status": [..], "judged_steps": int, "settings": {...}}``, lists
        over joints.

    Raises:
        ConfigError: When the shapes disagree or ``dt`` is not positive.
    """
    s = settings if settings is not None else EffortSettings()
    tau = np.asarray(tau_cmd, dtype=float)
    limit = np.asarray(effort_max, dtype=float).reshape(-1)
    if tau.ndim != 2 or tau.shape[1] != limit.size:
        raise ConfigError(
            f"tau_cmd has shape {tau.shape}, expected (n, {limit.size}) for {limit.size} "
            "effort limits",
            key="tau_cmd",
        )
    if not (math.isfinite(dt) and dt > 0.0):
        raise ConfigError(f"must be finite and > 0 s, got {dt}", key="dt")
    n = tau.shape[0]
    mask = np.ones(n, dtype=bool) if judged is None else np.asarray(judged, dtype=bool)
    if mask.shape != (n,):
        raise ConfigError(f"has shape {mask.shape}, expected ({n},)", key="judged")
    pairs = mask[1:] & mask[:-1]
    n_judged = int(np.count_nonzero(mask))
    n_pairs = int(np.count_nonzero(pairs))
    shares: list[float | None] = []
    rates: list[float | None] = []
    states: list[str] = []
    for j in range(limit.size):
        lim = float(limit[j])
        if n_judged == 0 or not (math.isfinite(lim) and lim > 0.0):
            shares.append(None)
            rates.append(None)
            states.append("ok")
            continue
        x = tau[:, j]
        # at the limit: |τ| >= (1 - near) τ_max (a non-finite command counts as at it)
        at = ~(np.abs(x) < (1.0 - s.near) * lim)
        share = float(np.count_nonzero(at & mask)) / n_judged
        if n_pairs:
            # sign changes between judged steps k-1 and k with either step at the limit
            flips = (np.sign(x[1:]) != np.sign(x[:-1])) & (at[1:] | at[:-1]) & pairs
            rate = float(np.count_nonzero(flips)) / (n_pairs * dt)
        else:
            rate = 0.0
        shares.append(share)
        rates.append(rate)
        if rate > s.chatter_max_hz:
            states.append("chattering")
        elif share > s.saturation_share_max:
            states.append("saturated")
        else:
            states.append("ok")
    worst = max((EFFORT_STATUSES.index(x) for x in states), default=0)
    return {
        "status": EFFORT_STATUSES[worst],
        "saturation_share": shares,
        "chatter_hz": rates,
        "joint_status": states,
        "judged_steps": n_judged,
        "settings": asdict(s),
    }


def fault_free_steps(
    t: ArrayLike, events: list[Event], *, post_window_s: float = 2.0
) -> np.ndarray:
    """The steps outside every injected fault's window, booleans ``(n,)``.

    A fault's window runs from its ``fault_onset`` event to ``post_window_s``
    after its paired ``fault_end`` (as :func:`fdi.analysis.metrics.disturbance_windows`
    pairs and bounds them), or to the end of the run when it has no end.

    Args:
        t: Sample times, s, increasing.
        events: The run's events.
        post_window_s: Settling time left out after a fault's end, s.
    """
    times = np.asarray(t, dtype=float)
    keep = np.ones(times.shape[0], dtype=bool)
    if times.size == 0:
        return keep
    end_of_run = float(times[-1])
    for w in disturbance_windows(events, end_of_run, post_window_s, kinds=_FAULT):
        stop = end_of_run + 1.0 if w.end is None else w.end + post_window_s
        keep &= ~((times >= w.onset - _EPS) & (times < stop - _EPS))
    return keep


def effort_warning(
    guard: dict[str, Any], *, run: str, joint_names: tuple[str, ...] | list[str] | None = None
) -> str | None:
    """One line naming each saturated or chattering joint, or ``None`` when all are ``ok``.

    Args:
        guard: A result of :func:`effort_guard`.
        run: The run's name.
        joint_names: URDF joint names, in joint order (without them, joints are numbered
            from 1).
    """
    states = guard["joint_status"]
    bad = [j for j, st in enumerate(states) if st != "ok"]
    if not bad:
        return None
    s = guard["settings"]
    parts = []
    for j in bad:
        named = joint_names is not None and j < len(joint_names)
        name = joint_names[j] if named and joint_names is not None else f"{j + 1}"
        parts.append(
            f"joint {name} {states[j]}: {100.0 * guard['saturation_share'][j]:.1f} % of "
            f"steps at the effort limit, {guard['chatter_hz'][j]:.0f} sign changes/s there"
        )
    return (
        f"run {run!r} is {guard['status']}: " + "; ".join(parts) + f" (levels: more than "
        f"{100.0 * s['saturation_share_max']:g} % of steps within {100.0 * s['near']:g} % of the "
        f"limit, more than {s['chatter_max_hz']:g} sign changes/s there); its tracking and "
        "diagnosis figures describe a loop held by the effort clip"
    )
