"""The calibration of a protocol detector (:class:`fdi.Detector`): the noise, then its ``fit``.

:func:`fdi.detect.calibrate` hands a protocol detector here: each channel is
normalised, ``z = (r - offset) / scale`` with the median and ``1.4826 · MAD``
of the fault-free series (:meth:`NoiseModel.fit`), a copy of the detector is
fitted on ``z`` by its own ``fit``, and the copy run on the same ``z`` counts
the alarms its threshold raises there: the rate the calibration records.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from fdi.detect.events import alarm_onsets
from fdi.detect.noise import NoiseModel
from fdi.detect.protocol import Detector, ProtocolDetector
from fdi.detect.record import CalibrationData, CalibrationMethod, CalibrationTarget
from fdi.errors import PluginError

__all__ = ["fit_protocol"]


def fit_protocol(
    x: NDArray[np.float64],
    detector: Detector,
    noise: NoiseModel,
    dt: float,
    target: CalibrationTarget,
    source: str,
) -> tuple[Detector, CalibrationMethod, float, CalibrationData]:
    """A copy of ``detector`` fitted by its own ``fit`` on ``x (n, B, c)`` normalised by ``noise``.

    The copy is then run on the normalised series, and the alarms it raises
    there give the recorded rate (:func:`fdi.detect.calibrate` builds the record).

    Returns:
        The fitted copy, the method (empirical), its rate on the data, 1/h, and
        the description of the data.

    Raises:
        PluginError: If its ``fit`` does not return the detector (or ``None``).
    """
    n, runs, _ = x.shape
    z = noise.normalise(x)
    fitted = detector.clone()
    out = fitted.fit(z, dt, target.false_alarms_per_hour)
    if out is not None and out is not fitted:
        raise PluginError(f"detector {fitted.kind()!r}: fit must return self, got {out!r}")
    trace = ProtocolDetector(fitted, dt=dt).run(z)
    alarms = int(alarm_onsets(trace.alarms, trace.t).sum())
    hours = n * runs * dt / 3600.0
    zc = z - np.nanmean(z, axis=0)
    rho = np.nansum(zc[1:] * zc[:-1], axis=(0, 1)) / np.nansum(zc * zc, axis=(0, 1))
    data = CalibrationData(
        dt=dt,
        n_samples=n,
        n_runs=runs,
        hours=hours,
        autocorrelation=tuple(float(r) for r in rho),
        max_statistic=float(np.nanmax(trace.statistic)),
        alarms=alarms,
        source=source,
    )
    return fitted.clone(), CalibrationMethod.EMPIRICAL, alarms / hours, data
