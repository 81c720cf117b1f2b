"""A toy detector and a toy observer, registered from the tests as a plugin author would.

- ``peak``: alarms while ``|z|`` exceeds its threshold, calibrated as a quantile of
  ``|z|`` on the fault-free series; it watches the toy observer's output.
- ``lowpass``: the momentum residual through a first-order low-pass,
  ``y_k = y_{k-1} + α (r_k - y_{k-1})``, one series ``lowpass`` per joint, N·m.

:func:`registered` adds both to their tables for the length of a ``with`` block.
"""

from __future__ import annotations

import contextlib
import dataclasses
import math
from collections.abc import Iterator
from typing import Any

import numpy as np

from fdi.detect import (
    DETECTORS,
    BatchDetector,
    Calibration,
    CalibrationData,
    CalibrationMethod,
    CalibrationTarget,
    DetectorEntry,
    NoiseModel,
)
from fdi.detect.noise import as_series
from fdi.observers import (
    OBSERVERS,
    MomentumObserver,
    MomentumObserverConfig,
    Observer,
    ObserverEntry,
)
from fdi.records import ChannelDecl, SeriesDecl


@dataclasses.dataclass(frozen=True)
class PeakConfig:
    """``threshold`` on ``|z|``; ``quantile`` of fault-free ``|z|`` it is calibrated to."""

    threshold: float = math.inf
    quantile: float = 0.9999


class PeakDetector(BatchDetector):
    """Alarm while ``|z| > threshold``."""

    kind = "peak"

    def __init__(self, config: PeakConfig, **kwargs: Any) -> None:
        super().__init__(**kwargs)
        self.config = config

    @property
    def threshold(self) -> np.ndarray:
        return np.full(self.nv, self.config.threshold)

    def _reset_state(self) -> None:
        pass

    def _step(self, z: np.ndarray) -> np.ndarray:
        np.abs(z, out=self._stat)
        return self._stat > self.config.threshold


def fit_peak(
    residuals: Any, detector: Any, *, dt: float, target: Any, **record: Any
) -> Calibration:
    """Threshold = the ``quantile`` of ``|z|`` over the fault-free series."""
    x = as_series(residuals)
    noise = NoiseModel.fit(x)
    z = np.abs(noise.normalise(x))
    h = float(np.nanquantile(z, detector.quantile))
    n, runs, _ = x.shape
    hours = n * runs * dt / 3600.0
    data = CalibrationData(
        dt=dt,
        n_samples=n,
        n_runs=runs,
        hours=hours,
        autocorrelation=tuple(0.0 for _ in range(x.shape[2])),
        max_statistic=float(np.nanmax(z)),
        alarms=0,
        source=record.get("source", ""),
    )
    return Calibration(
        detector=dataclasses.replace(detector, threshold=h),
        noise=noise,
        method=CalibrationMethod.EMPIRICAL,
        false_alarms_per_hour=(1.0 - detector.quantile) * n * runs / hours,
        target=target if target is not None else CalibrationTarget(),
        data=data,
        robot=record.get("robot", ""),
        joint_names=tuple(record.get("joint_names", ())),
    )


PEAK = DetectorEntry(
    "peak", PeakConfig, PeakDetector, ("lowpass",), "|z|", "σ", fit=fit_peak,
    description="toy: |z| above a calibrated quantile",
)  # fmt: skip


class LowPassResidual(Observer):
    """The momentum residual low-passed with ``alpha`` per step."""

    def __init__(self, robot: Any, dt: float, gain: float, alpha: float = 0.05) -> None:
        super().__init__(robot, dt)
        self._inner = MomentumObserver(robot, dt, MomentumObserverConfig(gain=gain))
        self.mass_every = self._inner.mass_every
        self.alpha = alpha
        self.lowpass = np.zeros((1, robot.nv))

    def _reset(self, batch: int) -> None:
        self._inner.reset(batch)
        self.lowpass = np.zeros((batch, self.robot.nv))

    def step(self, terms: Any) -> np.ndarray:
        r = self._inner.step(terms)
        # y_k = y_{k-1} + α (r_k - y_{k-1})
        self.lowpass += self.alpha * (r - self.lowpass)
        self._residual = self.lowpass
        return self._residual


LOWPASS = ObserverEntry(
    "lowpass",
    lambda ctx: LowPassResidual(ctx.robot, ctx.dt, ctx.diagnosis.momentum_gain),
    ChannelDecl(
        "/observer/lowpass",
        "fdi.test.LowPass",
        (SeriesDecl("lowpass", ("nv",), "N·m", "low-passed momentum residual"),),
    ),
    description="toy: low-passed momentum residual",
)


@contextlib.contextmanager
def registered() -> Iterator[None]:
    """Register ``peak`` and ``lowpass``; undo on leaving."""
    with OBSERVERS.registered(LOWPASS), DETECTORS.registered(PEAK):
        yield
