"""Tracking metrics of one run: RMSE, peak error and disturbance recovery.

All metrics come from the true state of the arm (``q`` and ``ee_pos``), never
from the measurement, so a sensor disturbance shows as the error it makes the
controller cause. With ``e(t) = ||ee_ref(t) - ee_pos(t)||`` the Cartesian error
norm in m and the samples uniform in time (one per control step):

* ``rmse_m = sqrt(mean(e^2))`` over the whole run; ``rmse_after_transient_m``
  over ``t >= transient_s``; ``rmse_undisturbed_m`` over ``t >= transient_s``
  outside every disturbance's and every injected fault's interval (onset to
  recovery, or to the end of its window when it never recovers; a fault's onset
  and end are its ``fault_onset`` and ``fault_end`` events, paired and windowed as
  a disturbance's, and a permanent fault's interval lasts to the end of the run).
* ``joint_rmse_rad[j] = sqrt(mean((q_ref_j - q_j)^2))`` per joint.
* Per disturbance (an onset event paired with the next end event of the same
  injection point and joint): the window runs from the onset to the earliest of
  the next other onset at or after its end (overlapping disturbances share a
  window), ``end + post_window_s`` and the end of the run.
  ``peak_error_m`` is ``max e`` over the window. The band is
  ``band_m = max(band_factor * rms(e over baseline), band_floor_m)``, the
  baseline being the last ``baseline_window_s`` worth of samples before onset
  that lie after the transient and outside earlier disturbances' intervals
  (transient samples only when nothing else precedes the onset; no samples at
  all leave the floor). ``recovery_s`` is counted from the
  disturbance's **end** (the seed's disturbances are steps held for a given
  duration, during which a reference step cannot be tracked away): the first
  time ``t_r >= end`` from which ``e <= band_m`` for at least ``hold_s``, minus
  ``end``, with the band crossing interpolated linearly between samples; 0 when
  the error is inside the band at the end. ``recovery_s`` is ``None`` when the
  error does not settle within the window, when the disturbance has no end
  event (permanent), or when the window holds non-finite samples.

Every value is a Python ``float``, ``int``, ``str``, ``None`` or a list/dict of
them, so the result serialises with :func:`json.dumps` as strict JSON.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass
from typing import Any

import numpy as np

from fdi.errors import ConfigError, LogFormatError
from fdi.records import NO_JOINT, Event, Run

__all__ = [
    "INJECTION_POINTS",
    "DisturbanceWindow",
    "MetricSettings",
    "disturbance_windows",
    "injection_point",
    "tracking_metrics",
]

#: Injection points a disturbance event's message may name.
INJECTION_POINTS = ("reference", "actuator", "sensor")

_ONSET = "disturbance_onset"
_END = "disturbance_end"
#: Event kinds of an injected fault's onset and end (see fdi.sim.assemble).
_FAULT = ("fault_onset", "fault_end")
#: Tolerance when comparing event times with sample times, s (event times are
#: computed as ``k * dt`` and may differ from ``t[k]`` in the last bits).
_EPS = 1e-9


@dataclass(frozen=True)
class MetricSettings:
    """Parameters of :func:`tracking_metrics`.

    Attributes:
        transient_s: Initial transient excluded from the ``*_after_transient``
            and ``rmse_undisturbed_m`` metrics and from disturbance baselines, s.
        band_factor: Recovery band as a multiple of the pre-disturbance RMS error.
        band_floor_m: Smallest recovery band, m.
        hold_s: How long the error must stay inside the band to count as
            recovered, s.
        baseline_window_s: Length of the pre-onset window whose RMS error sets
            the band, s.
        post_window_s: Longest time after a disturbance's end searched for the
            peak and the recovery, s.
    """

    transient_s: float = 0.1
    band_factor: float = 2.0
    band_floor_m: float = 1e-3
    hold_s: float = 0.02
    baseline_window_s: float = 0.1
    post_window_s: float = 2.0

    def __post_init__(self) -> None:
        for name in ("transient_s", "hold_s"):
            value = getattr(self, name)
            if not (math.isfinite(value) and value >= 0.0):
                raise ConfigError(f"must be finite and >= 0, got {value}", key=name)
        for name in ("band_factor", "band_floor_m", "baseline_window_s", "post_window_s"):
            value = getattr(self, name)
            if not (math.isfinite(value) and value > 0.0):
                raise ConfigError(f"must be finite and > 0, got {value}", key=name)


@dataclass(frozen=True)
class DisturbanceWindow:
    """One disturbance of a run, its onset paired with its end.

    Attributes:
        index: Position among the run's disturbances, from 1, in onset order.
        point: Injection point (``"reference"``, ``"actuator"``, ``"sensor"``; a
            fault's type for a fault window), the onset event's ``channel``.
        joint: URDF name of the joint, ``None`` when it concerns no single joint.
        value: Size from the onset event (m, N·m or rad by injection point).
        onset: Onset time, s.
        end: End time, s; ``None`` when the run has no end event for it.
        limit: End of the analysis window, s (see the module docstring).
    """

    index: int
    point: str
    joint: str | None
    value: float
    onset: float
    end: float | None
    limit: float


def injection_point(event: Event) -> str:
    """Return the injection point of a disturbance or fault event: its ``channel``.

    Args:
        event: A ``disturbance_*`` event (channel one of :data:`INJECTION_POINTS`) or
            a ``fault_*`` event (channel its fault type).

    Returns:
        ``event.channel``, or ``""`` when the event names none.
    """
    return event.channel or ""


def disturbance_windows(
    events: list[Event],
    t_final: float,
    post_window_s: float = 2.0,
    *,
    kinds: tuple[str, str] = (_ONSET, _END),
) -> list[DisturbanceWindow]:
    """Pair disturbance onsets with their ends and bound their analysis windows.

    An onset pairs with the first later, unpaired ``disturbance_end`` of the same
    injection point and joint. Ends without an onset are ignored.

    Args:
        events: The run's events.
        t_final: Time of the run's last sample, s.
        post_window_s: Longest window after a disturbance's end, s.
        kinds: Event kinds of an onset and of an end (``("fault_onset",
            "fault_end")`` pairs the injected faults the same way).

    Returns:
        The disturbances in onset order.
    """
    ordered = sorted(events, key=lambda ev: ev.time)
    onsets = [ev for ev in ordered if ev.kind == kinds[0]]
    ends = [ev for ev in ordered if ev.kind == kinds[1]]
    used = [False] * len(ends)
    paired: list[tuple[Event, float | None]] = []
    for on in onsets:
        key = (injection_point(on), on.joint)
        end: float | None = None
        for k, ev in enumerate(ends):
            if not used[k] and ev.time >= on.time and (injection_point(ev), ev.joint) == key:
                used[k] = True
                end = float(ev.time)
                break
        paired.append((on, end))
    onset_times = np.array([on.time for on, _ in paired], dtype=float)
    windows = []
    for i, (on, end) in enumerate(paired):
        stop = t_final if end is None else end
        limit = min(t_final, stop + post_window_s)
        # other disturbances starting at or after this one's end close its window
        others = np.delete(onset_times, i)
        later = others[others >= stop - _EPS]
        if later.size:
            limit = min(limit, float(later.min()))
        windows.append(
            DisturbanceWindow(
                index=i + 1,
                point=injection_point(on),
                joint=on.joint,
                value=float(on.value),
                onset=float(on.time),
                end=end,
                limit=float(max(limit, on.time)),
            )
        )
    return windows


def tracking_metrics(run: Run, *, settings: MetricSettings | None = None) -> dict[str, Any]:
    """Compute the tracking metrics of one run (definitions in the module docstring).

    Args:
        run: The run; uses ``t``, ``q``, ``q_ref``, ``ee_pos``, ``ee_ref``,
            ``tau_cmd`` and ``events``.
        settings: Metric parameters; defaults to :class:`MetricSettings()`.

    Returns:
        A JSON-compatible dict with keys ``status``, ``n_steps``, ``dt_s``,
        ``duration_s``, ``rmse_m``, ``peak_error_m``, ``peak_time_s``,
        ``rmse_after_transient_m``, ``peak_error_after_transient_m``,
        ``rmse_undisturbed_m``, ``joint_rmse_rad``, ``joint_peak_error_rad``,
        ``tau_cmd_rms_nm``, ``tau_cmd_peak_nm`` (lists over joints),
        ``disturbances`` (list of dicts with ``index``, ``point``, ``joint`` (URDF
        name, ``"none"`` for no single joint),
        ``value``, ``onset_s``, ``end_s``, ``window_end_s``, ``baseline_rms_m``,
        ``band_m``, ``peak_error_m``, ``peak_time_s``, ``recovery_s``) and
        ``settings``. A value is ``None`` where its samples are empty or not finite.

    Raises:
        LogFormatError: When the run's arrays have inconsistent shapes or its
            time axis is not increasing.
    """
    s = settings if settings is not None else MetricSettings()
    t = _check_run(run)
    n = t.shape[0]
    e = np.linalg.norm(np.asarray(run.ee_ref, float) - np.asarray(run.ee_pos, float), axis=1)
    ej = np.asarray(run.q_ref, float) - np.asarray(run.q, float)
    tau = np.asarray(run.tau_cmd, float)
    windows = disturbance_windows(run.events, float(t[-1]), s.post_window_s)
    faults = disturbance_windows(run.events, float(t[-1]), s.post_window_s, kinds=_FAULT)

    dt = float(np.median(np.diff(t))) if n > 1 else None  # the sample period, s
    after = t >= s.transient_s - _EPS
    excluded = np.zeros(n, dtype=bool)  # from each onset to its recovery or window end
    dist_rows = []
    for w in windows:
        row = _disturbance_row(t, e, w, excluded, s, dt)
        dist_rows.append(row)
        recovery = row["recovery_s"]
        stop = w.limit if recovery is None or w.end is None else w.end + recovery
        excluded |= (t >= w.onset - _EPS) & (t < max(stop, w.onset) - _EPS)
        if recovery is None and w.limit >= t[-1] - _EPS:
            excluded[t >= w.onset - _EPS] = True
    undisturbed = after & ~excluded
    for w in faults:  # the same interval for an injected fault, kept out of the rows
        row = _disturbance_row(t, e, w, ~undisturbed, s, dt)
        recovery = row["recovery_s"]
        stop = w.limit if recovery is None or w.end is None else w.end + recovery
        undisturbed &= ~((t >= w.onset - _EPS) & (t < max(stop, w.onset) - _EPS))
        if recovery is None and w.limit >= t[-1] - _EPS:
            undisturbed[t >= w.onset - _EPS] = False

    peak_i = _argmax(e)
    return {
        "status": str(run.status),
        "n_steps": int(n),
        "dt_s": dt,
        "duration_s": float(t[-1] - t[0]),
        "rmse_m": rms_or_none(e),
        "peak_error_m": _max(e),
        "peak_time_s": None if peak_i is None else float(t[peak_i]),
        "rmse_after_transient_m": rms_or_none(e[after]),
        "peak_error_after_transient_m": _max(e[after]),
        "rmse_undisturbed_m": rms_or_none(e[undisturbed]),
        "joint_rmse_rad": [rms_or_none(ej[:, j]) for j in range(ej.shape[1])],
        "joint_peak_error_rad": [_max(np.abs(ej[:, j])) for j in range(ej.shape[1])],
        "tau_cmd_rms_nm": [rms_or_none(tau[:, j]) for j in range(tau.shape[1])],
        "tau_cmd_peak_nm": [_max(np.abs(tau[:, j])) for j in range(tau.shape[1])],
        "disturbances": dist_rows,
        "settings": asdict(s),
    }


def _disturbance_row(
    t: np.ndarray,
    e: np.ndarray,
    w: DisturbanceWindow,
    excluded: np.ndarray,
    s: MetricSettings,
    dt: float | None,
) -> dict[str, Any]:
    """Peak, band and recovery of one disturbance; ``excluded`` marks earlier ones.

    ``dt`` is the median sample period, s (``None`` for a single sample).
    """
    n = t.shape[0]
    i0 = int(np.searchsorted(t, w.onset - _EPS, side="left"))
    i1 = n if w.limit >= t[-1] - _EPS else int(np.searchsorted(t, w.limit - _EPS, side="left"))
    # baseline: the last baseline_window_s of undisturbed samples before onset,
    # after the transient when there are any
    before = (t < w.onset - _EPS) & ~excluded
    idx = np.flatnonzero(before & (t >= s.transient_s - _EPS))
    if idx.size == 0:
        idx = np.flatnonzero(before)
    period = dt if dt is not None else s.baseline_window_s
    count = max(1, int(round(s.baseline_window_s / period)))
    baseline = rms_or_none(e[idx[-count:]])
    band = s.band_floor_m if baseline is None else max(s.band_factor * baseline, s.band_floor_m)
    peak_i = _argmax(e[i0:i1])
    recovery = None if w.end is None else _recovery(t, e, w.end, i1, band, s.hold_s)
    return {
        "index": w.index,
        "point": w.point,
        "joint": NO_JOINT if w.joint is None else w.joint,
        "value": w.value,
        "onset_s": w.onset,
        "end_s": w.end,
        "window_end_s": w.limit,
        "baseline_rms_m": baseline,
        "band_m": float(band),
        "peak_error_m": None if peak_i is None else float(e[i0 + peak_i]),
        "peak_time_s": None if peak_i is None else float(t[i0 + peak_i]),
        "recovery_s": recovery,
    }


def _recovery(
    t: np.ndarray, e: np.ndarray, end: float, i1: int, band: float, hold: float
) -> float | None:
    """Time from ``end`` until ``e`` enters ``band`` and stays for ``hold`` (before ``i1``)."""
    j0 = int(np.searchsorted(t, end - _EPS, side="left"))
    seg = e[j0:i1]
    if seg.size == 0 or not np.all(np.isfinite(seg)):
        return None
    inside = seg <= band
    # starts and ends (inclusive) of runs of consecutive in-band samples
    edges = np.diff(np.concatenate(([0], inside.astype(np.int8), [0])))
    starts = np.flatnonzero(edges == 1)
    stops = np.flatnonzero(edges == -1) - 1
    ok = t[j0 + stops] - t[j0 + starts] >= hold - _EPS
    if not ok.any():
        return None
    k = j0 + int(starts[np.argmax(ok)])
    t_cross = float(t[k])
    if k > 0 and np.isfinite(e[k - 1]) and e[k - 1] > band:
        # linear interpolation of the crossing e = band between samples k-1 and k
        frac = (e[k - 1] - band) / (e[k - 1] - e[k])
        t_cross = float(t[k - 1] + frac * (t[k] - t[k - 1]))
    return max(t_cross - end, 0.0)


def _check_run(run: Run) -> np.ndarray:
    """Validate the arrays the metrics use and return ``t`` as floats."""
    t = np.asarray(run.t, dtype=float)
    name = run.name or "<unnamed>"
    if t.ndim != 1 or t.shape[0] < 1:
        raise LogFormatError(f"run {name!r}: t must be a non-empty 1-D array, got shape {t.shape}")
    n = t.shape[0]
    if n > 1 and not np.all(np.diff(t) > 0):
        raise LogFormatError(f"run {name!r}: t must be strictly increasing")
    nv = np.shape(run.q)[1] if np.ndim(run.q) == 2 else -1
    expected = {
        "q": (n, nv),
        "q_ref": (n, nv),
        "tau_cmd": (n, nv),
        "ee_pos": (n, 3),
        "ee_ref": (n, 3),
    }
    for key, shape in expected.items():
        got = np.shape(getattr(run, key))
        if got != shape or nv < 1:
            raise LogFormatError(
                f"run {name!r}: {key} has shape {got}, expected {shape} (n = len(t), nv = joints)"
            )
    return t


def rms_or_none(x: np.ndarray) -> float | None:
    """Root mean square, or ``None`` when empty or not finite."""
    if x.size == 0:
        return None
    value = float(np.sqrt(np.mean(np.square(x))))
    return value if math.isfinite(value) else None


def _max(x: np.ndarray) -> float | None:
    """Maximum, or ``None`` when empty or not finite."""
    if x.size == 0 or not np.all(np.isfinite(x)):
        return None
    return float(np.max(x))


def _argmax(x: np.ndarray) -> int | None:
    """Index of the maximum, or ``None`` when empty or not finite."""
    if x.size == 0 or not np.all(np.isfinite(x)):
        return None
    return int(np.argmax(x))
