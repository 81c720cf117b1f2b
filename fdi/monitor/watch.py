"""The detectors and the isolator over observer series computed beforehand, on the loop's step.

Observer series (a recording's, :mod:`fdi.ros2.observe`; a run log's,
:func:`fdi.analysis.replay.replay_diagnosis`) are watched by
:meth:`fdi.monitor.BatchDiagnosis.feed`, the second half of the loop's
diagnosis step: every calibrated detector from ``start`` on (its offline pass,
equal to stepping it), its onsets
(``min_separation`` apart per channel), and the isolation of each event of the
primary detector at least ``min_separation`` after the last that opened one, on
the window from ``0.2 s`` before it to ``isolation_delay`` after it (momentum
residual, measured ``q``, ``v``, the torque input, NIS), cut short at the end
of the series, and a second attempt on a longer window when the first names no
class (:mod:`fdi.isolate.retry`). Nothing of the scheduling is repeated here. The re-basing
(:mod:`fdi.monitor.rebase`) corrects the observers' residual as they run, so
series computed beforehand are watched without it (``diagnosis.rebase`` is
ignored here): their detections and isolations are those of a loop up to its
first re-base.

Lost samples: for a recording a lost grid point is a dropped message, not a
sensor fault (``validity=False``, ``bridge=True``): the isolator reads ``q`` and
``v`` linearly interpolated over lost points of its window
(:func:`fdi.monitor.history.bridge_lost`; the observers never see those
values). For a run log they are as the loop saw them (``validity=True`` for a
run with sensor faults, whose loop checks them; ``bridge=False``).
"""

from __future__ import annotations

import dataclasses
from collections.abc import Mapping
from dataclasses import dataclass

import numpy as np

from fdi.detect.calibration_set import CalibrationSet
from fdi.detect.events import DetectionEvent
from fdi.monitor.pipeline import BatchDiagnosis, IsolationEvent
from fdi.monitor.rebase import RebaseSpec
from fdi.monitor.spec import DiagnosisSpec
from fdi.monitor.wiring import warmup_steps
from fdi.observers.sensor_model import SensorNoise
from fdi.robot import Robot

__all__ = ["Detections", "watch_series"]


@dataclass(frozen=True)
class Detections:
    """What the detectors found over observer series.

    Attributes:
        events: Every detector's onset events, in time order (ties in the order of
            the diagnosis's detectors, then the validity check, as the loop's).
        statistics: Detector name -> its statistic ``(n, channels)`` (NaN before it watches).
        thresholds: Detector name -> its threshold per channel ``(channels,)``.
    """

    events: tuple[DetectionEvent, ...]
    statistics: dict[str, np.ndarray]
    thresholds: dict[str, np.ndarray]


def watch_series(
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
    velocity_weight: float = 0.5,
    bridge: bool = True,
    validity: bool = False,
) -> tuple[Detections, list[IsolationEvent]]:
    """The detections and isolations of observer ``series`` (see the module docstring).

    Args:
        series: Observer output name -> its series on the grid, ``(n, nv)`` or ``(n,)``
            (:func:`fdi.ros2.observe.observe`'s, or a run's).
        q: Measured positions ``(n, nv)``, rad (NaN where lost).
        v: Measured velocities ``(n, nv)``, rad/s.
        tau: The torque input ``(n, nv)``, N·m.
        calibration: The detectors' calibration.
        spec: The diagnosis settings (detectors, primary, delay, separation, gain);
            its ``rebase`` is not applied.
        model: The model the isolator runs on.
        noise: The sensor noise it assumes.
        dt: Grid period, s.
        start: First grid point watched (default the observers' warm-up).
        velocity_weight: ``w`` of the consistency residual (recorded in the diagnosis).
        bridge: The isolator reads ``q``, ``v`` interpolated over lost samples.
        validity: Lost samples (non-finite ``q`` or ``v``) raise the validity check's
            events and open isolations, as in a loop with sensor faults.
    """
    n = len(q)
    if spec.rebase.enabled:  # the re-basing needs the observers running (module docstring)
        spec = dataclasses.replace(spec, rebase=RebaseSpec())
    diag = BatchDiagnosis(
        spec,
        model,
        noise,
        dt=dt,
        n_steps=n,
        batch=1,
        calibration=calibration,
        watch_from=min(warmup_steps(spec, dt) if start is None else start, n),
        velocity_weight=velocity_weight,
        bridge=bridge,
    )
    given = {name: np.asarray(s, dtype=np.float64)[:, None] for name, s in series.items()}
    y_q, y_v = q[:, None], v[:, None]
    valid = np.isfinite(y_q) & np.isfinite(y_v) if validity else None
    diag.feed(given, y_q, y_v, tau[:, None], valid)
    diag.finish(n)
    events = diag.detections(0)  # by time, as the loop orders them
    stats = {name: s[:, 0] for name, s in diag.statistics.items()}
    return Detections(tuple(events), stats, diag.thresholds), diag.isolations[0]
