"""Scoring a run's detections and isolations against the faults injected into it.

:func:`diagnosis_metrics` gives what a run stores in ``run.metrics`` (its
``diagnosis`` entries and ``false_alarms``); :func:`fdi.analysis.pooling.aggregate`
pools the scores of many runs. Pure numpy: the simulator scores every run with it.
These are the toolkit's one definition of a detection, a late alarm and a false
alarm (the README's diagnosis section states the same).

Windows. A fault with onset ``t0`` (the declared ``spec.t``, s) and end ``t1``
(``t0 + duration``, capped at the run's length ``T``; ``T`` for a permanent fault,
whose ``end`` is reported as ``None``) has

* the **active window** ``A = [t0, ta)`` with ``ta = max(t1, t0 + short_window)``
  capped at ``T``: the fault while it acts, and for a fault shorter than
  ``short_window`` (the isolation window, ``diagnosis.isolation_delay``) the
  stated ``short_window`` after its onset;
* the **settling margin** ``S = [ta, ta + m)``: the plant and the observers
  return to their fault-free state after the fault ends (the reading snapping
  back, a drift's offset, the momentum observer's ``1/K`` lag). ``m`` is
  ``grace`` (s), or, given the normalised residuals ``settle_z``, the time until
  they are back in their band, at least ``grace``
  (:func:`fdi.analysis.settling.settle_margins`);
* the **excluded window** ``A ∪ S = [t0, ta + m)``, which is not
  fault-free operation.

Times are compared with a tolerance of 1e-9 s; every window is half-open.

Classification of each alarm (a detection event of the scored detector on any
joint; ``joint`` from 1, 0 for all joints), in time order:

* inside an active window: it is a **detection**. It confirms at most one fault:
  among the faults not yet detected whose active window holds it, the one with
  the **latest onset** (ties: the lowest index), the likeliest cause of a new
  alarm. A repeat, or an alarm of overlapping faults already detected, confirms
  nothing and is counted in those faults' ``n_detections``.
* else inside a settling margin: a **late alarm** of the faults whose margin
  holds it (``n_late``, ``late_time`` of the first), never a detection: an
  alarm raised when a fault ends does not detect it.
* else: a **false alarm**. Alarms before every onset, and after every excluded
  window, are false alarms.

A fault's ``delay`` is its confirming detection's time minus ``t0`` (s) and its
``detector`` that detection's detector; it is detected **in time** (``in_time``)
when ``delay <= deadline`` (:data:`DEADLINE_S`, 0.2 s by default: the one
deadline of the report, the MDF and the figures; ``detected`` says whether it was
detected at all while active).

Re-basing. When the diagnosis re-bases on an estimated fault (a run event of kind
:data:`REBASE_EVENT` at ``r``), a fault's end becomes ``t1 = min(t1, r)`` for the
first ``r > t0``: after the re-basing and its settling margin, alarms are false
alarms of the new state. Without a re-basing, a permanent fault's windows last to
the end of the run, so no alarm after its onset is a false alarm; the blind time
says how long the diagnosis was deaf to anything else meanwhile. A fault whose
window a re-basing ended, and that itself ends later at ``t1' < T`` (a payload put
down again), changes the re-based model once more: its **release window** ``[t1',
tr)`` runs to the first re-basing ``tr > t1'`` (``tr = t1'`` without one), and
with the settling margin after it is excluded from fault-free operation; an alarm
there is a late alarm of the fault (``n_late``), and later ones are false alarms.

Blind time. Given ``in_alarm`` (the diagnosis in alarm at each sample), a fault's
blind span is ``[t0, te)``: ``te`` the first re-basing after ``t0``, else the end of
its settling margin (``T`` for a permanent fault); a fault with a release window
adds ``[t1', tr)`` (``tr`` the end of the margin after ``t1'`` without a re-basing).
Its ``blind_s = Σ dt`` over the samples in alarm within its spans and
``blind_share = blind_s / |spans|``; the run's ``blind_s`` is the same sum over the
union of every fault's spans (0 without faults). An alarm held from 1.0 s to 1.4 s
after an onset at 1.0 s, re-based at 1.4 s, is a blind time of 0.4 s.

False-alarm rate, per hour of fault-free operation: ``fault_free_s = T - |∪
excluded windows ∩ [0, T)|`` and ``rate_per_hour = count / fault_free_s * 3600``
(``None`` when no time is fault-free).

Isolations (any object or mapping with ``time`` s, ``joint`` from 1 or 0/None,
or a URDF name or ``"none"``, and ``fault_class``, a :class:`~fdi.faults.FaultClass`
or its value, and optionally ``confidence``, ``low_confidence``, ``margin`` and
``attempt``, 1 unless given) are matched to
detected faults in the order of their confirming detections: each fault takes the
first isolation not yet taken with ``t_det <= time < ta + settle_margin``.
``joint_correct`` compares the isolated joint with the fault's joint (``None``
when the fault has no single joint, as for a payload, or when the fault was not
isolated); ``class_correct`` compares classes (``None`` when not isolated).

Joints. Every joint the result names (a fault's ``joint``, its ``detection_joint``
and ``isolated_joint``, the false alarms' ``joints``) is the joint's URDF name from
``joint_names``, or ``"none"`` (:data:`fdi.records.NO_JOINT`) for no single joint:
a payload, an alarm of a statistic over every joint, a fault not detected or not
isolated, an isolation that named a class only.

Tracking. With ``e = ||ee_error||`` per sample (m), ``rmse_before_m`` is the RMS
of ``e`` over ``[t0 - baseline, t0)`` and ``rmse_after_m`` over
``[t0 + settle, t1)``; ``None`` when the interval holds no sample or a
non-finite one.

Every value is a Python ``float``, ``int``, ``str``, ``bool``, ``None`` or a
list/dict of them (no NaN), so the result serialises with :func:`json.dumps`
as strict JSON.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from typing import TYPE_CHECKING, Any, NamedTuple

import numpy as np
from numpy.typing import ArrayLike

from fdi.analysis.metrics import rms_or_none
from fdi.analysis.settling import settle_margins
from fdi.errors import ConfigError, LogFormatError
from fdi.faults.spec import FaultClass
from fdi.faults.validate import ResolvedFault, step_index
from fdi.records import NO_JOINT

if TYPE_CHECKING:  # annotations only: scoring reads .time, .joint, .detector
    from fdi.detect.events import DetectionEvent

__all__ = ["DEADLINE_S", "REBASE_EVENT", "detector_metrics", "diagnosis_metrics"]

#: Detection deadline after onset, s: the report's, the MDF's and the figures'.
DEADLINE_S = 0.2
#: Run event kind of a re-basing of the diagnosis on an estimated fault: a fault's
#: window ends at the first one after its onset, so later alarms are false alarms of
#: the new state.
REBASE_EVENT = "rebase"
#: Tolerance when comparing event times with window bounds, s.
_EPS = 1e-9
_HOUR = 3600.0


def diagnosis_metrics(
    faults: Sequence[ResolvedFault],
    detections: Sequence[DetectionEvent],
    isolations: Sequence[Any] = (),
    *,
    t: ArrayLike,
    dt: float,
    duration: float,
    ee_error: ArrayLike | None = None,
    grace: float = 0.2,
    short_window: float = 0.05,
    baseline: float = 1.0,
    settle: float = 0.5,
    detector: str | None = None,
    deadline: float = DEADLINE_S,
    rebases: Sequence[float] = (),
    in_alarm: ArrayLike | None = None,
    settle_z: ArrayLike | None = None,
    joint_names: Sequence[str],
) -> dict[str, Any]:
    """Score one run's diagnosis against its injected faults (rules in the module docstring).

    Args:
        faults: The run's faults, from :func:`~fdi.faults.validate_faults`.
        detections: Detection events of the run.
        isolations: Isolation results of the run (see the module docstring).
        t: Sample times ``(n,)``, s, increasing.
        dt: Control period the faults were resolved with, s.
        duration: Length ``T`` of the run, s.
        ee_error: End-effector error ``(n, 3)``, m; adds ``rmse_before_m`` and
            ``rmse_after_m`` per fault.
        grace: Settling margin after a fault's active window, s: an alarm there
            is a late alarm, neither a detection nor a false alarm.
        short_window: Shortest active window after onset, s (a fault shorter than
            it is detected within it).
        baseline: Length ``W`` of the window before onset for ``rmse_before_m``, s.
        settle: Time after onset excluded from ``rmse_after_m``, s.
        detector: When given, only that detector's events are scored and the
            result's ``detector`` names it; otherwise every event counts and
            ``detector`` is ``"any"``.
        deadline: Detection deadline after onset, s: ``in_time`` marks a fault
            detected within it (default :data:`DEADLINE_S`).
        rebases: Times the diagnosis re-based on an estimated fault, s (its
            ``rebase`` events, :data:`REBASE_EVENT`): a fault's active window ends
            at the first one after its onset.
        in_alarm: Whether the scored diagnosis is in alarm at each sample ``(n,)``
            (any channel's statistic above its threshold); adds the blind times.
        settle_z: The residuals normalised by their fault-free offset and scale
            ``(n, channels)``: each settling margin then lasts until they are back in
            their band (:func:`fdi.analysis.settling.settle_margins`), at least
            ``grace``; without them every margin is ``grace``.
        joint_names: The robot's URDF joint names in joint-space order: the names the
            result gives the joints (``"none"`` for no single joint).

    Returns:
        ``{"detector", "duration", "diagnosis": [...], "false_alarms": {...},
        "late_alarms": {...}, "settings": {...}}``. Each ``diagnosis`` entry:
        ``index``, ``type``, ``fault_class``, ``size``, ``joint`` (URDF name or
        ``"none"``), ``onset``, ``end`` (``None`` when permanent), ``active_end``,
        ``settle_end`` (the end of its settling margin), ``release_end`` (the end
        of its release window's margin, ``None`` without one),
        ``detected``, ``in_time``, ``delay``, ``detection_time``, ``detection_joint``,
        ``detector``, ``n_detections``, ``n_late``, ``late_time``,
        ``isolated_joint``, ``isolated_class``, ``confidence``, ``low_confidence`` (the
        isolation's flag, :mod:`fdi.isolate.confidence`), ``margin``,
        ``isolation_time`` (s) and ``isolation_attempt`` (1, or 2: the second attempt of
        :mod:`fdi.isolate.retry`), ``joint_correct``,
        ``class_correct``, ``blind_s``, ``blind_share``, ``rmse_before_m``,
        ``rmse_after_m``. ``false_alarms``: ``count``, ``times``, ``joints``,
        ``detectors``, ``fault_free_s``, ``rate_per_hour``. ``late_alarms``:
        ``count``, ``times``. ``blind_s``: the run's blind time (``None``
        without ``in_alarm``).

    Raises:
        ConfigError: On a negative ``grace``, ``baseline`` or ``settle``, a
            non-positive ``dt``, ``duration``, ``short_window`` or ``deadline``, a
            non-finite rebase time, a fault that is
            not a :class:`~fdi.faults.ResolvedFault` of this time grid, an
            isolation of an unknown class, or a joint outside ``joint_names``.
        LogFormatError: When ``t`` is not an increasing 1-D array, or
            ``ee_error`` is not shaped ``(len(t), 3)`` or ``in_alarm`` ``(len(t),)``.
    """
    w = _windows(
        faults, t, dt, duration, grace, short_window, baseline, settle, deadline, rebases,
        settle_z, joint_names,
    )  # fmt: skip
    times = w.times
    err = None
    if ee_error is not None:
        arr = np.asarray(ee_error, dtype=np.float64)
        if arr.shape != (times.size, 3):
            raise LogFormatError(f"ee_error has shape {arr.shape}, expected ({times.size}, 3)")
        err = np.linalg.norm(arr, axis=1)  # e = ||ee_ref - ee_pos||
    alarm = None
    if in_alarm is not None:
        alarm = np.asarray(in_alarm, dtype=bool)
        if alarm.shape != times.shape:
            raise LogFormatError(f"in_alarm has shape {alarm.shape}, expected ({times.size},)")
    return _scored(w, faults, detections, isolations, detector, err, alarm)


def detector_metrics(
    faults: Sequence[ResolvedFault],
    detections: Sequence[DetectionEvent],
    detectors: Sequence[str],
    *,
    t: ArrayLike,
    dt: float,
    duration: float,
    grace: float = 0.2,
    short_window: float = 0.05,
    baseline: float = 1.0,
    settle: float = 0.5,
    deadline: float = DEADLINE_S,
    rebases: Sequence[float] = (),
    settle_z: ArrayLike | None = None,
    joint_names: Sequence[str],
) -> dict[str, dict[str, Any]]:
    """:func:`diagnosis_metrics` of each detector's events, the faults' windows found once.

    ``detector_metrics(faults, detections, names, **kw)[name]`` equals
    ``diagnosis_metrics(faults, detections, detector=name, **kw)`` (no isolations,
    end-effector error or alarm state); the windows and settling margins, the same for
    every detector, are computed once.

    Raises:
        ConfigError: As :func:`diagnosis_metrics`.
        LogFormatError: As :func:`diagnosis_metrics`.
    """
    w = _windows(
        faults, t, dt, duration, grace, short_window, baseline, settle, deadline, rebases,
        settle_z, joint_names,
    )  # fmt: skip
    return {name: _scored(w, faults, detections, (), name, None, None) for name in detectors}


class _Windows(NamedTuple):
    """A run's fault windows (module docstring), shared by the scores of its detectors."""

    times: np.ndarray
    names: tuple[str, ...]
    T: float
    onset: list[float]
    stop: list[float]
    active: list[float]
    upper: list[float]
    rel: list[tuple[float, float] | None]
    rebase_times: list[float]
    settings: dict[str, float]


def _windows(
    faults: Sequence[ResolvedFault],
    t: ArrayLike,
    dt: float,
    duration: float,
    grace: float,
    short_window: float,
    baseline: float,
    settle: float,
    deadline: float,
    rebases: Sequence[float],
    settle_z: ArrayLike | None,
    joint_names: Sequence[str],
) -> _Windows:
    """The checked settings and each fault's windows."""
    _check_settings(dt, duration, grace, baseline, settle, short_window)
    if not (math.isfinite(deadline) and deadline > 0):
        raise ConfigError(f"must be finite and > 0 s, got {deadline}", key="deadline")
    rebase_times = sorted(float(r) for r in rebases)
    if not all(math.isfinite(r) for r in rebase_times):
        raise ConfigError(f"must be finite times, s; got {rebase_times}", key="rebases")
    times = np.asarray(t, dtype=np.float64)
    if times.ndim != 1 or (times.size > 1 and not np.all(np.diff(times) > 0)):
        raise LogFormatError(f"t must be an increasing 1-D array, got shape {times.shape}")
    names = tuple(str(n) for n in joint_names)
    for i, f in enumerate(faults):
        _check_fault(f, i, dt, len(names))
    T = float(duration)
    onset = [float(f.spec.t) for f in faults]
    declared = [_end(f, T) for f in faults]  # t1: end, or the run's end when permanent
    # a re-basing after the onset ends the fault's window: t1 = min(t1, first rebase > t0)
    stop = [
        min([x, *(r for r in rebase_times if r > t0 + _EPS)])
        for t0, x in zip(onset, declared, strict=True)
    ]
    # release window [t1', tr) of a re-based fault that ends later: tr the first rebase > t1'
    release: list[tuple[float, float] | None] = [
        (x, _first_after(rebase_times, x, default=x))
        if f.spec.duration is not None and s < x - _EPS and x < T - _EPS
        else None
        for f, s, x in zip(faults, stop, declared, strict=True)
    ]
    # ta = max(t1, t0 + short_window), capped at T: the active window [t0, ta)
    active = [min(max(s, t0 + short_window), T) for t0, s in zip(onset, stop, strict=True)]
    # settling margin [ta, ta + m): m = grace, or until the residuals are back in band
    released = [(i, w) for i, w in enumerate(release) if w is not None]
    ends = [*active, *(min(w[1], T) for _, w in released)]
    margins = [grace] * len(ends)
    if settle_z is not None:
        margins = settle_margins(times, settle_z, ends, floor=grace)
    upper = [a + m for a, m in zip(active, margins[: len(active)], strict=True)]
    # per fault, its release window and the margin after it: [t1', tr + m), or None
    rel: list[tuple[float, float] | None] = [None] * len(faults)
    for n, (i, (lo, hi)) in enumerate(released):
        rel[i] = (lo, min(hi, T) + margins[len(active) + n])

    settings = {
        "grace": grace,
        "short_window": short_window,
        "baseline": baseline,
        "settle": settle,
        "dt": dt,
        "deadline": deadline,
    }
    return _Windows(times, names, T, onset, stop, active, upper, rel, rebase_times, settings)


def _scored(
    w: _Windows,
    faults: Sequence[ResolvedFault],
    detections: Sequence[DetectionEvent],
    isolations: Sequence[Any],
    detector: str | None,
    err: np.ndarray | None,
    alarm: np.ndarray | None,
) -> dict[str, Any]:
    """:func:`diagnosis_metrics` of one detector's events (all with ``None``) in windows ``w``."""
    times, names, T, onset, stop = w.times, w.names, w.T, w.onset, w.stop
    active, upper, rel, rebase_times = w.active, w.upper, w.rel, w.rebase_times
    dt, deadline = w.settings["dt"], w.settings["deadline"]
    baseline, settle = w.settings["baseline"], w.settings["settle"]

    def name(j: int | None) -> str:  # a joint from 1 (0 or None: none) by its URDF name
        return names[j - 1] if j else NO_JOINT

    dets = [d for d in detections if detector is None or d.detector == detector]
    dets = sorted(dets, key=lambda d: float(d.time))  # stable: ties keep their order

    def within(x: float, lo: float, hi: float) -> bool:
        return lo - _EPS <= x < hi - _EPS

    confirm: list[DetectionEvent | None] = [None] * len(faults)
    counts = [0] * len(faults)
    late_counts = [0] * len(faults)
    late_first: list[float | None] = [None] * len(faults)
    false: list[DetectionEvent] = []
    late: list[DetectionEvent] = []
    for d in dets:
        x = float(d.time)
        hits = [i for i in range(len(faults)) if within(x, onset[i], active[i])]
        if hits:
            for i in hits:
                counts[i] += 1
            free = [i for i in hits if confirm[i] is None]
            if free:  # the latest onset, ties by the lowest index
                confirm[max(free, key=lambda i: (onset[i], -i))] = d
            continue
        settling = [
            i
            for i, w in enumerate(rel)
            if within(x, active[i], upper[i]) or (w is not None and within(x, *w))
        ]
        if settling:
            late.append(d)
            for i in settling:
                late_counts[i] += 1
                if late_first[i] is None:
                    late_first[i] = x
            continue
        false.append(d)

    isolated = _match_isolations(isolations, confirm, upper, names)
    blind_mask = np.zeros(times.shape, dtype=bool)
    entries = []
    for i, f in enumerate(faults):
        spec, c, iso, window = f.spec, confirm[i], isolated[i], rel[i]
        joint = None if f.joint is None else f.joint + 1
        fclass = spec.fault_class.value
        entry: dict[str, Any] = {
            "index": int(f.index),
            "type": spec.type,
            "fault_class": fclass,
            "size": _num(spec.size),
            "joint": name(joint),
            "onset": onset[i],
            "end": None if spec.duration is None else stop[i],
            "active_end": active[i],
            "settle_end": upper[i],
            "release_end": None if window is None else window[1],
            "detected": c is not None,
            # delay = t_det - t0 <= deadline
            "in_time": c is not None and float(c.time) - onset[i] <= deadline + _EPS,
            "delay": None if c is None else float(c.time) - onset[i],
            "detection_time": None if c is None else float(c.time),
            "detection_joint": NO_JOINT if c is None else name(_joint_of(c, names)),
            "detector": None if c is None else str(c.detector),
            "n_detections": counts[i],
            "n_late": late_counts[i],
            "late_time": late_first[i],
            "isolated_joint": NO_JOINT if iso is None else name(iso[0]),
            "isolated_class": None if iso is None else iso[1],
            "confidence": None if iso is None else iso[2],
            "low_confidence": None if iso is None else iso[4],
            "margin": None if iso is None else iso[5],
            "isolation_time": None if iso is None else iso[3],
            "isolation_attempt": None if iso is None else iso[6],
            "joint_correct": None if iso is None or joint is None else iso[0] == joint,
            "class_correct": None if iso is None else iso[1] == fclass,
        }
        entry["blind_s"] = entry["blind_share"] = None
        if alarm is not None:
            spans = _blind_spans(onset[i], upper[i], window, rebase_times, T)
            # blind time: Σ dt over the samples in alarm in [t0, te) (and [t1', tr))
            mask = np.zeros(times.shape, dtype=bool)
            for lo, hi in spans:
                mask |= (times >= lo - _EPS) & (times < hi - _EPS)
            blind_mask |= mask
            entry["blind_s"] = float(np.count_nonzero(alarm & mask)) * dt
            length = sum(hi - lo for lo, hi in spans)
            entry["blind_share"] = entry["blind_s"] / length if length > _EPS else None
        if err is not None:
            before = (times >= onset[i] - baseline - _EPS) & (times < onset[i] - _EPS)
            after = (times >= onset[i] + settle - _EPS) & (times < stop[i] - _EPS)
            entry["rmse_before_m"] = rms_or_none(err[before])
            entry["rmse_after_m"] = rms_or_none(err[after])
        entries.append(entry)

    excluded = [*zip(onset, upper, strict=True), *(w for w in rel if w is not None)]
    free_s = T - _covered(excluded, T)
    return {
        "detector": "any" if detector is None else detector,
        "duration": T,
        "diagnosis": entries,
        "false_alarms": {
            "count": len(false),
            "times": [float(d.time) for d in false],
            "joints": [name(_joint_of(d, names)) for d in false],
            "detectors": [str(d.detector) for d in false],
            "fault_free_s": free_s,
            # count / fault-free time * 3600
            "rate_per_hour": len(false) / free_s * _HOUR if free_s > _EPS else None,
        },
        "late_alarms": {"count": len(late), "times": [float(d.time) for d in late]},
        "blind_s": None if alarm is None else float(np.count_nonzero(alarm & blind_mask)) * dt,
        "settings": dict(w.settings),
    }


def _blind_spans(
    t0: float,
    upper: float,
    after: tuple[float, float] | None,
    rebases: Sequence[float],
    T: float,
) -> list[tuple[float, float]]:
    """The spans ``[lo, hi)`` over which a fault's alarms blind the diagnosis.

    ``[t0, te)``, ``te`` the first re-basing after ``t0`` else the end of the fault's
    settling margin (``T`` at most); with a release window ``[t1', tr)`` (``after``
    its span with the margin), ``[t1', tr)`` up to the first re-basing after ``t1'``,
    else to the margin's end.
    """
    spans = [(t0, min(_first_after(rebases, t0, default=upper), T))]
    if after is not None:
        lo, hi = after
        spans.append((lo, min(_first_after(rebases, lo, default=hi), T)))
    return [(lo, hi) for lo, hi in spans if hi > lo + _EPS]


def _first_after(times: Sequence[float], x: float, *, default: float) -> float:
    """The first of the sorted ``times`` after ``x`` (beyond the tolerance), else ``default``."""
    return next((r for r in times if r > x + _EPS), default)


def _covered(windows: Sequence[tuple[float, float]], T: float) -> float:
    """Length of the union of the windows ``[lo, hi)`` within ``[0, T)``, s."""
    total, reach = 0.0, 0.0
    for lo, hi in sorted((max(lo, 0.0), min(hi, T)) for lo, hi in windows):
        lo = max(lo, reach)
        if hi > lo:
            total += hi - lo
            reach = hi
    return total


def _match_isolations(
    isolations: Sequence[Any],
    confirm: Sequence[DetectionEvent | None],
    upper: Sequence[float],
    names: Sequence[str],
) -> list[tuple[int | None, str, float | None, float, bool, float | None, int] | None]:
    """Per fault, (joint from 1, class, confidence, time, low confidence, margin, attempt)."""
    items = sorted(
        (_isolation(x, i, names) for i, x in enumerate(isolations)), key=lambda item: item[0]
    )
    taken = [False] * len(items)
    out: list[tuple[int | None, str, float | None, float, bool, float | None, int] | None]
    out = [None] * len(confirm)
    order = sorted((float(d.time), i) for i, d in enumerate(confirm) if d is not None)
    for t_det, i in order:
        for k, (time, joint, fclass, conf, low, gap, attempt) in enumerate(items):
            if not taken[k] and t_det - _EPS <= time < upper[i] - _EPS:
                taken[k] = True
                out[i] = (joint, fclass, conf, time, low, gap, attempt)
                break
    return out


def _isolation(
    x: Any, i: int, names: Sequence[str]
) -> tuple[float, int | None, str, float | None, bool, float | None, int]:
    """(time, joint from 1 or ``None``, class, confidence, low confidence, margin, attempt)."""

    def get(name: str) -> Any:
        return x.get(name) if isinstance(x, Mapping) else getattr(x, name, None)

    time, joint, fclass, conf = get("time"), get("joint"), get("fault_class"), get("confidence")
    if time is None or not math.isfinite(float(time)):
        raise ConfigError(f"needs a finite time, s; got {time!r}", key=f"isolations[{i}].time")
    try:
        value = FaultClass(fclass.value if isinstance(fclass, FaultClass) else fclass).value
    except ValueError as e:
        raise ConfigError(
            f"unknown fault class {fclass!r}; valid: " + ", ".join(c.value for c in FaultClass),
            key=f"isolations[{i}].fault_class",
        ) from e
    j = _joint_number(joint, names, f"isolations[{i}].joint")
    low = bool(get("low_confidence") or False)
    attempt = int(get("attempt") or 1)
    return float(time), j or None, value, _num(conf), low, _num(get("margin")), attempt


def _joint_number(joint: Any, names: Sequence[str], key: str) -> int:
    """A joint given from 1 (0 or ``None``: none) or by its URDF name, from 1 (0: none)."""
    if joint is None or joint == NO_JOINT:
        return 0
    if isinstance(joint, str):
        if joint not in names:
            raise ConfigError(f"no joint {joint!r}; valid: {', '.join(names)}", key=key)
        return list(names).index(joint) + 1
    j = int(joint)
    if not 0 <= j <= len(names):
        raise ConfigError(f"joint {j} is not one of 0..{len(names)} ({', '.join(names)})", key=key)
    return j


def _joint_of(d: Any, names: Sequence[str]) -> int:
    """The joint from 1 (0: none) of a detection event."""
    return _joint_number(d.joint, names, f"detection at {float(d.time):g} s")


def _check_settings(
    dt: float, duration: float, grace: float, baseline: float, settle: float, short: float
) -> None:
    for name, value in (("dt", dt), ("duration", duration), ("short_window", short)):
        if not (math.isfinite(value) and value > 0):
            raise ConfigError(f"must be finite and > 0 s, got {value}", key=name)
    for name, value in (("grace", grace), ("baseline", baseline), ("settle", settle)):
        if not (math.isfinite(value) and value >= 0):
            raise ConfigError(f"must be finite and >= 0 s, got {value}", key=name)


def _check_fault(f: Any, i: int, dt: float, nv: int) -> None:
    key = f"faults[{i}]"
    if not isinstance(f, ResolvedFault):
        raise ConfigError(
            f"expected a ResolvedFault (from fdi.faults.validate_faults), got {type(f).__name__}",
            key=key,
        )
    if f.k_start != step_index(f.spec.t, dt):
        raise ConfigError(
            f"resolved on another time grid: first step {f.k_start}, but onset "
            f"{f.spec.t} s at dt = {dt} s gives {step_index(f.spec.t, dt)}",
            key=f"{key}.t",
        )
    if f.joint is not None and not 0 <= f.joint < nv:
        raise ConfigError(
            f"joint index {f.joint} (from 0) is outside the {nv} joint names given",
            key=f"{key}.joint",
        )


def _end(f: ResolvedFault, duration: float) -> float:
    """End of the fault's window, s: ``t + duration`` capped at the run's end."""
    if f.spec.duration is None:
        return float(duration)
    return min(float(f.spec.t) + float(f.spec.duration), float(duration))


def _num(x: Any) -> float | None:
    """A finite float, or ``None``."""
    if x is None:
        return None
    value = float(x)
    return value if math.isfinite(value) else None
