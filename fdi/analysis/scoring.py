"""Scoring a run's detections and isolations against the faults injected into it.

:func:`diagnosis_metrics` gives what a run stores in ``run.metrics`` (its
``diagnosis`` entries and ``false_alarms``); :func:`fdi.analysis.pooling.aggregate`
pools the scores of many runs. Pure numpy: the simulator scores every run with it.

Windows. A fault with onset ``t0`` (the declared ``spec.t``, s) and end ``t1``
(``t0 + duration``, capped at the run's ``duration``; the run's end for a
permanent fault, whose ``end`` is reported as ``None``) has the detection
window ``[t0, t1 + grace)``. Times are compared with a tolerance of 1e-9 s.

Matching rules (detections to faults):

* Detections are taken in time order (ties in their given order). Each one
  confirms at most one fault: among the faults not yet detected whose window
  contains it, the one with the **latest onset** (ties: the lowest index). The
  newest fault is the likeliest cause of a new alarm, so an earlier fault that
  went unnoticed is not credited with the alarm of a fault started after it.
* A detection of any joint counts (``joint`` from 1, 0 for all joints).
* A fault's ``delay`` is its confirming detection's time minus ``t0`` (s), its
  ``detector`` that detection's detector. Later detections in its window are
  counted in ``n_detections`` but confirm nothing.
* A detection outside every fault's window is a **false alarm**; one inside a
  window that confirms nothing (a repeat, or one of overlapping faults already
  detected) is not.
* A permanent fault's window lasts to the end of the run, so no detection after
  its onset is a false alarm.

Isolations (any object or mapping with ``time`` s, ``joint`` from 1 or 0/None
and ``fault_class``, a :class:`~fdi.faults.FaultClass` or its value, and
optionally ``confidence``) are matched to detected faults in the order of their
confirming detections: each fault takes the first isolation not yet taken with
``t_det <= time < t1 + grace``. ``joint_correct`` compares the isolated joint
with the fault's joint (``None`` when the fault has no single joint, as for a
payload, or when the fault was not isolated); ``class_correct`` compares classes
(``None`` when not isolated).

Tracking. With ``e = ||ee_error||`` per sample (m), ``rmse_before_m`` is the RMS
of ``e`` over ``[t0 - baseline, t0)`` and ``rmse_after_m`` over
``[t0 + settle, t1)``; ``None`` when the interval holds no sample or a
non-finite one.

False alarms: their count, times, joints and detectors, and
``rate_per_hour = count / duration * 3600``.

Every value is a Python ``float``, ``int``, ``str``, ``bool``, ``None`` or a
list/dict of them (no NaN), so the result serialises with :func:`json.dumps`
as strict JSON.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from typing import TYPE_CHECKING, Any

import numpy as np
from numpy.typing import ArrayLike

from fdi.errors import ConfigError, LogFormatError
from fdi.faults.spec import FaultClass
from fdi.faults.validate import ResolvedFault, step_index

if TYPE_CHECKING:  # annotations only: scoring reads .time, .joint, .detector
    from fdi.detect.events import DetectionEvent

__all__ = ["diagnosis_metrics"]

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
    baseline: float = 1.0,
    settle: float = 0.5,
    detector: str | None = None,
) -> dict[str, Any]:
    """Score one run's diagnosis against its injected faults (rules in the module docstring).

    Args:
        faults: The run's faults, from :func:`~fdi.faults.validate_faults`.
        detections: Detection events of the run.
        isolations: Isolation results of the run (see the module docstring).
        t: Sample times ``(n,)``, s, increasing.
        dt: Control period the faults were resolved with, s.
        duration: Length of the run, s (operation time for the false-alarm rate).
        ee_error: End-effector error ``(n, 3)``, m; adds ``rmse_before_m`` and
            ``rmse_after_m`` per fault.
        grace: Time after a fault's end during which a detection still counts, s.
        baseline: Length ``W`` of the window before onset for ``rmse_before_m``, s.
        settle: Time after onset excluded from ``rmse_after_m``, s.
        detector: When given, only that detector's events are scored and the
            result's ``detector`` names it; otherwise every event counts and
            ``detector`` is ``"any"``.

    Returns:
        ``{"detector", "duration", "diagnosis": [...], "false_alarms": {...},
        "settings": {...}}``. Each ``diagnosis`` entry: ``index``, ``type``,
        ``fault_class``, ``size``, ``joint`` (from 1 or ``None``), ``onset``,
        ``end`` (``None`` when permanent), ``detected``, ``delay``,
        ``detection_time``, ``detection_joint``, ``detector``, ``n_detections``,
        ``isolated_joint``, ``isolated_class``, ``confidence``, ``joint_correct``,
        ``class_correct``, ``rmse_before_m``, ``rmse_after_m``. ``false_alarms``:
        ``count``, ``times``, ``joints``, ``detectors``, ``rate_per_hour``.

    Raises:
        ConfigError: On a negative ``grace``, ``baseline`` or ``settle``, a
            non-positive ``dt`` or ``duration``, a fault that is not a
            :class:`~fdi.faults.ResolvedFault` of this time grid, or an isolation
            of an unknown class.
        LogFormatError: When ``t`` is not an increasing 1-D array or
            ``ee_error`` is not shaped ``(len(t), 3)``.
    """
    _check_settings(dt, duration, grace, baseline, settle)
    times = np.asarray(t, dtype=np.float64)
    if times.ndim != 1 or (times.size > 1 and not np.all(np.diff(times) > 0)):
        raise LogFormatError(f"t must be an increasing 1-D array, got shape {times.shape}")
    err = None
    if ee_error is not None:
        arr = np.asarray(ee_error, dtype=np.float64)
        if arr.shape != (times.size, 3):
            raise LogFormatError(f"ee_error has shape {arr.shape}, expected ({times.size}, 3)")
        err = np.linalg.norm(arr, axis=1)  # e = ||ee_ref - ee_pos||
    for i, f in enumerate(faults):
        _check_fault(f, i, dt)

    dets = [d for d in detections if detector is None or d.detector == detector]
    dets = sorted(dets, key=lambda d: float(d.time))  # stable: ties keep their order
    onset = [float(f.spec.t) for f in faults]
    stop = [_end(f, duration) for f in faults]  # t1: end, or the run's end when permanent
    upper = [s + grace for s in stop]  # windows [t0, t1 + grace)

    def inside(x: float, i: int) -> bool:
        return onset[i] - _EPS <= x < upper[i] - _EPS

    confirm: list[DetectionEvent | None] = [None] * len(faults)
    counts = [0] * len(faults)
    false: list[DetectionEvent] = []
    for d in dets:
        x = float(d.time)
        hits = [i for i in range(len(faults)) if inside(x, i)]
        for i in hits:
            counts[i] += 1
        if not hits:
            false.append(d)
            continue
        free = [i for i in hits if confirm[i] is None]
        if free:  # the latest onset, ties by the lowest index
            confirm[max(free, key=lambda i: (onset[i], -i))] = d

    isolated = _match_isolations(isolations, confirm, upper)
    entries = []
    for i, f in enumerate(faults):
        spec, c, iso = f.spec, confirm[i], isolated[i]
        joint = None if f.joint is None else f.joint + 1
        fclass = spec.type.fault_class.value
        entry: dict[str, Any] = {
            "index": int(f.index),
            "type": spec.type.value,
            "fault_class": fclass,
            "size": _num(spec.size),
            "joint": joint,
            "onset": onset[i],
            "end": None if spec.duration is None else stop[i],
            "detected": c is not None,
            "delay": None if c is None else float(c.time) - onset[i],
            "detection_time": None if c is None else float(c.time),
            "detection_joint": None if c is None else int(c.joint),
            "detector": None if c is None else str(c.detector),
            "n_detections": counts[i],
            "isolated_joint": None if iso is None else iso[0],
            "isolated_class": None if iso is None else iso[1],
            "confidence": None if iso is None else iso[2],
            "joint_correct": None if iso is None or joint is None else iso[0] == joint,
            "class_correct": None if iso is None else iso[1] == fclass,
        }
        if err is not None:
            before = (times >= onset[i] - baseline - _EPS) & (times < onset[i] - _EPS)
            after = (times >= onset[i] + settle - _EPS) & (times < stop[i] - _EPS)
            entry["rmse_before_m"] = _rms(err[before])
            entry["rmse_after_m"] = _rms(err[after])
        entries.append(entry)

    return {
        "detector": "any" if detector is None else detector,
        "duration": float(duration),
        "diagnosis": entries,
        "false_alarms": {
            "count": len(false),
            "times": [float(d.time) for d in false],
            "joints": [int(d.joint) for d in false],
            "detectors": [str(d.detector) for d in false],
            "rate_per_hour": len(false) / duration * _HOUR,  # count / duration * 3600
        },
        "settings": {"grace": grace, "baseline": baseline, "settle": settle, "dt": dt},
    }


def _match_isolations(
    isolations: Sequence[Any], confirm: Sequence[DetectionEvent | None], upper: Sequence[float]
) -> list[tuple[int | None, str, float | None] | None]:
    """Per fault, (joint, class, confidence) of its isolation, or ``None``."""
    items = sorted((_isolation(x, i) for i, x in enumerate(isolations)), key=lambda item: item[0])
    taken = [False] * len(items)
    out: list[tuple[int | None, str, float | None] | None] = [None] * len(confirm)
    order = sorted((float(d.time), i) for i, d in enumerate(confirm) if d is not None)
    for t_det, i in order:
        for k, (time, joint, fclass, conf) in enumerate(items):
            if not taken[k] and t_det - _EPS <= time < upper[i] - _EPS:
                taken[k] = True
                out[i] = (joint, fclass, conf)
                break
    return out


def _isolation(x: Any, i: int) -> tuple[float, int | None, str, float | None]:
    """(time, joint, class value, confidence) of one isolation result."""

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
    j = None if joint is None or int(joint) == 0 else int(joint)
    return float(time), j, value, _num(conf)


def _check_settings(dt: float, duration: float, grace: float, baseline: float, settle: float):
    for name, value in (("dt", dt), ("duration", duration)):
        if not (math.isfinite(value) and value > 0):
            raise ConfigError(f"must be finite and > 0 s, got {value}", key=name)
    for name, value in (("grace", grace), ("baseline", baseline), ("settle", settle)):
        if not (math.isfinite(value) and value >= 0):
            raise ConfigError(f"must be finite and >= 0 s, got {value}", key=name)


def _check_fault(f: Any, i: int, dt: float) -> None:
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


def _rms(x: np.ndarray) -> float | None:
    """Root mean square, or ``None`` when empty or not finite."""
    if x.size == 0:
        return None
    value = float(np.sqrt(np.mean(np.square(x))))
    return value if math.isfinite(value) else None
