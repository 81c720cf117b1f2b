"""The diagnosis's observers over a whole recording, as one batch of overlapping segments.

Stepping the observers through ``n`` grid points one at a time costs ``n``
Python-level steps; a recording is instead cut into ``B`` segments that step in
lockstep as the rows of one batch of :class:`fdi.monitor.BatchDiagnosis` (the
loop's own observers, run without detectors), about ``n / B + W`` steps::

    L = ceil(n / B)                                   kept steps per segment
    segment 0:  grid points [0, L + W)                kept: [0, L)
    segment b:  grid points [b L - W, (b + 1) L)      kept: its steps [W, W + L)

Each segment after the first starts its observers afresh ``W`` steps before
the part it keeps, as the loop starts them at a run's first sample: the
momentum observer's residual forgets its initial state as ``exp(-K t)``, so
after ``W`` steps its output differs from an uncut pass by at most
``exp(-K W dt)`` of the initial error (``W`` = :data:`WARMUP_TIME_CONSTANTS`
observer time constants: 4.5e-5), and the Kalman observer's covariance and
estimates converge alike. Segment 0 is the uncut pass itself. That is the
only approximation; the detectors then watch the stitched series in one
sample by sample (:mod:`fdi.monitor.watch`), so nothing about them depends on the cuts.
Grid points past the recording's end are fed as lost samples and dropped.

Lost grid points (no sample within half a period) reach the observers as
NaN positions and velocities, as a lost sample does in the loop: the
observers hold their last sample and the Kalman filter skips its correction
(:meth:`fdi.monitor.BatchDiagnosis.step`); the torque is held at its last
finite value.
"""

from __future__ import annotations

import math
from collections.abc import Callable

import numpy as np

from fdi.monitor.pipeline import BatchDiagnosis
from fdi.monitor.spec import DiagnosisSpec
from fdi.monitor.wiring import warmup_steps
from fdi.observers.sensor_model import SensorNoise
from fdi.robot import Robot

__all__ = ["WARMUP_TIME_CONSTANTS", "Segments", "hold_finite", "observe", "segments_for"]

#: Warm-up overlap of each segment, in momentum-observer time constants ``1 / K``.
WARMUP_TIME_CONSTANTS = 10.0
#: Segments at most (rows of the batch).
MAX_SEGMENTS = 512
#: Fewest kept steps per segment: shorter ones spend most of their time warming up.
MIN_SEGMENT_STEPS = 200


class Segments:
    """The cut of ``n`` grid points into ``batch`` overlapping segments (module docstring).

    Args:
        n: Grid points.
        batch: Segments, >= 1.
        warmup: Overlap ``W`` of each segment after the first, steps.
    """

    def __init__(self, n: int, batch: int, warmup: int) -> None:
        self.n, self.batch, self.warmup = int(n), max(1, int(batch)), int(warmup)
        self.length = int(math.ceil(self.n / self.batch))  # L
        self.steps = self.length + (self.warmup if self.batch > 1 else 0)
        b = np.arange(self.batch)
        start = np.where(b == 0, 0, b * self.length - self.warmup)
        #: grid point fed to row b at step k, (steps, batch); -1 past the end
        src = start[None, :] + np.arange(self.steps)[:, None]
        self.source = np.where(src < self.n, src, -1)
        #: step of row b kept for its part of the grid
        self.first_kept = np.where(b == 0, 0, self.warmup)

    def gather(self, x: np.ndarray, fill: float = np.nan) -> np.ndarray:
        """``x (n, ...)`` per step and segment ``(steps, batch, ...)``; ``fill`` past the end."""
        out = x[np.clip(self.source, 0, None)]
        out[self.source < 0] = fill
        return out

    def stitch(self, series: np.ndarray) -> np.ndarray:
        """Segment series ``(steps, batch, ...)`` back onto the grid ``(n, ...)``."""
        parts = [series[k0 : k0 + self.length, b] for b, k0 in enumerate(self.first_kept.tolist())]
        return np.concatenate(parts)[: self.n]


def segments_for(n: int, spec: DiagnosisSpec, dt: float, batch: int | None = None) -> Segments:
    """The cut of ``n`` points: ``batch`` segments (default as many as useful, at most 512)."""
    warm = int(math.ceil(WARMUP_TIME_CONSTANTS / spec.momentum_gain / dt))
    warm = max(warm, 2 * warmup_steps(spec, dt))
    if batch is None:
        batch = min(MAX_SEGMENTS, max(1, n // MIN_SEGMENT_STEPS))
    return Segments(n, batch, warm)


def hold_finite(x: np.ndarray) -> np.ndarray:
    """``x (n, nv)``, each non-finite value replaced by the last finite one (0 before any)."""
    ok = np.isfinite(x)
    if ok.all():
        return np.array(x, dtype=float)
    idx = np.where(ok, np.arange(len(x))[:, None], -1)
    np.maximum.accumulate(idx, axis=0, out=idx)
    out = np.take_along_axis(np.where(ok, x, 0.0), np.clip(idx, 0, None), axis=0)
    out[idx < 0] = 0.0
    return out


def observe(
    q: np.ndarray,
    v: np.ndarray,
    tau: np.ndarray,
    *,
    spec: DiagnosisSpec,
    model: Robot,
    noise: SensorNoise,
    dt: float,
    friction: Callable[[np.ndarray], np.ndarray] | None = None,
    batch: int | None = None,
    velocity_weight: float = 0.5,
) -> dict[str, np.ndarray]:
    """Every observer output of ``spec`` (and the consistency residual) over a recording.

    Args:
        q: Measured positions ``(n, nv)``, rad; NaN where lost.
        v: Measured velocities ``(n, nv)``, rad/s; NaN where lost.
        tau: Torque input ``(n, nv)``, N·m; non-finite values are held.
        spec: The diagnosis settings (observers, gain ``K``).
        model: The model the observers run on.
        noise: The sensor noise the observers assume.
        dt: Grid period, s.
        friction: The model's friction ``tau_f(v)``, taken off the torque (None: none).
        batch: Segments (default :func:`segments_for`'s).
        velocity_weight: ``w`` of the consistency residual (:mod:`fdi.monitor.pipeline`).

    Returns:
        Output name -> series on the grid, ``(n, nv)`` per joint or ``(n,)`` per step.
    """
    n, _ = q.shape
    seg = segments_for(n, spec, dt, batch)
    y_q, y_v = seg.gather(q), seg.gather(v)
    u = seg.gather(hold_finite(tau), fill=0.0)
    diag = BatchDiagnosis(
        spec,
        model,
        noise,
        dt=dt,
        n_steps=seg.steps,
        batch=seg.batch,
        calibration=None,
        velocity_weight=velocity_weight,
        friction=friction,
    )
    for k in range(seg.steps):
        diag.step(k, y_q[k], y_v[k], u[k])
    return {name: seg.stitch(diag.outputs[name]) for name in diag.logged}
