"""The calibration of a protocol detector (:class:`fdi.Detector`): the noise, then its ``fit``.

:func:`fdi.detect.calibrate` hands a protocol detector here: each channel is
normalised, ``z = (r - offset) / scale`` with the median and ``1.4826 · MAD``
of the fault-free series (:meth:`NoiseModel.fit`), a copy of the detector is
fitted on ``z`` by its own ``fit``, and the copy run on the same ``z`` counts
the alarms its threshold raises there: the rate the calibration records.
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Any, cast

import numpy as np
from numpy.typing import ArrayLike

from fdi.detect.events import alarm_onsets
from fdi.detect.noise import NoiseModel, as_series
from fdi.detect.protocol import Detector, ProtocolDetector
from fdi.detect.record import Calibration, CalibrationData, CalibrationMethod, CalibrationTarget
from fdi.errors import PluginError

if TYPE_CHECKING:
    from fdi.scenario import SensorSpec

__all__ = ["fit_protocol"]


def fit_protocol(
    residuals: Any,
    detector: Detector,
    *,
    dt: float,
    target: CalibrationTarget | None,
    robot: str = "",
    joint_names: tuple[str, ...] = (),
    source: str = "",
    quantum: ArrayLike | None = None,
    sensors: SensorSpec | None = None,
) -> Calibration:
    """The calibration of a protocol detector: the noise, then its own :meth:`~Detector.fit`.

    The noise model is the median and ``1.4826 · MAD`` of each channel (the mean
    and standard deviation when ``target.robust`` is false); a copy of
    ``detector`` is fitted on the normalised series, then run on it, and the
    alarms it raises there give the recorded rate.

    Raises:
        PluginError: If its ``fit`` does not return the detector (or ``None``).
    """
    target = target if target is not None else CalibrationTarget()
    x = as_series(residuals, name="residuals")
    n, runs, nv = x.shape
    noise = NoiseModel.fit(x, robust=target.robust, quantum=quantum)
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
    return Calibration(
        detector=cast(Any, fitted.clone()),  # a protocol detector is its own configuration
        noise=noise,
        method=CalibrationMethod.EMPIRICAL,
        false_alarms_per_hour=alarms / hours,
        target=target,
        data=data,
        robot=robot,
        joint_names=tuple(joint_names),
        sensors=sensors,
    )
