"""The detectors and the isolator over a recording's observer series, on the loop's own step.

The observer series of a recording (:mod:`fdi.ros2.observe`) are watched
sample by sample by :meth:`fdi.monitor.BatchDiagnosis.watch`, the second half
of the loop's diagnosis step: every calibrated detector from ``start`` on, its
onsets (``min_separation`` apart per channel), and the isolation of each event
of the primary detector at least ``min_separation`` after the last that opened
one, on the window from ``0.2 s`` before it to ``isolation_delay`` after it
(momentum residual, measured ``q``, ``v``, the torque input, NIS), cut short at
the recording's end. Nothing of the scheduling is repeated here. A lost grid
point is a dropped message here, not a sensor fault: the isolator reads ``q``
and ``v`` linearly interpolated over lost points of its window
(:func:`fdi.monitor.history.bridge_lost`; the observers never see those values).
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass

import numpy as np

from fdi.detect.calibration_set import CalibrationSet
from fdi.detect.events import DetectionEvent
from fdi.monitor.history import bridge_lost
from fdi.monitor.pipeline import BatchDiagnosis, IsolationEvent
from fdi.monitor.spec import DiagnosisSpec
from fdi.monitor.wiring import warmup_steps
from fdi.observers.sensor_model import SensorNoise
from fdi.robot import Robot

__all__ = ["Detections", "bridge_lost", "watch"]


@dataclass(frozen=True)
class Detections:
    """What the detectors found over a recording.

    Attributes:
        events: Every detector's onset events, in time order.
        statistics: Detector name -> its statistic ``(n, channels)`` (NaN before it watches).
        thresholds: Detector name -> its threshold per channel ``(channels,)``.
    """

    events: tuple[DetectionEvent, ...]
    statistics: dict[str, np.ndarray]
    thresholds: dict[str, np.ndarray]


def watch(
    series: Mapping[str, np.ndarray],
    *,
    q: np.ndarray,
    v: np.ndarray,
    tau: np.ndarray,
    calibration: CalibrationSet,
    spec: DiagnosisSpec,
    model: Robot,
    noise: SensorNoise,
    dt: float,
    start: int | None = None,
) -> tuple[Detections, list[IsolationEvent]]:
    """The detections and isolations of the observer ``series`` (see the module docstring).

    Args:
        series: Observer output name -> its series on the grid, ``(n, nv)`` or ``(n,)``
            (:func:`fdi.ros2.observe.observe`'s).
        q: Measured positions ``(n, nv)``, rad (NaN where lost).
        v: Measured velocities ``(n, nv)``, rad/s.
        tau: The torque input ``(n, nv)``, N·m.
        calibration: The detectors' calibration.
        spec: The diagnosis settings (detectors, primary, delay, separation, gain).
        model: The model the isolator runs on.
        noise: The sensor noise it assumes.
        dt: Grid period, s.
        start: First grid point watched (default the observers' warm-up).
    """
    n = len(q)
    diag = BatchDiagnosis(
        spec,
        model,
        noise,
        dt=dt,
        n_steps=n,
        batch=1,
        calibration=calibration,
        watch_from=min(warmup_steps(spec, dt) if start is None else start, n),
        bridge=True,
    )
    given = {name: np.asarray(s, dtype=np.float64)[:, None] for name, s in series.items()}
    y_q, y_v, u = q[:, None], v[:, None], tau[:, None]
    for k in range(n):
        diag.watch(k, {name: s[k] for name, s in given.items()}, y_q[k], y_v[k], u[k])
    diag.finish(n)
    events = sorted(diag.detections(0), key=lambda e: (e.time, e.detector, e.joint))
    stats = {name: s[:, 0] for name, s in diag.statistics.items()}
    return Detections(tuple(events), stats, diag.thresholds), diag.isolations[0]
