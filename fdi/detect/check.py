"""A conformance check of a registered detector kind, in the spirit of Gymnasium's ``check_env``.

:func:`check_detector` builds the kind's detector from its default settings,
runs it on a seeded series (white noise with a mean shift half way, a missing
sample, on ``channels`` channels of a batch of runs), and checks that

- the online loop (``reset`` then one ``update`` per sample) and the offline
  twin (:meth:`~fdi.detect.base.BatchDetector.run`) give the same alarms and
  statistic, bit for bit;
- each run gives the same result alone as inside the batch (batch-invariant);
- the same seed gives the same result (deterministic), and a missing (NaN)
  sample raises no alarm;
- the declared outputs are there with their shapes: alarms and statistic
  ``(n, B, c)``, threshold ``(c,)``, the name is the kind;
- its calibration (the entry's fitting function) gives a record that builds
  the detector and survives a round trip through its file format.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from fdi.detect.base import BatchDetector
from fdi.detect.fitting import calibrate
from fdi.detect.record import Calibration, CalibrationTarget
from fdi.detect.registry import DETECTORS, DetectorContext, DetectorEntry
from fdi.errors import ConformanceError

__all__ = ["check_detector", "sample_input"]


def sample_input(
    entry: DetectorEntry, *, n: int = 600, batch: int = 3, channels: int = 2, seed: int = 0
) -> np.ndarray:
    """A seeded test series ``(n, batch, channels)``: noise, a shift at ``n/2``, one NaN.

    The noise is standard Gaussian for a residual, ``χ²(1)`` for a NIS (a kind
    that watches only ``"nis"``); the shift is 4 standard deviations (or a factor 4).
    """
    rng = np.random.default_rng(seed)
    x = rng.standard_normal((n, batch, channels))
    if entry.watches == ("nis",):
        x = x * x
        x[n // 2 :] *= 4.0
    else:
        x[n // 2 :] += 4.0
    x[n // 3, 0, 0] = np.nan
    return x


def _fail(kind: str, rule: str) -> ConformanceError:
    return ConformanceError(f"detector {kind!r}: {rule}")


def check_detector(
    kind: str | DetectorEntry, *, nv: int = 2, seed: int = 0, calibration: bool = True
) -> None:
    """Check a registered detector kind against the rules of the family (module docstring).

    Args:
        kind: The kind's name or its table entry.
        nv: Joints of the context its default settings are made for.
        seed: Seed of the test series.
        calibration: Also check its calibration (fits on a longer fault-free series).

    Raises:
        ConformanceError: Naming the kind and the rule it breaks.
    """
    entry = DETECTORS.get(kind) if isinstance(kind, str) else kind
    name = entry.kind
    config = entry.make_config(DetectorContext(nv=nv))
    x = sample_input(entry, seed=seed)
    n, batch, channels = x.shape

    def make() -> BatchDetector:
        cls: Any = entry.detector
        det: BatchDetector = cls(config, dt=1e-3)
        return det

    det = make()
    if det.name != name:
        raise _fail(name, f"reports events as {det.name!r}, not its kind")
    trace = det.run(x)
    if trace.alarms.shape != x.shape or trace.alarms.dtype != np.bool_:
        raise _fail(name, f"offline alarms are {trace.alarms.dtype} {trace.alarms.shape}")
    if trace.statistic.shape != x.shape:
        raise _fail(name, f"offline statistic has shape {trace.statistic.shape}, not {x.shape}")
    if trace.threshold.shape != (channels,):
        raise _fail(name, f"threshold has shape {trace.threshold.shape}, not ({channels},)")
    online = make()
    online.reset(batch, channels)
    alarms = np.zeros(x.shape, dtype=bool)
    stat = np.empty(x.shape)
    for k in range(n):
        a = online.update(x[k], k * 1e-3)
        if a.shape != (batch, channels):
            raise _fail(name, f"update returned shape {a.shape}, not {(batch, channels)}")
        alarms[k], stat[k] = a, online.statistic
    if not np.array_equal(alarms, trace.alarms):
        raise _fail(name, "the online loop and the offline run give different alarms")
    if not np.array_equal(stat, trace.statistic, equal_nan=True):
        raise _fail(name, "the online loop and the offline run give different statistics")
    if trace.alarms[n // 3, 0, 0]:
        raise _fail(name, "a missing (NaN) sample raised an alarm")
    for b in range(batch):
        alone = make().run(x[:, b : b + 1])
        if not (
            np.array_equal(alone.alarms[:, 0], trace.alarms[:, b])
            and np.array_equal(alone.statistic[:, 0], trace.statistic[:, b], equal_nan=True)
        ):
            raise _fail(name, f"run {b} alone differs from run {b} inside the batch")
    again = make().run(sample_input(entry, seed=seed))
    if not np.array_equal(again.statistic, trace.statistic, equal_nan=True):
        raise _fail(name, "the same seed gave a different result")
    if calibration:
        _check_calibration(entry, config, seed)


def _check_calibration(entry: DetectorEntry, config: Any, seed: int) -> None:
    name = entry.kind
    rng = np.random.default_rng(seed + 1)
    free = rng.standard_normal((20_000, 2, 2))
    if entry.watches == ("nis",):
        free = free * free
    fit = entry.fit if entry.fit is not None else calibrate
    cal = fit(
        free,
        config,
        dt=1e-3,
        target=CalibrationTarget(),
        robot="check",
        joint_names=("a", "b"),
        source="conformance check",
    )
    if not isinstance(cal, Calibration) or type(cal.detector) is not entry.config:
        raise _fail(name, f"its fit returned {type(cal).__name__}, not a Calibration of its kind")
    if Calibration.from_dict(cal.to_dict()) != cal:
        raise _fail(name, "its calibration does not survive a round trip through its file")
    det = cal.make_detector()
    det.reset(1, 2)
    if not np.all(np.isfinite(det.threshold)):
        raise _fail(name, f"its calibrated threshold is not finite: {det.threshold}")
