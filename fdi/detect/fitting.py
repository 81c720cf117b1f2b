"""Thresholds calibrated from fault-free series to a target false-alarm rate per hour.

Given a fault-free series of the detector's input (``(n, nv)`` or a batch of
runs ``(n, B, nv)``, sampled every ``dt``) and a target of ``λ`` false alarms
per hour of operation of one run (summed over its ``nv`` channels, so
``λ / nv`` per channel):

1. **Noise.** Fit the offset and scale of each channel
   (:meth:`NoiseModel.fit`: median and ``1.4826 · MAD`` when robust; for a NIS,
   :meth:`NoiseModel.fit_nis`), and the lag-1 autocorrelation ``ρ₁`` of the
   normalised series.
2. **Theory**, where it exists and the normalised series is white
   (``|ρ₁| <= max_autocorrelation`` on every channel), with ``c = (λ / nv) dt / 3600``
   alarms per sample and channel:

   * fixed threshold, debounce ``n``: onsets occur with probability
     ``(1 - p) pⁿ`` per sample, ``p = 2 Q(h)``; solve ``(1 - p) pⁿ = c`` and
     ``h = Q⁻¹(p / 2)``;
   * CUSUM (with reset): alarms form a renewal process of mean spacing ARL₀, so
     ``h`` solves ``ARL₀(k, h) = 1 / c`` (two-sided; by the integral equation or
     Siegmund's approximation, see :mod:`fdi.detect.arl`);
   * χ² test: each onset is an exceedance, so ``p = c`` bounds the rate and
     ``h = chi2.isf(c, m W)``.

   With ``method = auto`` the theory is used only where the data cannot
   support the target themselves (fewer than ``min_count`` alarms per channel at
   the target in the data), and its threshold is then checked on the data:
   if it raises more alarms there than a Poisson count of mean ``λ T`` makes
   plausible (tail probability < 0.001), the empirical method is used instead.
3. **Empirical** otherwise (the GLR, coloured, quantised or heavy-tailed
   residuals), channel by channel: run the detector with an infinite threshold
   to get its statistic ``s``, map it to the log-likelihood scale (``y = s² / 2``
   for the fixed threshold, ``y = s`` otherwise), and set each channel's
   threshold for ``λ / nv`` alarms per hour (:func:`fdi.detect.tail.fit_channel`):
   from the data alone when they hold at least ``min_count`` alarms at that
   rate, otherwise by an exponential tail fitted to the largest excursions and
   extrapolated (its fewest peaks and a margin in standard errors: ``target.tail``,
   :class:`~fdi.detect.tail.TailSpec`), the decades of extrapolation recorded with the time the data
   would need not to extrapolate (a channel with too few excursions for a fit
   of its own shares one fitted over every channel). A threshold is the one
   fitted for the target, but never below its **white-noise floor**: the level
   the statistic needs for ``λ / nv`` per hour on white input, by the theory of
   step 2 (fixed threshold, CUSUM, χ² on one sample; no floor for the GLR and a
   longer χ² window, :mod:`fdi.detect.white`), where a tail fit extrapolated
   below the white-noise level. No margin is added unless ``safety_factor`` asks
   for one, and the predicted rate is that of the threshold used: the larger of
   the fit's and white noise's there. A quantised channel (an encoder-derived
   residual) has no floor: its few bounded levels, summed by a CUSUM, can make a
   tail lighter than white noise's, and at the floor it would alarm far below its
   share.

The noise scale of a channel whose input is quantised (a residual computed from
encoder counts) is ``sqrt(σ̂² + Δ² / 12)``, ``Δ`` the residual's quantisation
step (:meth:`NoiseModel.fit`): a nearly still joint whose residual takes a few
levels then keeps a scale of at least the rounding error's, instead of a
median-based spread far below one count.

The :class:`~fdi.detect.record.Calibration` records the detector
configuration with its threshold, the noise model, the method used, the
predicted false-alarm rate, the sensor model and a description of the data; it
saves to and loads from TOML or JSON.
"""

from __future__ import annotations

import dataclasses
import functools
import math
from typing import TYPE_CHECKING, Any, cast

import numpy as np
from numpy.typing import ArrayLike, NDArray

from fdi.detect.events import alarm_onsets
from fdi.detect.noise import NoiseModel, as_series
from fdi.detect.protocol import Detector
from fdi.detect.protocol_fit import fit_protocol
from fdi.detect.record import (
    Calibration,
    CalibrationData,
    CalibrationMethod,
    CalibrationTarget,
)
from fdi.detect.registry import entry_for_config, make_detector
from fdi.detect.tail import ChannelFit, fit_channel
from fdi.detect.white import white_floor, white_rate, white_threshold
from fdi.errors import ConfigError, ShortDataError

if TYPE_CHECKING:
    from fdi.detect.factory import DetectorConfig
    from fdi.scenario import SensorSpec

__all__ = ["calibrate"]

_SECONDS_PER_HOUR = 3600.0
_POISSON_CHECK = 1e-3


def calibrate(
    residuals: ArrayLike,
    detector: DetectorConfig,
    *,
    dt: float = 1e-3,
    target: CalibrationTarget | None = None,
    robot: str = "",
    joint_names: tuple[str, ...] = (),
    sensors: SensorSpec | None = None,
    source: str = "",
    quantum: ArrayLike | None = None,
) -> Calibration:
    """Calibrate ``detector``'s threshold on a fault-free series (see the module docstring).

    Args:
        residuals: The detector's fault-free input ``(n, nv)`` or ``(n, B, nv)``
            (a residual, or a NIS for the χ² test); NaN samples are ignored.
        detector: The detector configuration; its threshold is replaced. A
            detector of the protocol (:class:`fdi.Detector`) is fitted by its own
            ``fit`` instead (:func:`fdi.detect.protocol_fit.fit_protocol`).
        dt: Sampling period, s.
        target: False-alarm target and method (default: 1 per hour, automatic).
        robot: Robot name, recorded and checked on load.
        joint_names: Joint name of each channel, recorded.
        sensors: Sensor model of the runs, recorded.
        source: Description of the data, recorded.
        quantum: Quantisation step of each channel of the input, in its unit (0:
            not quantised); floors the noise scale (see :meth:`NoiseModel.fit`).

    Raises:
        ConfigError: If ``method = theory`` for a detector without theory (GLR).
        ValueError: If the series is too short or flat to fit the noise or the tail.
    """
    target = target if target is not None else CalibrationTarget()
    if not dt > 0:
        raise ValueError(f"dt must be > 0 s, got {dt}")
    x = as_series(residuals, name="residuals")
    nv = x.shape[2]
    if joint_names and len(joint_names) != nv:
        raise ValueError(f"joint_names must name {nv} channels, got {len(joint_names)}")
    if isinstance(detector, Detector) and detector.kind() == "chi2":
        noise = NoiseModel.fit_nis(x, cast(Any, detector).dof, robust=target.robust)
    else:
        noise = NoiseModel.fit(x, robust=target.robust, quantum=quantum)
    if isinstance(detector, Detector) and type(detector).engine is None:
        fit = fit_protocol(x, detector, noise, dt, target, source)  # a plugin's own fit
    else:
        fit = _fit_threshold(x, detector, noise, dt, target, source)
    config, used, rate, record = fit
    return Calibration(
        detector=cast(Any, config),  # a plugin detector is its own configuration
        noise=noise,
        method=used,
        false_alarms_per_hour=float(rate),
        target=target,
        data=record,
        robot=robot,
        joint_names=tuple(joint_names),
        sensors=sensors,
    )


def fit_normalised(
    z: ArrayLike, detector: DetectorConfig, *, dt: float, false_alarms_per_hour: float
) -> DetectorConfig:
    """``detector`` with the threshold :func:`calibrate` fits, on an already normalised series.

    What :meth:`fdi.Detector.fit` of a shipped detector does: steps 2 and 3 of the
    module docstring on ``z (n, B, c)`` with the identity noise model and the
    default :class:`CalibrationTarget` at ``false_alarms_per_hour``.
    """
    x = as_series(z, name="z")
    target = CalibrationTarget(false_alarms_per_hour=false_alarms_per_hour)
    return _fit_threshold(x, detector, NoiseModel.identity(x.shape[2]), dt, target, "")[0]


def _fit_threshold(
    x: NDArray[np.float64],
    detector: DetectorConfig,
    noise: NoiseModel,
    dt: float,
    target: CalibrationTarget,
    source: str,
) -> tuple[DetectorConfig, CalibrationMethod, float, CalibrationData]:
    """Steps 2 and 3 of the module docstring on ``x (n, B, nv)`` normalised by ``noise``.

    Returns:
        The detector with its threshold, the method used, the predicted rate, 1/h,
        and the description of the data.
    """
    from scipy import stats

    n, batch, nv = x.shape
    kind = entry_for_config(detector).kind
    z = noise.normalise(x)
    rho = _lag1(z if kind != "chi2" else z - np.nanmean(z, axis=(0, 1)))
    hours = n * batch * dt / _SECONDS_PER_HOUR
    lam = target.false_alarms_per_hour
    stat = make_detector(_with_threshold(detector, math.inf), noise=noise, dt=dt).run(x).statistic
    # a closed-form rate: the fixed threshold, the resetting CUSUM and the χ² test (not the
    # GLR, nor a plugin's detector, whose threshold is fitted to its statistic's tail)
    has_theory = kind in ("threshold", "chi2") or (kind == "cusum" and detector.reset)
    method = target.method
    if method is CalibrationMethod.THEORY and kind not in ("threshold", "chi2", "cusum"):
        label = "the GLR" if kind == "glr" else f"detector {kind!r}"
        raise ConfigError(
            f"{label} has no closed-form false-alarm rate; use 'empirical' or 'auto'",
            key="method",
        )
    fits: list[ChannelFit] | None = None
    config: DetectorConfig
    seen: int | None
    supported = lam / nv * hours >= target.min_count  # the data hold the target's alarms
    if method is CalibrationMethod.EMPIRICAL or (
        method is CalibrationMethod.AUTO
        and (
            supported
            or not has_theory
            or float(np.nanmax(np.abs(rho))) > target.max_autocorrelation
        )
    ):
        config, rate, fits = _empirical(detector, stat, hours, lam, target, dt, noise.quantum)
        seen = None
    else:
        config, rate = white_threshold(detector, dt, lam / nv, target.arl_method)
        rate *= nv
        seen = _alarms(config, noise, dt, x)
        if (
            method is CalibrationMethod.AUTO
            and seen
            and stats.poisson.sf(seen - 1, lam * hours) < _POISSON_CHECK
        ):
            # More alarms on the data than the theory allows: its tails are heavier.
            config, rate, fits = _empirical(detector, stat, hours, lam, target, dt, noise.quantum)
            seen = None
    if fits is None:
        used = CalibrationMethod.THEORY
    elif any(f.extrapolation > 0 for f in fits):
        used = CalibrationMethod.TAIL
    else:
        used = CalibrationMethod.EMPIRICAL
    tails = [f for f in fits or () if f.tail_level is not None]
    record = CalibrationData(
        dt=float(dt),
        n_samples=n,
        n_runs=batch,
        hours=hours,
        autocorrelation=tuple(float(r) for r in rho),
        max_statistic=float(np.nanmax(stat)),
        alarms=_alarms(config, noise, dt, x) if seen is None else seen,
        source=source,
        tail_level=None if not tails else max(float(f.tail_level or 0.0) for f in tails),
        tail_scale=None if not tails else max(float(f.tail_scale or 0.0) for f in tails),
        excursions=None if fits is None else sum(f.excursions for f in fits),
        channel_rates=None if fits is None else tuple(f.rate for f in fits),
        extrapolation=None if fits is None else tuple(f.extrapolation for f in fits),
        hours_needed=None if fits is None else target.min_count * nv / lam,
    )
    return config, used, rate, record


def _with_threshold(config: DetectorConfig, h: float | tuple[float, ...]) -> DetectorConfig:
    # the χ² test watches one channel: it only ever gets one value
    return dataclasses.replace(config, threshold=h)  # type: ignore[arg-type]


def _alarms(config: DetectorConfig, noise: NoiseModel, dt: float, x: NDArray) -> int:
    trace = make_detector(config, noise=noise, dt=dt).run(x)
    return int(np.count_nonzero(alarm_onsets(trace.alarms, trace.t)))


def _lag1(z: NDArray[np.float64]) -> NDArray[np.float64]:
    """Lag-1 autocorrelation per channel of ``z (n, B, nv)``, pooling runs, ignoring NaN."""
    a, b = z[:-1], z[1:]
    ok = ~(np.isnan(a) | np.isnan(b))
    a, b = np.where(ok, a, 0.0), np.where(ok, b, 0.0)
    num = np.sum(a * b, axis=(0, 1))
    den = np.sqrt(np.sum(a * a, axis=(0, 1)) * np.sum(b * b, axis=(0, 1)))
    return np.divide(num, den, out=np.zeros_like(num), where=den > 0)


def _pooled_fit(
    rows: NDArray[np.float64], hours: float, rate: float, q: float, target: CalibrationTarget
) -> ChannelFit:
    """:func:`fit_channel` from the quantile ``q``, else the first of 0.95, 0.9, 0.8 that fits.

    Raises:
        ValueError: The last quantile's, when none fits.
    """
    quantiles = [q, *(x for x in (0.95, 0.9, 0.8) if x < q)]
    fit = functools.partial(fit_channel, min_count=target.min_count, tail=target.tail)
    for quantile in quantiles[:-1]:
        try:
            return fit(rows, hours, rate, tail_quantile=quantile)
        except ValueError:
            pass
    return fit(rows, hours, rate, tail_quantile=quantiles[-1])


def _empirical(
    config: DetectorConfig,
    stat: NDArray[np.float64],
    hours: float,
    lam: float,
    target: CalibrationTarget,
    dt: float,
    quantum: tuple[float, ...] = (),
) -> tuple[DetectorConfig, float, list[ChannelFit]]:
    """Per-channel thresholds for ``lam / nv`` alarms per hour each; the predicted total rate.

    Each channel's fitted level is raised to the white-noise floor where it lies below
    (:func:`fdi.detect.white.white_floor`), and its predicted rate is the larger of the
    fit's and white noise's at the threshold used. A quantised channel (``quantum > 0``,
    one per statistic channel) keeps its fitted level: its few bounded levels can make
    a tail lighter than white noise's, which the floor would over-shoot.
    """
    squared = entry_for_config(config).kind == "threshold"
    # y on the log-likelihood scale: s²/2 for |z|, s itself for CUSUM, GLR and χ².
    y = 0.5 * stat * stat if squared else stat
    nv = y.shape[2]
    q, least = target.tail_quantile, target.min_count
    fits: list[ChannelFit] = []
    pooled: ChannelFit | None = None
    for j in range(nv):
        try:
            fits.append(
                fit_channel(
                    y[:, :, j].T,
                    hours,
                    lam / nv,
                    tail_quantile=q,
                    min_count=least,
                    tail=target.tail,
                )
            )
        except ValueError:
            # Too few excursions on the channel: one fit over every channel, as a run
            # of nv times the hours, at the channel's share; counted from lower
            # quantiles when a slow statistic (a long CUSUM or χ² window) crosses its
            # 0.99 quantile too rarely for the fit.
            if pooled is None:
                rows = np.moveaxis(y, 0, -1).reshape(-1, y.shape[0])
                try:
                    pooled = _pooled_fit(rows, hours * nv, lam / nv, q, target)
                except ValueError as e:
                    raise ShortDataError(
                        f"{entry_for_config(config).kind}: cannot be calibrated on "
                        f"{hours * 3600:.4g} s of fault-free data: {e}; raise "
                        "diagnosis.calibration_runs",
                        key="diagnosis.detectors",
                    ) from e
            fits.append(pooled)
    # the white-noise floor: the least threshold white input needs at λ / nv per channel
    floor = white_floor(config, dt, lam / nv, target.arl_method)
    h = []
    rate = 0.0
    steps = quantum if len(quantum) == len(fits) else (0.0,) * len(fits)
    for f, step in zip(fits, steps, strict=True):
        level = math.sqrt(2.0 * max(f.level, 0.0)) if squared else f.level
        own = None if step > 0 else floor  # no floor on a quantised channel
        floored = own is not None and level < own
        hj = target.safety_factor * (own if floored and own is not None else level)
        h.append(hj)
        if target.safety_factor == 1.0 and not floored:
            fitted = f.rate
        else:  # the rate at the raised threshold, on the tail fit or the data's peaks
            fitted = _rate_at(f, 0.5 * hj * hj if squared else hj)
        white = white_rate(config, dt, hj, target.arl_method) if own is not None else None
        rate += fitted if white is None else max(fitted, white)
    return _with_levels(config, tuple(h)), rate, fits


def _rate_at(fit: ChannelFit, y: float) -> float:
    """Predicted rate at level ``y`` above the fitted one (tail fit or, without one, the data)."""
    if fit.tail_level is None or fit.tail_scale is None:
        return fit.rate  # the data's rate at the fitted level: an upper bound
    return fit.rate * math.exp(-(y - fit.level) / fit.tail_scale)


def _with_levels(config: DetectorConfig, h: tuple[float, ...]) -> DetectorConfig:
    """``config`` with one threshold per channel (one value when they are equal or one channel).

    A registered detector whose configuration takes a single threshold gets the
    largest, which keeps every channel at or below its target.
    """
    if len(set(h)) == 1:
        return _with_threshold(config, h[0])
    try:
        return _with_threshold(config, h)
    except (ConfigError, TypeError):
        return _with_threshold(config, max(h))
