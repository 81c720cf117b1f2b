"""The regular step of a compiled diagnosis: three kernel calls and one Pinocchio call.

A compiled :class:`~fdi.monitor.pipeline.BatchDiagnosis` whose observers and detectors
the fused calls cover (:mod:`fdi.monitor.fused`) runs each step ``k > 0`` as
:class:`RegularStep`: the terms' intake of the sample
(:func:`~fdi.monitor._regular_kernel.intake_step`), one RNEA call (and ``M(q)`` when
due) through :class:`fdi.robot.Robot`, then one kernel from the one-step residual to
the detectors' alarms (:func:`~fdi.monitor._regular_kernel.measure_step`: the
observers, the re-basing's correction, the adaptation's hold and update, the
excursion test, the consistency residual, the detectors' inputs and the detectors),
and one for the command and the isolator's history
(:func:`~fdi.monitor._regular_kernel.command_record_step`). The onsets of an alarm,
the isolation and the re-basing stay in Python, called only when something is due.

The kernels run the per-part kernels on the same state in the same order, so a
regular step equals the fused calls' (and one kernel call per part) bit for bit.
What it does not cover runs the fused calls for that step: the first step, a row
re-based on a payload or on friction (or a batch re-based on some rows only), a
sample not ``(B, nv)``; and for the whole run a diagnosis with a
rate-bounded adaptation (finite ``max_rate``), a detector outside the fused call,
or detector inputs from more than two sets of outputs.
"""

from __future__ import annotations

import functools
from types import ModuleType
from typing import TYPE_CHECKING, Any

import numpy as np

from fdi.monitor.fused import _writable

if TYPE_CHECKING:
    from fdi.monitor.pipeline import BatchDiagnosis

__all__ = ["RegularStep"]

#: The outputs a detector's input is filled from, by name, and their kernel codes.
_CODES = {"residual": 0, "d_hat": 1, "d_std": 2, "consistency": 3, "nis": 4}


class RegularStep:
    """The arguments of the regular step's kernels, gathered once (see the module docstring).

    Build it with :meth:`of`, which returns ``None`` for a diagnosis it does not cover.

    Args:
        kernels: :mod:`fdi.monitor._regular_kernel`.
        diag: The diagnosis, with its fused observers and (when it detects) detectors.
        fills: Up to two ``(buffer, codes)``: each detector input buffer and the codes of
            the outputs it is filled from, in column order.
    """

    def __init__(
        self,
        kernels: ModuleType,
        diag: BatchDiagnosis,
        fills: list[tuple[np.ndarray, np.ndarray]],
    ) -> None:
        self._kernels, self._diag = kernels, diag
        observe = diag._observe
        if observe is None or observe._kf is None or observe._mo is None:
            raise TypeError("the regular step needs the fused observers")
        self._kf, self._mo = observe._kf, observe._mo
        self._terms = diag.bank.terms
        self._robot = self._terms.robot
        batch = diag.batch
        self._shape = (batch, diag.nv)
        self._inv_dt = 1.0 / diag.dt
        none = np.zeros((1, 1)), np.zeros(0, dtype=np.int64)
        self._fills = [*fills, none, none][:2]
        self._fused = diag._fused
        placeholders = kernels.detect_placeholders()
        self._placeholders = (
            *placeholders[0],
            *placeholders[1],
            *placeholders[2],
            *placeholders[3],
        )
        self._track = diag.adaptation is not None and diag._primary >= 0
        self._scratch = [np.zeros(batch, dtype=np.bool_) for _ in range(3)]
        self._empty = np.zeros((1, 1)), np.zeros((1, 1, 1)), np.zeros(1, dtype=np.int64)
        self._detectors: tuple[Any, ...] | None = None  # the detector arguments of the table
        self._tab = self._const = self._command = np.zeros((0, 5), dtype=np.int64)
        self._alive: list[np.ndarray] = []  # every array a table points into
        self._samples = (np.zeros(0), np.zeros(0))  # the last measure's y_q, y_v, contiguous
        #: Steps the regular kernels measured.
        self.steps = 0

    @classmethod
    def of(cls, kernels: ModuleType, diag: BatchDiagnosis) -> RegularStep | None:
        """The regular step of ``diag``, or ``None`` when it does not cover the diagnosis."""
        adaptation = diag.adaptation
        if diag._observe is None:
            return None
        if adaptation is not None and (not adaptation.compiled or adaptation._step_max is not None):
            return None
        if diag._detect and (diag._fused is None or diag._fused.rest):
            return None
        out_r, out_dh, out_ds, out_nis = diag._observe._series
        series = {0: out_r, 1: out_dh, 2: out_ds, 3: diag.consistency, 4: out_nis}
        fills = []
        for watches, buf in diag._inputs.items():
            codes = [_CODES.get(name, -1) for name in watches]
            if -1 in codes or any(
                diag.outputs[n] is not series[c] for n, c in zip(watches, codes, strict=True)
            ):
                return None
            fills.append((buf, np.array(codes, dtype=np.int64)))
        if len(fills) > 2:
            return None
        return cls(kernels, diag, fills)

    def __reduce_ex__(self, protocol: object) -> Any:
        """Not copied: its tables point into this diagnosis's arrays."""
        raise TypeError("a regular step is not copied: its tables point into its diagnosis")

    def _build(self, detectors: tuple[Any, ...]) -> None:
        """The kernels' tables of arrays and constants, on ``detectors`` (``detect_step``'s)."""
        kf, mo, diag, terms = self._kf, self._mo, self._diag, self._terms
        records = diag._observe._series if diag._observe is not None else ()
        f2, f3, i1 = self._empty
        b1 = np.zeros(1, dtype=np.bool_)
        a, hold, rb, z = diag.adaptation, diag._hold, diag._rebaser, diag._z_noise
        if a is not None:
            adapt = [a.theta, a._p, a._phi, a._phi_f, a._trace0, a._scratch]
        else:
            adapt = [f3, np.zeros((1, 1, 1, 1)), f3, f3, f2, np.zeros((2, 1))]
        held = [hold._open, hold._start, hold._last] if hold is not None else [b1, f2[0], f2[0]]
        z_arrays = [np.ascontiguousarray(x, dtype=np.float64) for x in z] if z else [f2[0]] * 2
        (buf_a, codes_a), (buf_b, codes_b) = self._fills
        primary_log = diag._alarm_log[diag._primary] if self._track else np.zeros((1, 1, 1), bool)
        use, pos = (self._fused.use, self._fused.pos) if self._fused else (np.zeros(4, bool), i1)
        ms = diag._scale
        scaled = (
            [ms._v_prev, ms._v_f, ms._a_f, ms._cv2, ms._ca2, ms.scale]
            if ms is not None
            else [f2] * 6
        )
        arrays = [
            terms.raw, terms.measured, terms.mass, kf._a, kf._c, kf._d, kf._e, kf._dh, kf._y,
            kf._s, kf._nis, kf._q_pp, kf._q_dd_diag, kf._r, kf._var_v, kf._residual, kf._d_std,
            mo._residual, mo._kdt, *records,
            rb._c_f if rb is not None else f2, rb.offset if rb is not None else f2,
            *adapt, *held, *self._scratch, diag._primary_alarm, diag._excursion, diag._isolated,
            *z_arrays, diag.consistency, diag._prev_q, diag._prev_v, buf_a, codes_a, buf_b,
            codes_b, primary_log, use, pos,
            *(x for x in detectors if isinstance(x, np.ndarray)),
            diag._v_held, *scaled, diag._r_iso,
        ]  # fmt: skip
        scalars = [float(x) for x in detectors if not isinstance(x, np.ndarray)]
        gap, limit = (hold._gap, hold._hold) if hold is not None else (0.0, 0.0)
        const = [
            kf.dt, self._inv_dt, diag._w, rb._kdt if rb is not None else 0.0, a is not None,
            a._kdt if a is not None else 0.0, a._lam if a is not None else 1.0, gap, limit,
            z is not None, diag.spec.adaptation.hold_level, *scalars, ms is not None,
            ms._inv_dt if ms is not None else 0.0, ms._kdt if ms is not None else 0.0,
        ]  # fmt: skip
        k = self._kernels
        self._tab = _table(k.MEASURE, arrays)
        self._const = np.array(const, dtype=np.float64)
        if self._const.size != len(k.CONSTANTS):
            raise TypeError(f"{len(k.CONSTANTS)} constants, got {self._const.size}")
        theta, phi, torque, codes = (
            (a.theta, a._phi, a._torque, a._codes) if a else (f3, f3, f2, i1)
        )
        command = [
            diag._tau_lo, diag._tau_hi, diag._tau_obs, theta, diag._v_held, codes, phi, torque,
            *diag._recent._arrays, diag.residual if ms is None else diag._r_iso[None], diag.nis,
        ]  # fmt: skip
        self._command = _table(k.COMMAND, command)
        self._alive = arrays + command
        self._detectors = detectors

    def prepare(self) -> None:
        """Build the kernels' tables now, as the first step would (with its diagnosis)."""
        if self._detectors is None:
            self._build(self._fused.args if self._fused is not None else self._placeholders)

    def covers(self, y_q: np.ndarray, y_v: np.ndarray) -> bool:
        """Whether this step (``k > 0``) runs here: the re-basing is none or on joint offsets."""
        if y_q.shape != self._shape or y_v.shape != self._shape or self._terms.step < 0:
            return False
        diag = self._diag
        if diag._scale is not None and not diag._scale._started:
            return False
        if diag.adaptation is not None and not diag.adaptation.compiled:
            return False  # switched to numpy since: its arrays may be replaced
        rb = diag._rebaser
        if rb is None or not rb._every:
            # no row re-based (every row when any, on one row)
            return rb is None or self._shape[0] == 1 or not rb.any
        return not (rb._any_payload or rb._any_friction)

    def measure(self, k: int, i: int, y_q: np.ndarray, y_v: np.ndarray) -> int:
        """Step ``k``'s measure half into slot ``i``; return the fused detectors' alarm mask."""
        diag, terms, kernels, fused = self._diag, self._terms, self._kernels, self._fused
        t = k * diag.dt
        watch = diag._detect and k >= diag._warmup
        detectors = fused.before(t) if fused is not None and watch else self._detectors
        if detectors is not self._detectors or detectors is None:
            # the first step, or the detectors' arguments taken again (a restart): the
            # tables are built again only if an array or a constant among them changed
            old = self._detectors
            if detectors is None or old is None or not _same(detectors, old):
                self._build(fused.args if fused is not None else self._placeholders)
            else:
                self._detectors = detectors
        y_q = np.ascontiguousarray(y_q, dtype=np.float64)
        y_v = np.ascontiguousarray(y_v, dtype=np.float64)
        self._samples = (diag._y_q, diag._y_v) = (y_q, y_v)
        # swap buffers: what was step k is now step k - 1
        terms._q0, terms.q = terms.q, terms._q0
        terms._v0, terms.v = terms.v, terms._v0
        terms.step = step = terms.step + 1
        kernels.intake_step(
            y_q, y_v, diag._hold_v, diag._v_held, terms.q, terms.v, terms._q0, terms._v0,
            terms._acc, terms.measured, self._inv_dt,
        )  # fmt: skip
        every = terms.mass_every
        terms.mass_updated = due = bool(every) and step % every == 0
        if due:
            terms._mass()  # M(q_k), CRBA
        # RNEA(q_{k-1}, v_{k-1}, a_{k-1}) (Pinocchio; one row: its single-state call)
        if self._shape[0] == 1:
            rnea = self._robot.inverse_dynamics(terms._q0[0], terms._v0[0], terms._acc[0])
            rnea = rnea.reshape(self._shape)
        else:
            rnea = np.ascontiguousarray(
                self._robot.inverse_dynamics(terms._q0, terms._v0, terms._acc)
            )
        rb = diag._rebaser
        mask = int(
            kernels.measure_step(
                self._tab, self._const, rnea, terms.tau, y_q, y_v, i, t,
                step % self._kf.mass_every == 0, rb is not None and rb._every, watch,
                self._track and watch,
            )
        )  # fmt: skip
        if fused is not None and watch:
            fused.after()
        self.steps += 1
        return mask

    def command(self, k: int, i: int, tau_cmd: np.ndarray) -> None:
        """Step ``k``'s command half (slot ``i``): the observers' torque, the isolator's history."""
        diag, terms = self._diag, self._terms
        if self._detectors is None:  # the tables: built at the first regular measure
            self._build(self._fused.args if self._fused is not None else self._placeholders)
        terms._tau0, terms.tau = terms.tau, terms._tau0
        f2 = self._empty[0]
        a, v_h, tanh_v = diag.adaptation, diag._v_held, f2
        if a is not None and a._coulomb:
            # tanh(v / v_s) by numpy (0 before the reversal), as the adaptation's own step takes it
            tanh_v = a.coulomb_regressor(v_h)
        friction = diag._friction(v_h) if diag._friction is not None else None
        self._kernels.command_record_step(
            self._command, _writable(tau_cmd), friction is not None,
            f2 if friction is None else _writable(np.broadcast_to(friction, self._shape)),
            a is not None, tanh_v, terms.tau, terms._tau0, diag._detect, k % diag._recent.size,
            i, i if diag._scale is None else 0, *self._contiguous(diag._y_q, diag._y_v),
        )  # fmt: skip

    def _contiguous(self, y_q: np.ndarray, y_v: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """The step's samples as C-contiguous float64 arrays (those :meth:`measure` took)."""
        if self._samples[0] is y_q and self._samples[1] is y_v:
            return self._samples
        return np.ascontiguousarray(y_q, dtype=np.float64), np.ascontiguousarray(
            y_v, dtype=np.float64
        )


def _same(new: tuple[Any, ...], old: tuple[Any, ...]) -> bool:
    """Whether two detector argument tuples hold the same arrays and equal constants."""
    if len(new) != len(old):
        return False
    for a, b in zip(new, old, strict=True):
        if isinstance(a, np.ndarray) or isinstance(b, np.ndarray):
            if a is not b:
                return False
        elif float(a) != float(b):
            return False
    return True


@functools.lru_cache(maxsize=8)
def _entries(layout: tuple[str, ...]) -> tuple[tuple[np.dtype[Any], int, str], ...]:
    """A table's ``layout`` parsed: each entry's dtype, dimensions and name."""
    kinds = {"f": np.float64, "b": np.bool_, "i": np.int64}
    out = []
    for entry in layout:
        kind, name = entry.split()
        out.append((np.dtype(kinds[kind[0]]), int(kind[1]), name))
    return tuple(out)


def _table(layout: tuple[str, ...], arrays: list[np.ndarray]) -> np.ndarray:
    """A kernel's table ``(n, 5)``: each array's data address and shape, checked against ``layout``.

    Raises:
        TypeError: If an array is not of its entry's dtype and dimensions, C-contiguous.
    """
    if len(arrays) != len(layout):
        raise TypeError(f"the table holds {len(layout)} arrays, got {len(arrays)}")
    rows = []
    for (dtype, ndim, name), x in zip(_entries(layout), arrays, strict=True):
        if x.dtype != dtype or x.ndim != ndim or not x.flags.c_contiguous:
            raise TypeError(
                f"{name}: must be a C-contiguous {ndim}-d {dtype} array, got {x.ndim}-d {x.dtype}"
            )
        rows.append([x.ctypes.data, *x.shape, *(0,) * (4 - ndim)])  # address, shape, 0s
    return np.array(rows, dtype=np.int64).reshape(len(arrays), 5)
