"""The detectors and the isolator over a recording's observer series, in one pass each.

Each calibrated detector of the diagnosis watches its outputs side by side (the
momentum and consistency residuals, the NIS; :func:`fdi.monitor.wiring.stack`)
from the observers' warm-up on, with its own offline pass
(:meth:`fdi.detect.Detector.run`, equal to stepping it online), and its alarms
become onset events as the loop's (:func:`fdi.detect.events.alarm_events`,
per channel, ``min_separation`` apart). Isolation follows the loop
(:mod:`fdi.monitor.pipeline`): an event of the primary detector at step
``k_d``, at least ``min_separation`` after the last that opened one, is
isolated on the window from ``0.2 s`` before it to ``isolation_delay`` after
it (momentum residual, measured ``q``, ``v``, the torque input, NIS), cut
short at the recording's end. A lost grid point is a dropped message here, not
a sensor fault: the isolator reads ``q`` and ``v`` linearly interpolated over
lost points (:func:`bridge_lost`; the observers never see those values).
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass

import numpy as np

from fdi.detect.calibration_set import CalibrationSet
from fdi.detect.events import DetectionEvent, alarm_events
from fdi.isolate.isolator import Isolator, IsolatorConfig, ResidualWindow
from fdi.monitor.pipeline import ISOLATION_HISTORY, IsolationEvent
from fdi.monitor.spec import DiagnosisSpec
from fdi.monitor.wiring import detector_slots, stack, warmup_steps
from fdi.observers.sensor_model import SensorNoise
from fdi.robot import Robot

__all__ = ["Detections", "bridge_lost", "detect", "isolate"]


def bridge_lost(x: np.ndarray) -> np.ndarray:
    """``x (n, nv)``, each non-finite value interpolated linearly from the finite ones.

    Held at the ends; a column without any finite value is left as it is.
    """
    out = np.array(x, dtype=float)
    k = np.arange(len(out))
    for j in range(out.shape[1]):
        ok = np.isfinite(out[:, j])
        if ok.any() and not ok.all():
            out[~ok, j] = np.interp(k[~ok], k[ok], out[ok, j])
    return out


@dataclass(frozen=True)
class Detections:
    """What the detectors found over a recording.

    Attributes:
        events: Every detector's onset events, in time order.
        statistics: Detector name -> its statistic ``(n, channels)`` (NaN in the warm-up).
        thresholds: Detector name -> its threshold per channel ``(channels,)``.
    """

    events: tuple[DetectionEvent, ...]
    statistics: dict[str, np.ndarray]
    thresholds: dict[str, np.ndarray]


def detect(
    series: Mapping[str, np.ndarray],
    calibration: CalibrationSet,
    spec: DiagnosisSpec,
    *,
    nv: int,
    dt: float,
    start: int | None = None,
    joint_names: tuple[str, ...] = (),
) -> Detections:
    """Run every calibrated detector of ``spec`` over the observer ``series`` (one pass each).

    Args:
        series: Output name -> its series on the grid, ``(n, nv)`` or ``(n,)``.
        calibration: The detectors' calibration.
        spec: The diagnosis settings (detectors, warm-up, minimum separation).
        nv: Joints.
        dt: Grid period, s.
        start: First grid point watched (default the observers' warm-up).
        joint_names: The robot's joint names, to label the events' channels
            (default ``joint1 .. jointN``).
    """
    n = len(next(iter(series.values())))
    k0 = min(warmup_steps(spec, dt) if start is None else start, n)
    t = np.arange(n) * dt
    batched = {name: np.asarray(s)[:, None] for name, s in series.items()}  # (n, 1, ...)
    events: list[DetectionEvent] = []
    stats: dict[str, np.ndarray] = {}
    limits: dict[str, np.ndarray] = {}
    names = joint_names or tuple(f"joint{j}" for j in range(1, nv + 1))
    for slot in detector_slots(spec, nv):
        det = calibration.detectors[slot.name].make_detector(name=slot.name)
        x = stack(slot, batched)[k0:, 0]  # (n - k0, channels)
        stat = np.full((n, slot.channels), np.nan)
        if len(x):
            trace = det.run(x, t[k0:])
            stat[k0:] = trace.statistic
            limits[slot.name] = np.asarray(trace.threshold, dtype=float)
            events += alarm_events(
                trace.alarms,
                t[k0:],
                trace.statistic,
                trace.threshold,
                slot.name,
                min_separation=spec.min_separation,
                joints=slot.joints,
                channels=slot.channel_labels(names),
            )
        else:
            det.reset(1, slot.channels)
            limits[slot.name] = np.asarray(det.threshold, dtype=float)
        stats[slot.name] = stat
    events.sort(key=lambda e: (e.time, e.detector, e.joint))
    return Detections(tuple(events), stats, limits)


def isolate(
    events: tuple[DetectionEvent, ...],
    series: Mapping[str, np.ndarray],
    *,
    q: np.ndarray,
    v: np.ndarray,
    tau: np.ndarray,
    spec: DiagnosisSpec,
    model: Robot,
    noise: SensorNoise,
    dt: float,
) -> list[IsolationEvent]:
    """Isolate the primary detector's events as the loop does (see the module docstring).

    Args:
        events: The detection events, in time order.
        series: The observer series (``residual`` and ``nis`` are read).
        q: Measured positions ``(n, nv)``, rad (NaN where lost).
        v: Measured velocities ``(n, nv)``, rad/s.
        tau: The torque input ``(n, nv)``, N·m.
        spec: The diagnosis settings (primary, delay, separation, gain).
        model: The model the isolator runs on.
        noise: The sensor noise it assumes.
        dt: Grid period, s.
    """
    n = len(q)
    isolator = Isolator(model, dt, noise, IsolatorConfig(observer_gain=spec.momentum_gain))
    delay = max(1, int(round(spec.isolation_delay / dt)))
    history = int(round(ISOLATION_HISTORY / dt))
    residual, nis = np.asarray(series["residual"]), np.asarray(series["nis"])
    q, v = bridge_lost(q), bridge_lost(v)
    out: list[IsolationEvent] = []
    last = -np.inf
    opened: set[int] = set()
    for e in events:
        if e.detector != spec.primary:
            continue
        k_det = int(round(e.time / dt))
        if k_det in opened or e.time - last < spec.min_separation:
            continue
        last = e.time
        opened.add(k_det)
        k = min(k_det + delay, n - 1)
        k0 = max(0, k_det - history)
        split = k_det - k0
        if k + 1 - k0 < split + 2:
            continue  # too little after the detection, as the loop skips it
        window = ResidualWindow(
            residual=residual[k0 : k + 1],
            q=q[k0 : k + 1],
            v=v[k0 : k + 1],
            tau=tau[k0 : k + 1],
            split=split,
            nis=nis[k0 : k + 1],
        )
        iso = isolator.isolate(window)
        out.append(
            IsolationEvent(
                time=k * dt,
                detection_time=k_det * dt,
                joint=iso.joint,
                fault_class=iso.fault_class,
                confidence=iso.confidence,
                explanation=iso.explanation,
            )
        )
    return out
