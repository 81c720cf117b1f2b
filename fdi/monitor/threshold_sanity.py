"""Per-channel threshold sanity: a calibrated threshold far above its siblings is flagged.

A detector's thresholds are calibrated channel by channel on fault-free runs
(:func:`fdi.detect.fitting.calibrate`). One channel whose threshold comes out
many times above the others of the same output says that its fault-free
statistic there was unlike the rest: a training motion that moves that joint
where the task never does (the UR5's wrist 3 turns 0.8 rad at up to 1.7 rad/s in
the identification's Fourier excitation and not at all on its task), a tail fit
dominated by one excursion, or a noise scale near zero. Its detection floor rises
with it: a CUSUM of reference ``k`` and threshold ``h`` finds a step of ``δ``
noise scales within ``D`` samples only when ``δ >= k + h / D``.

:func:`threshold_outliers` compares each channel's threshold with the median of
the detector's channels of the same output (the momentum residual's channels
with each other, the consistency residual's with each other)::

    ratio_j = h_j / median_{i in output(j)} h_i      flagged when ratio_j > factor

and :func:`check_thresholds` refuses a calibration with such a channel, naming
the detector, joint, threshold, median and factor. :func:`at_white_floor` names the
channels at the other end: those whose tail fit extrapolated below the level white
noise needs, raised to that floor (:mod:`fdi.detect.white`). :func:`review_thresholds` is what
:func:`fdi.fit` calls on every fit's calibration, as ``diagnosis.threshold_check``
says: ``"warn"`` (the default) warns with that message, ``"refuse"`` raises it,
``"off"`` skips the check.
"""

from __future__ import annotations

import math
import warnings
from collections import defaultdict
from collections.abc import Mapping
from dataclasses import dataclass

import numpy as np

from fdi.detect.calibration_set import CalibrationSet
from fdi.detect.record import Calibration
from fdi.errors import ThresholdOutlierError

__all__ = [
    "DEFAULT_FACTOR",
    "at_white_floor",
    "THRESHOLD_CHECKS",
    "ThresholdOutlier",
    "check_thresholds",
    "review_thresholds",
    "threshold_outliers",
]

#: Ratio to the output's median threshold above which a channel is flagged. The task-
#: calibrated UR5 CUSUM thresholds span 4.7-58.7 (ratios 0.5-6.3 to their median 9.3);
#: with the excitation among the calibration motions wrist 3's reached 312-492 (18-43x).
DEFAULT_FACTOR = 10.0
#: Values of ``diagnosis.threshold_check``: what a fit does with a flagged channel.
THRESHOLD_CHECKS = ("warn", "refuse", "off")


@dataclass(frozen=True)
class ThresholdOutlier:
    """One channel whose threshold is far above its output's median.

    Attributes:
        detector: The detector's name (``"cusum"``).
        channel: The channel's name (``"wrist_3_joint"``, ``"wrist_3_joint/consistency"``).
        threshold: Its threshold, in the detector's statistic unit.
        median: The median threshold of the detector's channels of the same output.
        ratio: ``threshold / median``.
    """

    detector: str
    channel: str
    threshold: float
    median: float
    ratio: float

    def describe(self) -> str:
        """One line: detector, channel, threshold, median and ratio."""
        return (
            f"{self.detector} threshold on {self.channel} is {self.threshold:.4g}, "
            f"{self.ratio:.1f}x the median {self.median:.4g} of its output's channels"
        )


def _output(channel: str) -> str:
    """The output a channel belongs to: the part after the joint name, ``""`` for the first."""
    return channel.split("/", 1)[1] if "/" in channel else ""


def _thresholds(cal: Calibration) -> dict[str, float]:
    """Channel name -> threshold of one calibrated detector (``{}`` without one)."""
    value = getattr(cal.detector, "threshold", None)
    if value is None:
        return {}
    values = np.atleast_1d(np.asarray(value, dtype=float))
    names = list(cal.joint_names) or [str(k) for k in range(values.size)]
    if values.size == 1 and len(names) > 1:  # one threshold shared by every channel
        values = np.full(len(names), values[0])
    if len(names) != values.size:
        names = [str(k) for k in range(values.size)]
    return dict(zip(names, (float(v) for v in values), strict=True))


def threshold_outliers(
    calibration: CalibrationSet | Mapping[str, Calibration],
    factor: float = DEFAULT_FACTOR,
) -> tuple[ThresholdOutlier, ...]:
    """The channels whose threshold exceeds ``factor`` times their output's median.

    Args:
        calibration: A calibration set, or detector name -> its calibration.
        factor: The ratio to the median above which a channel is flagged, > 1.

    Returns:
        The flagged channels, by detector in the set's order and channel order; an
        output with fewer than three channels has no median to stand against and
        is not checked.

    Raises:
        ConfigError: ``factor`` is not a finite number > 1.
    """
    from fdi.errors import ConfigError

    if not (
        isinstance(factor, int | float)
        and not isinstance(factor, bool)
        and math.isfinite(factor)
        and factor > 1
    ):
        raise ConfigError(
            f"must be a finite ratio > 1 to the median threshold, got {factor!r}",
            key="factor",
        )
    detectors = calibration.detectors if isinstance(calibration, CalibrationSet) else calibration
    out: list[ThresholdOutlier] = []
    for name, cal in detectors.items():
        by_output: dict[str, dict[str, float]] = defaultdict(dict)
        for channel, h in _thresholds(cal).items():
            by_output[_output(channel)][channel] = h
        for group in by_output.values():
            finite = [h for h in group.values() if math.isfinite(h) and h > 0]
            if len(finite) < 3:
                continue
            median = float(np.median(finite))
            for channel, h in group.items():
                if math.isfinite(h) and h > factor * median:
                    out.append(ThresholdOutlier(name, channel, h, median, h / median))
    return tuple(out)


def check_thresholds(
    calibration: CalibrationSet | Mapping[str, Calibration],
    factor: float = DEFAULT_FACTOR,
    *,
    source: str = "",
) -> None:
    """Refuse a calibration with a channel :func:`threshold_outliers` flags.

    Args:
        calibration: A calibration set, or detector name -> its calibration.
        factor: The ratio to the median above which a channel is refused, > 1.
        source: Where the calibration came from (a scenario or file), for the message.

    Raises:
        ThresholdOutlierError: Names every flagged channel and what would be valid.
    """
    found = threshold_outliers(calibration, factor)
    if found:
        raise ThresholdOutlierError(_message(found, factor, source), outliers=found)


def review_thresholds(
    calibration: CalibrationSet | Mapping[str, Calibration],
    mode: str = "warn",
    factor: float = DEFAULT_FACTOR,
    *,
    source: str = "",
) -> tuple[ThresholdOutlier, ...]:
    """The fit's check: warn about, refuse or skip the channels :func:`threshold_outliers` flags.

    Args:
        calibration: A calibration set, or detector name -> its calibration.
        mode: One of :data:`THRESHOLD_CHECKS`: ``"warn"`` issues a ``RuntimeWarning``
            with :func:`check_thresholds`'s message, ``"refuse"`` raises it, ``"off"``
            checks nothing.
        factor: The ratio to the median above which a channel is flagged, > 1.
        source: Where the calibration came from (a scenario or file), for the message.

    Returns:
        The flagged channels (``()`` with ``"off"``).

    Raises:
        ThresholdOutlierError: With ``"refuse"`` and a flagged channel.
        ConfigError: An unknown ``mode`` or a ``factor`` not > 1.
    """
    from fdi.errors import ConfigError

    if mode not in THRESHOLD_CHECKS:
        raise ConfigError(
            f"unknown value {mode!r}; valid: {', '.join(THRESHOLD_CHECKS)}", key="threshold_check"
        )
    if mode == "off":
        return ()
    found = threshold_outliers(calibration, factor)
    if found and mode == "refuse":
        raise ThresholdOutlierError(_message(found, factor, source), outliers=found)
    if found:
        text = _message(found, factor, source)
        warnings.warn(
            f'{text} (diagnosis.threshold_check = "refuse" refuses it)',
            RuntimeWarning,
            stacklevel=2,
        )
    return found


def _message(found: tuple[ThresholdOutlier, ...], factor: float, source: str) -> str:
    """The flagged channels and what would be valid, in one line."""
    where = f"{source}: " if source else ""
    lines = "; ".join(o.describe() for o in found)
    return (
        f"{where}{lines} (at most {factor:g}x is accepted): its fault-free statistic was "
        "unlike the other joints' (a calibration motion that moves the joint where the "
        "task does not, one excursion dominating the tail fit, or a noise scale near "
        "zero); calibrate on motions that cover the task's joint ranges"
    )


def at_white_floor(
    calibration: CalibrationSet | Mapping[str, Calibration],
) -> dict[str, tuple[str, ...]]:
    """Per detector, the channels whose threshold is its white-noise floor.

    A channel's threshold is at the floor when it equals ``safety_factor`` times
    :func:`fdi.detect.white.white_floor` at the calibration's per-channel rate
    (its target over its input's channels), to a relative 1e-9: its fitted level lay
    below.

    Args:
        calibration: A calibration set, or detector name -> its calibration.

    Returns:
        Detector name -> the floored channels' names, for the detectors with any.
    """
    from fdi.detect.white import white_floor

    detectors = calibration.detectors if isinstance(calibration, CalibrationSet) else calibration
    out: dict[str, tuple[str, ...]] = {}
    for name, cal in detectors.items():
        levels = _thresholds(cal)
        if not levels:
            continue
        per_channel = cal.target.false_alarms_per_hour / cal.noise.nv
        floor = white_floor(cal.detector, cal.data.dt, per_channel, cal.target.arl_method)
        if floor is None:
            continue
        h = cal.target.safety_factor * floor
        hit = tuple(c for c, v in levels.items() if math.isclose(v, h, rel_tol=1e-9))
        if hit:
            out[name] = hit
    return out
