"""The observers and the detectors of a diagnosis step in one compiled call each.

A compiled :class:`~fdi.monitor.pipeline.BatchDiagnosis` with the Kalman and the
momentum observer (its ``step`` form) steps both, after the dynamics terms
(Pinocchio), in one call (:class:`FusedObservers`,
:func:`fdi.monitor._step_kernel.observe_step`) that also records their outputs;
bit for bit their own compiled steps (the same kernels). A
:class:`~fdi.observers.KalmanObserver` or :class:`~fdi.observers.MomentumObserver`
subclass, another observer, or another output recorded keeps the bank's step.

A compiled :class:`~fdi.monitor.pipeline.BatchDiagnosis` steps its detectors of the
shipped kinds with a kernel (:class:`~fdi.detect.CusumDetector`,
:class:`~fdi.detect.GlrDetector`, :class:`~fdi.detect.Chi2Detector`,
:class:`~fdi.detect.ThresholdDetector`, at most one of each) in one call per step
instead of one call each: each detector's own kernel, on its own state, in one
compiled function that also records the statistic and the alarms of the step.
The results are those of each detector's :meth:`~fdi.detect.BatchDetector.update_buffer`
bit for bit (the same kernels); a detector of another class, or a second one of a
kind, keeps its own call.
"""

from __future__ import annotations

from collections.abc import Sequence
from types import ModuleType
from typing import Any, TypeVar

import numpy as np

from fdi.detect.base import BatchDetector
from fdi.detect.chi2 import Chi2Detector
from fdi.detect.cusum import CusumDetector
from fdi.detect.glr import GlrDetector
from fdi.detect.threshold import ThresholdDetector
from fdi.monitor.adaptation import ModelAdaptation
from fdi.observers.base import Observer, ObserverBank
from fdi.observers.kalman import KalmanObserver
from fdi.observers.momentum import MomentumObserver

__all__ = ["FusedDetectors", "FusedObservers"]

_D = TypeVar("_D", bound=BatchDetector)


#: The kinds the kernel steps, in its order (bit ``i`` of its mask).
_KINDS: tuple[type[BatchDetector], ...] = (
    CusumDetector,
    GlrDetector,
    Chi2Detector,
    ThresholdDetector,
)


class FusedDetectors:
    """The detectors of one step whose kernel :func:`~fdi.monitor._step_kernel.detect_step` runs.

    Args:
        kernels: :mod:`fdi.monitor._step_kernel`.
        detectors: The diagnosis's detectors, in its order, each compiled or not.
        buffers: The input buffer ``(B, channels)`` each detector reads.
        statistics: Each detector's statistic record ``(n, B, channels)``.
        alarms: Each detector's alarm log ``(n, B, channels)``.

    Attributes:
        fused: Per kind slot of the kernel, the index of its detector (-1: none).
        rest: The indices of the detectors stepped by their own call.
        any: Whether the kernel steps any detector.
    """

    def __init__(
        self,
        kernels: ModuleType,
        detectors: Sequence[BatchDetector],
        buffers: Sequence[np.ndarray],
        statistics: Sequence[np.ndarray],
        alarms: Sequence[np.ndarray],
    ) -> None:
        self._kernels = kernels
        self._detectors = list(detectors)
        self._buffers, self._statistics, self._alarms = list(buffers), statistics, alarms
        self.fused = [-1] * len(_KINDS)
        self.rest: list[int] = []
        for j, det in enumerate(self._detectors):
            slot = next((i for i, kind in enumerate(_KINDS) if type(det) is kind), -1)
            if slot < 0 or not det.compiled or self.fused[slot] >= 0:
                self.rest.append(j)
            else:
                self.fused[slot] = j
        self._use = np.array([j >= 0 for j in self.fused], dtype=np.bool_)
        self._pos = np.zeros(len(_KINDS), dtype=np.int64)
        self.any = bool(self._use.any())
        pick = self._detectors
        self._cusum = _of(CusumDetector, pick, self.fused[0])
        self._glr = _of(GlrDetector, pick, self.fused[1])
        self._chi2 = _of(Chi2Detector, pick, self.fused[2])
        self._threshold = _of(ThresholdDetector, pick, self.fused[3])
        self._timed = [pick[j] for j in self.fused if j >= 0]
        self._args: tuple[Any, ...] = ()
        self.refresh()

    def refresh(self) -> None:
        """Take the detectors' state arrays again (after a reset that replaced them)."""
        bufs, stats, logs, fused = self._buffers, self._statistics, self._alarms, self.fused
        cusum, glr, chi2, threshold = self._kernels.detect_placeholders()
        d = self._cusum
        if d is not None:
            j = fused[0]
            cusum = (
                bufs[j], d._offset, d._inv_scale, d._z, float(d.config.k), d._h,
                bool(d.config.reset), d.upper, d.lower, d._stat, logs[j], stats[j],
            )  # fmt: skip
        g = self._glr
        if g is not None:
            j = fused[1]
            glr = (
                bufs[j], g._offset, g._inv_scale, g._z, g._h, bool(g.config.reset), g._csum,
                g._ring, g._sums, g._llr, g._inv2n, g._stat, logs[j], stats[j],
            )  # fmt: skip
        c = self._chi2
        if c is not None:
            j = fused[2]
            chi2 = (
                bufs[j], c._offset, c._inv_scale, c._z, float(c._h), c._csum, c._ring,
                c._stat, logs[j], stats[j],
            )  # fmt: skip
        h = self._threshold
        if h is not None:
            j = fused[3]
            threshold = (
                bufs[j], h._offset, h._inv_scale, h._z, h._h, int(h.config.hold), h._abs,
                h._since, h._stat, logs[j], stats[j],
            )  # fmt: skip
        self._args = (*cusum, *glr, *chi2, *threshold)

    def step(self, t: float, i: int) -> int:
        """Step the fused detectors at time ``t``, s, into slot ``i`` of the records.

        Returns:
            Bit ``m`` set when the detector of kind slot ``m`` raised an alarm.
        """
        args = self.before(t)
        mask = int(self._kernels.detect_step(self._use, self._pos, i, *args))
        self.after()
        return mask

    def before(self, t: float) -> tuple[Any, ...]:
        """The detectors' time ``t`` (s) and ring positions set for a kernel step; its arguments.

        The kernel is :func:`~fdi.monitor._step_kernel.detect_step` on ``use``, ``pos``
        (the attributes of that name), the step's slot and these; then call :meth:`after`.
        """
        for det in self._timed:
            det.time = t
        pos, g, c, h = self._pos, self._glr, self._chi2, self._threshold
        if g is not None:
            pos[1] = g._p
        if c is not None:
            pos[2] = c._pos
        if h is not None:
            pos[3] = h._pos
        return self._args

    def after(self) -> None:
        """The detectors take back their ring positions from a kernel step."""
        pos, g, c, h = self._pos, self._glr, self._chi2, self._threshold
        if g is not None:
            g._p = int(pos[1])
        if c is not None:
            c._pos = int(pos[2])
        if h is not None:
            h._pos = int(pos[3])

    @property
    def use(self) -> np.ndarray:
        """Per kind slot of the kernel, whether it steps a detector ``(4,)``."""
        return self._use

    @property
    def pos(self) -> np.ndarray:
        """The ring positions the kernel advances ``(4,)`` (set by :meth:`before`)."""
        return self._pos

    @property
    def args(self) -> tuple[Any, ...]:
        """The detectors' kernel arguments after ``use``, ``pos`` and the slot."""
        return self._args


def _of(kind: type[_D], detectors: Sequence[BatchDetector], j: int) -> _D | None:
    """Detector ``j`` as the kind it was picked as (``None`` for -1)."""
    if j < 0:
        return None
    det = detectors[j]
    if not isinstance(det, kind):
        raise TypeError(f"detector {det.name!r} is a {type(det).__name__}, not a {kind.__name__}")
    return det


class FusedObservers:
    """The Kalman and momentum observers of a bank stepped by one kernel call per step.

    Args:
        kernels: :mod:`fdi.monitor._step_kernel`.
        bank: The diagnosis's observers.
        record: The diagnosis's records, ``(series, observer, attribute)``: each output
            series ``(n, B, nv)`` or ``(n, B)`` and where it is read after a step.

    Attributes:
        active: Whether the bank is one compiled Kalman and one compiled momentum
            observer on terms that evaluate ``M(q)`` when the Kalman observer needs it,
            recording ``residual`` (the momentum observer's), ``d_hat``, ``d_std`` and
            ``nis``; else :meth:`measure` is the bank's own step.
    """

    def __init__(
        self,
        kernels: ModuleType,
        bank: ObserverBank,
        record: Sequence[tuple[np.ndarray, Observer, str]],
    ) -> None:
        self._kernels, self._bank, self._record = kernels, bank, list(record)
        kf = [o for o in bank.observers.values() if type(o) is KalmanObserver]
        mo = [o for o in bank.observers.values() if type(o) is MomentumObserver]
        self._kf = kf[0] if len(kf) == 1 and kf[0].compiled else None
        self._mo = mo[0] if len(mo) == 1 and mo[0].compiled else None
        self._cov = KalmanObserver._kernels  # fdi.observers._kalman_kernel once compiled
        terms = bank.terms
        series = {(id(obs), attr): s for s, obs, attr in self._record}
        self.active = (
            self._kf is not None
            and self._cov is not None
            and self._mo is not None
            and len(bank.observers) == 2
            and bool(terms.mass_every)
            and self._kf.mass_every % terms.mass_every == 0
            and len(self._record) == 4
        )
        self._series: tuple[np.ndarray, ...] = ()
        self._empty = (np.zeros((1, 1)), np.zeros((1, 1, 1)), np.zeros(1, dtype=np.int64))
        if self.active and self._kf is not None and self._mo is not None:
            want = [(self._mo, "residual")] + [(self._kf, a) for a in ("d_hat", "d_std", "nis")]
            found = [series.get((id(obs), attr)) for obs, attr in want]
            self._series = tuple(s for s in found if s is not None)
            self.active = len(self._series) == 4

    def measure(self, y_q: np.ndarray, y_v: np.ndarray, i: int) -> None:
        """:meth:`~fdi.observers.base.ObserverBank.measure` and the records' slot ``i``."""
        bank, kf, mo, cov = self._bank, self._kf, self._mo, self._cov
        terms = bank.terms
        if not self.active or kf is None or mo is None or cov is None:
            bank.measure(y_q, y_v)
            for series, obs, attr in self._record:
                series[i] = getattr(obs, attr)
            return
        terms.measure(y_q, y_v)  # the samples, M(q) when due, raw_k (Pinocchio)
        if terms.step == 0:  # the observers' start
            kf.step(terms)
            mo.step(terms)
            for series, obs, attr in self._record:
                series[i] = getattr(obs, attr)
            return
        if terms.step % kf.mass_every == 0:
            # R = M diag(s_v^2) M^T (the Kalman observer's step)
            cov.measurement_cov(np.ascontiguousarray(terms.mass), kf._var_v, kf._r)
        out_r, out_dh, out_ds, out_nis = self._series
        self._kernels.observe_step(
            kf._a, kf._c, kf._d, kf._e, kf._dh, kf._y, kf._s, kf._nis,
            np.ascontiguousarray(terms.raw), kf._q_pp, kf._q_dd_diag, kf._r,
            np.ascontiguousarray(terms.measured), kf.dt, kf._residual, kf._d_std,
            mo._residual, mo._kdt, i, out_r, out_dh, out_ds, out_nis,
        )  # fmt: skip

    def command(
        self,
        tau_cmd: np.ndarray,
        tau_obs: np.ndarray,
        lo: np.ndarray,
        hi: np.ndarray,
        friction: np.ndarray | None,
        adaptation: ModelAdaptation | None,
        v_h: np.ndarray,
    ) -> None:
        """The torque the observers see into ``tau_obs``, and the terms take it.

        :meth:`~fdi.monitor.pipeline.BatchDiagnosis.command`'s
        ``tau_o = clip(tau_cmd) - tau_f(v_h) - theta . phi(v_h)`` and
        :meth:`~fdi.observers.base.ObserverBank.command` (the two observers take
        nothing from it), in one kernel call, with ``friction`` the model's
        ``tau_f(v_h)`` (``None``: none) and ``adaptation`` compiled (or ``None``).
        """
        terms = self._bank.terms
        terms._tau0, terms.tau = terms.tau, terms._tau0
        f2, f3, codes = self._empty
        theta, phi, torque, tanh_v = f3, f3, f2, f2
        if adaptation is not None:
            a = adaptation
            theta, phi, torque, codes = a.theta, a._phi, a._torque, a._codes
            # tanh(v / v_s) by numpy (0 before the reversal), as the adaptation's own step takes it
            tanh_v = a.coulomb_regressor(v_h) if a._coulomb else torque
        self._kernels.command_step(
            _writable(tau_cmd), lo, hi, tau_obs,
            friction is not None,
            f2 if friction is None else _writable(np.broadcast_to(friction, lo.shape)),
            adaptation is not None, theta, v_h, tanh_v, codes, phi, torque,
            terms.tau, terms._tau0,
        )  # fmt: skip


def _writable(x: np.ndarray) -> np.ndarray:
    """``x`` as a C-contiguous, writable float64 array (a kernel's signature), copied if not."""
    if type(x) is np.ndarray and x.dtype == np.float64 and x.flags.carray:
        return x  # C-contiguous, aligned and writable already
    return np.require(x, np.float64, ("C", "W"))
