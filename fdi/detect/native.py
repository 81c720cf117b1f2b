"""The base of the shipped detectors: a protocol class whose batched engine does the work."""

from __future__ import annotations

import math
from typing import Any, ClassVar, cast

import numpy as np
from numpy.typing import NDArray

from fdi.detect.base import BatchDetector, LevelDetector
from fdi.detect.fitting import fit_normalised
from fdi.detect.protocol import Detector

__all__ = ["NativeDetector"]


class NativeDetector(Detector):
    """A detector whose :attr:`~Detector.engine` does the work: the shipped ones.

    The engine (a :class:`~fdi.detect.base.BatchDetector` subclass built as
    ``engine(self, noise=, dt=, name=)``, with an exact offline pass and a compiled
    kernel) is what the diagnosis runs; :meth:`update` steps one on the normalised
    samples, and :meth:`fit` is the theory-or-tail fit of :func:`fdi.detect.calibrate`
    on the normalised series. Subclasses are validated dataclasses whose fields are
    the parameters. The diagnosis restarts rows through the engine, so a
    ``reset`` parameter (restart after an alarm) may take the name of
    :meth:`Detector.reset`.
    """

    engine: ClassVar[type[BatchDetector]]
    _stepper: BatchDetector | None = None

    def __init_subclass__(cls, **kwargs: Any) -> None:
        """Make the first class naming an engine its default parameters (``engine()`` runs it)."""
        super().__init_subclass__(**kwargs)
        engine = vars(cls).get("engine")
        if isinstance(engine, type) and issubclass(engine, LevelDetector):
            if vars(engine).get("config_type") is None:
                engine.config_type = cls

    def fit(self, z: NDArray[np.float64], dt: float, false_alarms_per_hour: float) -> Detector:
        """Fit the threshold on the normalised fault-free ``z (n, B, c)``; returns ``self``."""
        far = false_alarms_per_hour
        fitted = fit_normalised(z, cast(Any, self), dt=dt, false_alarms_per_hour=far)
        for key, value in fitted.get_params().items():
            setattr(self, key, value)
        self._stepper = None
        return self

    def update(self, z: NDArray[np.float64]) -> NDArray[np.float64]:
        """The statistic ``(B, c)`` after the normalised sample ``z (B, c)``; see :attr:`alarms`."""
        x = np.asarray(z, dtype=np.float64)
        det = self._stepper
        if det is None or det.statistic.shape != x.shape:
            det = self._stepper = self.batched()
            det.reset(*x.shape)
            self._alarms = np.zeros(x.shape, dtype=bool)
        self._alarms = det.update(x, 0.0 if math.isnan(det.time) else det.time + det.dt)
        return det.statistic.copy()

    @property
    def alarms(self) -> NDArray[np.bool_]:
        """The alarms ``(B, c)`` of the last :meth:`update` (debounce, hold and resets applied)."""
        if self._stepper is None:
            raise ValueError(f"detector {self.kind()!r} has not been updated")
        return self._alarms.copy()

    def restart(self, rows: NDArray[np.intp]) -> None:
        """Return rows ``rows`` of the batch :meth:`update` steps to their state before any sample.

        (Its ``reset`` may be a parameter: restarting after an alarm.)
        """
        if self._stepper is not None:
            self._stepper.restart(rows)
