"""The series a run's residual figures draw: fault windows, the χ² statistic, detector rows.

What :mod:`fdi.analysis.residual_figures` draws, computed from a :class:`~fdi.records.Run`
without any plotting:

- :func:`fault_windows`: the ground-truth fault windows from ``run.labels``;
- :func:`chi2_statistic`: the χ² detector's statistic, the NIS summed over
  ``chi2_window`` samples after the detectors' warm-up, and its threshold;
- :func:`has_diagnosis`: whether a run carries the diagnosis series at all;

and private readers of ``run.metadata["diagnosis"]`` and ``run.metrics`` (control
period, warm-up, threshold band, detector names, false alarms, joint names).
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

import numpy as np

from fdi.errors import ConfigError
from fdi.faults import fault_type_of_code
from fdi.records import Run

__all__ = ["FaultWindow", "chi2_statistic", "fault_windows", "has_diagnosis"]

_CHANNEL_KEYS = ("threshold", "offset", "scale")


@dataclass(frozen=True)
class FaultWindow:
    """A stretch of steps during which one joint carries one ground-truth label.

    Attributes:
        joint: Joint index from 1.
        fault_type: The label's fault type.
        onset: Time of the first labelled step, s.
        end: Time of the first step after it (healthy or another label), or
            ``t[-1] + dt`` when the label lasts to the end of the run, s.
        start_step: Index of the first labelled step.
        stop_step: Index one past the last labelled step.
    """

    joint: int
    fault_type: str
    onset: float
    end: float
    start_step: int
    stop_step: int


def has_diagnosis(run: Run) -> bool:
    """Whether ``run`` carries the diagnosis series (residual, d_hat, d_std, nis, labels)."""
    series = (run.residual, run.d_hat, run.d_std, run.nis, run.labels)
    return run.n_steps > 0 and all(s is not None for s in series)


def fault_windows(run: Run) -> list[FaultWindow]:
    """Ground-truth fault windows of ``run`` from ``run.labels``, by onset then joint.

    A window is a maximal run of consecutive steps with the same non-zero label
    code on one joint. Labels read back from a log (float64) are rounded.

    Raises:
        ConfigError: When the run has no labels or a label names no fault type.
    """
    if run.labels is None:
        raise ConfigError(f"run {run.name!r} carries no fault labels", key="labels")
    codes = np.rint(np.nan_to_num(np.asarray(run.labels, dtype=float))).astype(np.int64)
    t = np.asarray(run.t, dtype=float)
    n = t.shape[0]
    dt = _dt(run)
    out: list[FaultWindow] = []
    for j in range(codes.shape[1]):
        col = codes[:, j]
        # boundaries where the code changes: k with col[k] != col[k-1]
        change = np.flatnonzero(np.diff(col)) + 1
        starts = np.concatenate([[0], change])
        stops = np.concatenate([change, [n]])
        for a, b in zip(starts.tolist(), stops.tolist(), strict=True):
            code = int(col[a])
            if code == 0:
                continue
            try:
                ftype = fault_type_of_code(code)
            except ValueError as e:
                raise ConfigError(f"run {run.name!r}: {e}", key=f"labels[{a}, {j}]") from e
            end = float(t[b]) if b < n else float(t[-1]) + dt
            out.append(FaultWindow(j + 1, ftype, float(t[a]), end, a, b))
    out.sort(key=lambda w: (w.onset, w.joint))
    return out


def chi2_statistic(run: Run) -> tuple[np.ndarray, float | None]:
    """The χ² detector's statistic along the run and its threshold.

    With ``W = chi2_window``, offset ``o`` and scale ``s`` from
    ``run.metadata["diagnosis"]["detectors"]["chi2"]`` (0 and 1 when the run had
    no χ² detector), and the detectors' warm-up ``k₀ = ceil(5 / (K dt))`` steps
    (``K`` the momentum gain)::

        s_k = Σ_{i=max(k₀, k-W+1)}^{k} (ε_i - o) / s     for k >= k₀, else 0

    where a NaN ``ε_i`` counts 0; this is the statistic the online detector
    compares with its threshold.

    Returns:
        ``(s, h)``: the statistic ``(n,)`` and the threshold ``h``, or ``None``
        when the run had no calibrated χ² detector.

    Raises:
        ConfigError: When the run has no NIS series.
    """
    if run.nis is None:
        raise ConfigError(f"run {run.name!r} carries no NIS series", key="nis")
    meta = _diagnosis_meta(run)
    window = int(meta.get("chi2_window", 1) or 1)
    k0 = _warmup_steps(run)
    chi2 = (meta.get("detectors") or {}).get("chi2") or {}
    offset = float(_first(chi2.get("offset"), 0.0))
    scale = float(_first(chi2.get("scale"), 1.0))
    h = _first(chi2.get("threshold"), None)
    nis = np.asarray(run.nis, dtype=float).reshape(-1)
    z = (nis - offset) / scale
    z[np.isnan(z)] = 0.0
    z[:k0] = 0.0
    if window == 1:
        return z, None if h is None else float(h)
    # s_k = C_k - C_{k-W} with the running sum C_k = C_{k-1} + z_k
    csum = np.cumsum(z)
    stat = csum - np.concatenate([np.zeros(window), csum])[: csum.size]
    return stat, None if h is None else float(h)


# -- reading the metadata and metrics ------------------------------------------------------------


def _diagnosis_meta(run: Run) -> Mapping[str, Any]:
    meta = run.metadata.get("diagnosis")
    return meta if isinstance(meta, Mapping) else {}


def _dt(run: Run) -> float:
    """Control period, s: ``metadata["dt"]``, else the first time step."""
    dt = run.metadata.get("dt")
    if isinstance(dt, int | float) and dt > 0:
        return float(dt)
    return float(run.t[1] - run.t[0]) if run.n_steps > 1 else 1e-3


def _warmup_steps(run: Run) -> int:
    """Steps before the detectors watch, ``ceil(5 / (K dt))`` (0 without a momentum gain)."""
    gain = float(_diagnosis_meta(run).get("momentum_gain", 0.0) or 0.0)
    return int(math.ceil(5.0 / gain / _dt(run))) if gain > 0 else 0


def _first(x: Any, default: Any) -> Any:
    """The first element of a per-channel list (or the value itself), else ``default``."""
    if isinstance(x, list | tuple):
        return x[0] if x else default
    return default if x is None else x


def _threshold_band(run: Run) -> tuple[np.ndarray, np.ndarray] | None:
    """Residual band ``offset ± h·scale`` per joint of the threshold detector, N·m."""
    det = (_diagnosis_meta(run).get("detectors") or {}).get("threshold") or {}
    nv = run.nv
    try:
        h, offset, scale = (np.asarray(det[k], dtype=np.float64)[:nv] for k in _CHANNEL_KEYS)
    except (KeyError, TypeError, ValueError):
        return None
    if not h.shape == offset.shape == scale.shape == (nv,):
        return None
    # |(r - offset) / scale| > h  <=>  r outside offset ± h·scale
    return offset - h * scale, offset + h * scale


def _detector_rows(run: Run) -> list[str]:
    """Detector names: calibrated ones first, then any other with metrics or events."""
    names: list[str] = list((_diagnosis_meta(run).get("detectors") or {}).keys())
    for name in run.metrics.get("detectors") or {}:
        if name not in names:
            names.append(str(name))
    for e in run.events:
        name = (e.detector or "") if e.kind == "detection" else ""
        if name and name not in names:
            names.append(name)
    return names


def _false_alarms(run: Run) -> set[tuple[float, str]]:
    fa = run.metrics.get("false_alarms") or {}
    times, dets = fa.get("times") or [], fa.get("detectors") or []
    return {(round(float(t), 6), str(d)) for t, d in zip(times, dets, strict=False)}
