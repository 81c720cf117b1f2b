"""Slow online adaptation of the model's joint friction and offset, with forgetting.

The torque a real joint needs drifts away from any fixed model: friction falls
as the gearbox warms up and rises with load, and an identified model's errors
depend on where in the workspace the arm is (at rest in another region the
gravity error of the fit shows as a constant torque). A residual evaluated
against a fixed model alarms on all of it. :class:`ModelAdaptation` tracks a
correction ``theta_hat`` per row and joint by recursive least squares on the
momentum residual, and the diagnosis takes it off the torque the observers see
(:mod:`fdi.monitor.pipeline`)::

    tau_o = clip(tau_cmd) - tau_f(v_h) - theta_hat . phi(v_h)
    phi(v) = [1, v, tanh(v / v_s)]    ("offset", "viscous", "coulomb"; those chosen)

The momentum residual is the observer's low-pass (``r_k = r_{k-1} + K dt (raw_k -
r_{k-1})``) of the torque the model misses, ``raw ≈ -(tau_true - tau_model -
theta_hat . phi)``, so the regressor is filtered the same way and the prediction
error is ``e = -r``. Per row and joint (``λ = 1 - dt / T``, ``T`` the forgetting time)::

    phi_f,k   = phi_f,k-1 + K dt (phi(v_h,k-1) - phi_f,k-1)
    g         = P phi_f / (λ + phi_f' P phi_f)
    theta_hat <- theta_hat + g e
    P         <- P - g phi_f' P ,  then P <- P / λ while trace P <= trace P_0

(the bounded trace keeps ``P`` from winding up at rest, when nothing excites it).

With ``reversal > 0`` the Coulomb column is zero on a joint until the joint has
reversed: until its velocity ``v_h`` has been at or beyond ``+v_r`` and at or beyond
``-v_r`` since the start of the run, ``v_r = reversal v_s`` (``reversal = 0``, the
default, adapts it from the start)::

    phi_c(v) = tanh(v / v_s)   once max v_h >= v_r and min v_h <= -v_r,  else 0

Before that ``tanh(v / v_s)`` is, to within its curvature, a combination of the offset
and viscous columns: of one sign it is a constant beside ``1``, and below ``v_s`` it is
``v / v_s`` beside ``v``. Adapted then, the three coefficients are told apart only by
the noise and by what else the residual carries: a joint that dwells near its turning
point in the first second (the derived UR3's elbow, whose motor-current ripple is a
constant 0.14 N·m there, docs/robots.md) has part of that constant learnt as Coulomb, a
torque that changes sign with the velocity and doubles as an error after the reversal.
With the column zero, ``phi_f``'s Coulomb entry stays 0 and so does the coefficient
(``P``'s Coulomb row and column stay diagonal: an unexcited direction, bounded by the
trace as any other); from the reversal the column is ``tanh`` and ``phi_f`` filters it
from 0, as the observer filters a correction that starts then. A joint that never
reverses keeps the identified model's Coulomb torque. The gate records the run since
its start: a re-base keeps it with the estimate, the roll-back at a detection
(:meth:`ModelAdaptation.restore`) takes back ``theta`` and ``P`` only, and a restart of
:class:`fdi.Monitor` after a gap builds a new adaptation, every column closed.
Once the detectors watch, a finite ``max_rate`` bounds the step along the current
regressor, ``|delta theta . phi| <= max_rate tau_max dt`` (``delta theta`` scaled
down, ``P`` updated as above): the terms are nearly collinear on a joint that does
not reverse (``tanh(v / v_s) ≈ ±1`` beside the offset), so ``P`` stays large along
their difference and a small change of the regressor moves the correction fast,
within the detection delay, taking a fault near the floor with it.
An abrupt fault moves the residual within ``5 / K`` seconds, far faster than the
estimate follows (its memory is ``T``, tens of seconds), so it is detected before
it is absorbed, while a change slower than ``T`` is tracked and not alarmed on:
that is the trade-off, and an actuator fault that grows more slowly than ``T`` is
tracked too. The update is frozen on a row while a residual excursion is under
test (:class:`ExcursionHold`): from the first step the primary detector alarms (or,
with a finite ``hold_level``, the row's normalised momentum residual
``|z_j| = |r_j - offset_j| / scale_j``, with the primary detector's fault-free offset
and spread, exceeds it on a joint) until no trigger has come for ``5 / K`` s (the
observer's settling time), for at most ``hold`` seconds per excursion, so that a
model error present from the start is still learnt; and for good once a fault is
isolated there, until the diagnosis re-bases (:mod:`fdi.monitor.rebase`).
Without the hold the estimate moves during the detection delay: 5 s into a run
the gain is still about ``1 / (5000 φ²)`` per step, so a 3 % step on a moving
joint is 10-20 % absorbed within 200 ms (docs/detection-limits.md). The
detectors start watching ``settle`` seconds into the run, while the estimate
converges from 0 (:func:`fdi.monitor.wiring.warmup_steps`).

The identified model's Stribeck excess (``f_s exp(-(v / v_st)^2) tanh(v / v_s)``,
:mod:`fdi.identify.regressor`) is not an adapted term: it stays as fitted, in
``tau_f``. Its regressor is non-zero only below about ``2 v_st`` (0.1 rad/s on the
shipped arms), which a joint crosses for tens of milliseconds per reversal, and
there it is collinear with the viscous and Coulomb terms (all three are a constant
times ``v`` as ``v -> 0``). Adapted, it would be excited almost never and then
confounded with the others: ``P`` along it would stay near ``P_0`` and each
reversal would move it by the whole residual, a drift the bounded trace does not
stop. Fitted once on the excitation (where the elbow of the UR5 spends 10 % of its
samples below 0.1 rad/s and reverses 1.5 times a second), it takes the low-speed
bend out of the residual the adapted terms see.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from types import ModuleType
from typing import ClassVar

import numpy as np

from fdi import _interrupt
from fdi._config import OMIT_DEFAULT
from fdi._fields import ALLOW_INF, validated
from fdi.errors import ConfigError

__all__ = ["ADAPTATION_TERMS", "AdaptationSpec", "ExcursionHold", "ModelAdaptation"]

#: The regressor terms :class:`ModelAdaptation` can adapt, in order.
ADAPTATION_TERMS = ("offset", "viscous", "coulomb")


@validated
@dataclass(frozen=True)
class AdaptationSpec:
    """``[diagnosis.adaptation]``: online adaptation of the model (off by default).

    Attributes:
        enabled: Adapt the chosen terms online.
        terms: The terms of ``phi`` adapted, among :data:`ADAPTATION_TERMS`: a constant
            torque (N·m), the viscous coefficient (N·m·s/rad), the Coulomb torque (N·m).
        forgetting_time: Memory ``T`` of the estimate, s (``λ = 1 - dt / T``), > 0.
        prior: Prior standard deviation of each term's coefficient as a fraction of the
            joint's effort limit (``P_0 = (prior τ_max)² I``; the viscous one per rad/s), > 0.
        coulomb_velocity: Width ``v_s`` of the Coulomb term ``tanh(v / v_s)``, rad/s
            (Panda's median ``2 / φ2 = 0.22`` rad/s, Gaz et al., RA-L 2019).
        settle: Seconds into a run before the detectors watch (the estimate converges
            from 0 meanwhile), >= 0.
        hold: Longest time one excursion freezes the update, s, >= 0.
        max_rate: Largest change of the correction torque ``theta_hat . phi`` per second once
            the detectors watch (after ``settle``), as a fraction of the joint's effort limit
            per second, > 0; ``inf``: unbounded. During ``settle`` the estimate converges
            unbounded.
        reversal: The Coulomb term is adapted on a joint once its velocity has been at or
            beyond ``+reversal v_s`` and ``-reversal v_s`` (``v_s`` the ``coulomb_velocity``)
            since the run's start, >= 0 (a multiple of ``v_s``); ``0`` (the default): from
            the start. At
            ``1`` the column has spanned ``tanh`` beyond ``±0.76``, where it is told apart
            from both the offset and the viscous column.
        hold_level: ``|z|`` at which a residual excursion freezes the update, in the primary
            detector's fault-free σ, > 0; ``inf`` (the default): only the primary detector's
            alarms do. A level at the CUSUM's reference ``k = 2`` σ holds the update so often
            on unseen motions that the model error is no longer tracked (quick operation runs
            of region, slow and lap: 883 false alarms/h against 60/h, docs/detection-limits.md).
    """

    enabled: bool = False
    terms: tuple[str, ...] = ADAPTATION_TERMS
    forgetting_time: float = 20.0
    prior: float = 0.01
    coulomb_velocity: float = 0.2
    settle: float = 1.0
    hold: float = 0.5
    max_rate: float = field(default=math.inf, metadata=ALLOW_INF)
    # at 0 left out of the tables and their hashes (OMIT_DEFAULT)
    reversal: float = field(default=0.0, metadata={OMIT_DEFAULT: True})
    hold_level: float = field(default=math.inf, metadata=ALLOW_INF)

    def __post_init__(self) -> None:
        if not isinstance(self.enabled, bool):
            raise ConfigError(f"must be true or false, got {self.enabled!r}", key="enabled")
        terms = (self.terms,) if isinstance(self.terms, str) else tuple(self.terms)
        bad = [t for t in terms if t not in ADAPTATION_TERMS]
        if bad or not terms or len(set(terms)) != len(terms):
            raise ConfigError(
                f"must list each of {', '.join(ADAPTATION_TERMS)} at most once (at least "
                f"one), got {list(terms)}",
                key="terms",
            )
        object.__setattr__(self, "terms", tuple(t for t in ADAPTATION_TERMS if t in terms))
        for name in ("forgetting_time", "prior", "coulomb_velocity"):
            value = getattr(self, name)
            if not (isinstance(value, int | float) and math.isfinite(value) and value > 0):
                raise ConfigError(f"must be a finite number > 0, got {value!r}", key=name)
        for name in ("settle", "hold"):
            value = getattr(self, name)
            if not (isinstance(value, int | float) and math.isfinite(value) and value >= 0):
                raise ConfigError(f"must be a finite number >= 0 s, got {value!r}", key=name)
        rev = self.reversal
        if not (
            isinstance(rev, int | float)
            and not isinstance(rev, bool)
            and math.isfinite(rev)
            and rev >= 0
        ):
            raise ConfigError(
                f"must be a finite number >= 0 (a multiple of coulomb_velocity; 0: the "
                f"Coulomb term adapted from the start), got {rev!r}",
                key="reversal",
            )
        rate = self.max_rate
        if not (isinstance(rate, int | float) and not isinstance(rate, bool) and rate > 0):
            raise ConfigError(
                f"must be a number > 0 (a fraction of the effort limit per second; inf: "
                f"unbounded), got {rate!r}",
                key="max_rate",
            )
        level = self.hold_level
        if not (isinstance(level, int | float) and not isinstance(level, bool) and level > 0):
            raise ConfigError(
                f"must be a number > 0 σ (inf: the primary detector's alarms only), got {level!r}",
                key="hold_level",
            )


class ModelAdaptation:
    """The model correction ``theta_hat`` of a batch, by recursive least squares.

    Args:
        spec: The adaptation settings.
        effort_max: Effort limit per joint ``(nv,)``, N·m (scales the prior).
        dt: Control period, s.
        kdt: The momentum observer's ``K dt``, in (0, 1].
        batch: Rows.

    Attributes:
        theta: ``(B, nv, m)`` coefficients of the terms ``spec.terms``, in their units.
    """

    #: :mod:`fdi.monitor._adaptation_kernel`, once an adaptation has switched to it.
    _kernels: ClassVar[ModuleType | None] = None

    def __init__(
        self, spec: AdaptationSpec, effort_max: np.ndarray, *, dt: float, kdt: float, batch: int
    ) -> None:
        tau_max = np.asarray(effort_max, dtype=float).reshape(-1)
        nv, m = tau_max.size, len(spec.terms)
        self.terms = spec.terms
        self._lam = 1.0 - dt / spec.forgetting_time
        self._kdt = float(kdt)
        self._inv_vs = 1.0 / spec.coulomb_velocity
        p0 = (spec.prior * tau_max) ** 2  # (nv,)
        self._p = np.zeros((batch, nv, m, m))
        idx = np.arange(m)
        self._p[:, :, idx, idx] = p0[None, :, None]
        self._trace0 = m * np.broadcast_to(p0, (batch, nv))
        # the largest |delta(theta_hat . phi)| per step once bounded, N·m (inf: unbounded)
        self._step_max = spec.max_rate * tau_max * dt if math.isfinite(spec.max_rate) else None
        self.theta = np.zeros((batch, nv, m))
        self._phi = np.zeros((batch, nv, m))  # phi(v_h) of the last command
        self._phi_f = np.zeros((batch, nv, m))
        self._compiled = False  # torque() and update() run the kernels (use_compiled)
        self._codes = np.array([ADAPTATION_TERMS.index(t) for t in self.terms], dtype=np.int64)
        self._coulomb = "coulomb" in self.terms
        # the reversal gate of the Coulomb column: v_r, the velocity's extremes since the
        # start (from 0, so that v_r = 0 opens it at once), and the joints open
        self._v_r = spec.reversal * spec.coulomb_velocity
        self._v_hi = np.zeros((batch, nv))
        self._v_lo = np.zeros((batch, nv))
        self._reversed = np.full((batch, nv), self._v_r == 0.0)
        self._all_reversed = self._v_r == 0.0
        self._torque = np.zeros((batch, nv))
        self._none_frozen = np.zeros(batch, dtype=bool)
        self._scratch = np.zeros((2, m))

    @property
    def compiled(self) -> bool:
        """Whether the steps run the compiled kernels (:mod:`fdi.monitor._adaptation_kernel`)."""
        return self._compiled

    def use_compiled(self, on: bool = True) -> None:
        """Step with the compiled kernels (``on``) or the numpy reference; the state is kept.

        The kernel module (and numba) is imported on the first call with ``on``. The
        compiled :meth:`torque` returns the adaptation's own buffer, overwritten by the
        next call.
        """
        if on and ModelAdaptation._kernels is None:
            # compiled at import (Ctrl-C waits for its end); on the class: picklable instances
            ModelAdaptation._kernels = _interrupt.import_module("fdi.monitor._adaptation_kernel")
        if on:
            self.theta = np.ascontiguousarray(self.theta)
            self._p = np.ascontiguousarray(self._p)
        self._compiled = bool(on)

    @property
    def reversed(self) -> np.ndarray:
        """``(B, nv)``: the joints whose Coulomb column is open (reversed, or ``reversal = 0``)."""
        return self._reversed.copy()

    def coulomb_regressor(self, v_h: np.ndarray) -> np.ndarray:
        """``tanh(v_h / v_s)`` ``(B, nv)``, 0 on a joint not yet reversed; C-contiguous.

        Takes ``v_h`` into the velocity's extremes first (a NaN is ignored), so call it
        once per command, as :meth:`torque` does (the compiled steps call it for theirs).
        """
        col = np.tanh(v_h * self._inv_vs)
        if not self._all_reversed:
            # reversed once max v_h >= v_r and min v_h <= -v_r
            np.fmax(self._v_hi, v_h, out=self._v_hi)
            np.fmin(self._v_lo, v_h, out=self._v_lo)
            self._reversed |= (self._v_hi >= self._v_r) & (self._v_lo <= -self._v_r)
            self._all_reversed = bool(self._reversed.all())
            col = np.where(self._reversed, col, 0.0)
        return np.ascontiguousarray(col, dtype=np.float64)

    def _regressor(self, v_h: np.ndarray) -> None:
        for i, term in enumerate(self.terms):
            if term == "offset":
                self._phi[:, :, i] = 1.0
            elif term == "viscous":
                self._phi[:, :, i] = v_h
            else:
                self._phi[:, :, i] = self.coulomb_regressor(v_h)

    def torque(self, v_h: np.ndarray) -> np.ndarray:
        """``theta_hat . phi(v_h)`` ``(B, nv)``, N·m; keeps ``phi(v_h)`` for :meth:`update`."""
        kernels = ModelAdaptation._kernels if self._compiled else None
        if kernels is not None:
            # tanh(v / v_s) by numpy (0 before the reversal), as the reference takes it
            v_s = self.coulomb_regressor(v_h) if self._coulomb else self._torque
            kernels.adaptation_torque(
                self.theta,
                np.ascontiguousarray(v_h, dtype=np.float64),
                np.ascontiguousarray(v_s, dtype=np.float64),
                self._codes,
                self._phi,
                self._torque,
            )
            return self._torque
        self._regressor(v_h)
        return _dot_last(self.theta, self._phi)

    def update(
        self, residual: np.ndarray, frozen: np.ndarray | None, *, bounded: bool = False
    ) -> None:
        """One RLS step on the momentum residual ``(B, nv)``; rows ``frozen`` ``(B,)`` keep theirs.

        Call after the observers measured the step that follows the command whose
        ``phi`` :meth:`torque` kept. With ``bounded`` (the detectors watch) and a finite
        ``spec.max_rate``, the step ``delta theta`` is scaled down so that the correction
        torque moves by at most ``max_rate tau_max dt`` (``|delta theta . phi|``).
        """
        kernels = ModelAdaptation._kernels if self._compiled else None
        if kernels is not None and not (bounded and self._step_max is not None):
            # the compiled step has no rate bound: a bounded step takes the numpy path
            kernels.adaptation_update(
                self.theta,
                self._p,
                self._phi,
                self._phi_f,
                np.ascontiguousarray(residual, dtype=np.float64),
                self._none_frozen if frozen is None else np.ascontiguousarray(frozen, dtype=bool),
                self._kdt,
                self._lam,
                self._trace0,
                self._scratch,
            )
            return
        # phi_f,k = phi_f,k-1 + K dt (phi_{k-1} - phi_f,k-1)
        self._phi_f += self._kdt * (self._phi - self._phi_f)
        f = self._phi_f
        pf = _dot_last(self._p, f[:, :, None, :])  # P phi_f
        s = self._lam + _dot_last(f, pf)
        g = pf / s[:, :, None]
        e = np.where(np.isfinite(residual), -residual, 0.0)  # e = -r
        step = g * e[:, :, None]
        if bounded and self._step_max is not None:
            # |delta theta . phi| <= max_rate tau_max dt
            moved = np.abs(np.einsum("bjm,bjm->bj", step, self._phi))
            over = moved > self._step_max
            if over.any():
                step[over] *= (self._step_max / moved)[over][:, None]
        theta = self.theta + step
        p = self._p - g[:, :, :, None] * pf[:, :, None, :]
        # P <- P / λ while trace P <= trace P_0 (bounded trace)
        trace = p[:, :, 0, 0].copy()
        for i in range(1, p.shape[2]):
            trace += p[:, :, i, i]
        grow = trace <= self._trace0
        p = np.where(grow[:, :, None, None], p / self._lam, p)
        if frozen is None or not frozen.any():
            self.theta, self._p = theta, p
            return
        live = ~frozen
        self.theta[live] = theta[live]
        self._p[live] = p[live]

    def snapshot(self) -> tuple[np.ndarray, np.ndarray]:
        """Copies of every row's estimate ``theta_hat`` and covariance ``P``."""
        return self.theta.copy(), self._p.copy()

    def restore(self, rows: np.ndarray | list[int], state: tuple[np.ndarray, np.ndarray]) -> None:
        """Rows ``rows`` take back ``theta_hat`` and ``P`` from an earlier :meth:`snapshot`."""
        theta, p = state
        self.theta[rows] = theta[rows]
        self._p[rows] = p[rows]


def _dot_last(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """``sum_i a[..., i] b[..., i]``, summed in increasing ``i`` (the kernels' order)."""
    out = a[..., 0] * b[..., 0]
    for i in range(1, a.shape[-1]):
        out += a[..., i] * b[..., i]
    return out


class ExcursionHold:
    """Which rows of a batch hold their adaptation: an excursion under test, capped.

    An excursion of a row begins at its first trigger (an alarm of the primary
    detector, or ``|z| > hold_level``) and lasts until no trigger has come for
    ``gap`` seconds; the row is frozen from its beginning for at most ``hold``
    seconds. A trigger while the hold has run out keeps the excursion open, so a
    persistent error is learnt after ``hold`` seconds and not held again until it
    has gone.

    Args:
        batch: Rows.
        hold: Longest hold per excursion, s.
        gap: Time without a trigger that ends an excursion, s.
    """

    def __init__(self, batch: int, *, hold: float, gap: float) -> None:
        self._hold, self._gap = float(hold), float(gap)
        self._open = np.zeros(batch, dtype=bool)
        self._start = np.zeros(batch)
        self._last = np.zeros(batch)
        self._frozen = np.zeros(batch, dtype=bool)
        self._compiled = False

    @property
    def compiled(self) -> bool:
        """Whether :meth:`update` runs its kernel (:mod:`fdi.monitor._adaptation_kernel`)."""
        return self._compiled

    def use_compiled(self, on: bool = True) -> None:
        """Update with the compiled kernel (``on``, bit for bit) or numpy; the state is kept.

        The compiled :meth:`update` returns the hold's own buffer, overwritten by the
        next call.
        """
        if on and ModelAdaptation._kernels is None:
            # compiled at import: Ctrl-C waits for its end
            ModelAdaptation._kernels = _interrupt.import_module("fdi.monitor._adaptation_kernel")
        self._compiled = bool(on)

    def update(self, trigger: np.ndarray, t: float) -> np.ndarray:
        """The rows frozen at time ``t`` s given this step's triggers ``(B,)``."""
        kernels = ModelAdaptation._kernels if self._compiled else None
        if kernels is not None:
            kernels.hold_update(
                self._open,
                self._start,
                self._last,
                np.ascontiguousarray(trigger, dtype=bool),
                float(t),
                self._gap,
                self._hold,
                self._frozen,
            )
            return self._frozen
        self._open &= t - self._last <= self._gap + 1e-12  # ended: no trigger for gap s
        new = trigger & ~self._open
        self._start[new] = t
        self._open |= trigger
        self._last[trigger] = t
        return self._open & (t - self._start < self._hold)

    def restart(self, rows: np.ndarray | list[int]) -> None:
        """Rows that start afresh (re-based): no excursion open."""
        self._open[rows] = False
