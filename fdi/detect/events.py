"""Detection events: alarm arrays to onsets, per joint, with a minimum separation.

A :class:`DetectionEvent` is the onset of an alarm on one joint.

An alarm sample at time ``t_k`` is an *onset* when the channel was not in
alarm at the previous sample and its previous alarm sample (if any) lies at
least ``min_separation`` seconds earlier:

    onset_k = a_k ∧ ¬a_{k-1} ∧ (t_k - t_last ≥ min_separation)

so alarms closer than ``min_separation`` merge into one episode, reported once
at its first sample as a :class:`DetectionEvent`. :func:`alarm_onsets` does this
over a whole series and :class:`OnsetTracker` step by step, with identical results.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from fdi.records import Event, joint_name

__all__ = ["DetectionEvent", "OnsetTracker", "alarm_events", "alarm_onsets"]


@dataclass(frozen=True)
class DetectionEvent:
    """The onset of an alarm on one joint.

    Attributes:
        time: Seconds from the start of the run.
        joint: Joint index from 1 (0 for a statistic that covers every joint).
        statistic: The detector's decision statistic at the onset.
        threshold: The threshold it exceeded (same unit as ``statistic``).
        detector: Name of the detector.
        channel: Label of the statistic column that alarmed
            (:func:`fdi.records.channel_label`), ``""`` when unnamed.
    """

    time: float
    joint: int
    statistic: float
    threshold: float
    detector: str
    channel: str = ""

    def to_event(self, joint_names: Sequence[str]) -> Event:
        """The detection as a run :class:`~fdi.records.Event` of kind ``"detection"``.

        Args:
            joint_names: The robot's joint names, in joint-space order.
        """
        joint = joint_name(joint_names, self.joint)
        where = f"joint {joint}" if joint is not None else "all joints"
        return Event(
            time=self.time,
            kind="detection",
            joint=joint,
            value=self.statistic,
            message=(
                f"{self.detector}: statistic {self.statistic:.4g} > threshold "
                f"{self.threshold:.4g} on {where}"
            ),
            detector=self.detector,
            channel=self.channel or None,
        )


def _check_separation(min_separation: float) -> float:
    if not min_separation >= 0:
        raise ValueError(f"min_separation must be >= 0 s, got {min_separation}")
    return float(min_separation)


def alarm_onsets(alarms: ArrayLike, t: ArrayLike, *, min_separation: float = 0.0) -> NDArray:
    """Onset flags of an alarm series.

    Args:
        alarms: Boolean alarms ``(n, ...)`` (time first, any channel shape).
        t: Sample times ``(n,)``, s, increasing.
        min_separation: Shortest gap between episodes, s, >= 0.

    Returns:
        Boolean array shaped like ``alarms``: ``True`` at each episode's first sample.
    """
    sep = _check_separation(min_separation)
    a = np.asarray(alarms, dtype=bool)
    times = np.asarray(t, dtype=np.float64)
    if a.ndim < 1 or times.shape != a.shape[:1]:
        raise ValueError(f"t must have shape ({a.shape[0] if a.ndim else 0},), got {times.shape}")
    prev = np.zeros_like(a)
    prev[1:] = a[:-1]
    # t_last: time of the latest alarm sample strictly before k (-inf when none).
    shape = (-1,) + (1,) * (a.ndim - 1)
    stamp = np.where(a, times.reshape(shape), -np.inf)
    last = np.full(a.shape, -np.inf)
    last[1:] = np.maximum.accumulate(stamp, axis=0)[:-1]
    return a & ~prev & ((times.reshape(shape) - last) >= sep)


def alarm_events(
    alarms: ArrayLike,
    t: ArrayLike,
    statistic: ArrayLike,
    threshold: ArrayLike,
    detector: str,
    *,
    min_separation: float = 0.0,
    joints: tuple[int, ...] | None = None,
    channels: tuple[str, ...] | None = None,
) -> list[DetectionEvent]:
    """Detection events of one run, in time order (ties by channel).

    Args:
        alarms: Boolean alarms ``(n, nv)``.
        t: Sample times ``(n,)``, s.
        statistic: Decision statistic ``(n, nv)`` (reported at each onset).
        threshold: Threshold per channel ``(nv,)`` or one value.
        detector: Detector name for the events.
        min_separation: Shortest gap between episodes, s.
        joints: Joint index reported for each channel; default ``1..nv``.
        channels: Label reported for each channel; default none (``""``).
    """
    a = np.asarray(alarms, dtype=bool)
    if a.ndim != 2:
        raise ValueError(f"alarms must be shaped (n, nv), got {a.shape}")
    stat = np.asarray(statistic, dtype=np.float64)
    if stat.shape != a.shape:
        raise ValueError(f"statistic must have shape {a.shape}, got {stat.shape}")
    nv = a.shape[1]
    thr = np.broadcast_to(np.asarray(threshold, dtype=np.float64), (nv,))
    names = _per_channel(joints, tuple(range(1, nv + 1)), "joints")
    labels = _per_channel(channels, ("",) * nv, "channels")
    times = np.asarray(t, dtype=np.float64)
    ks, js = np.nonzero(alarm_onsets(a, times, min_separation=min_separation))
    return [
        DetectionEvent(
            time=float(times[k]),
            joint=names[j],
            statistic=float(stat[k, j]),
            threshold=float(thr[j]),
            detector=detector,
            channel=labels[j],
        )
        for k, j in zip(ks.tolist(), js.tolist(), strict=True)
    ]


def _per_channel(values: tuple[Any, ...] | None, default: tuple[Any, ...], what: str) -> tuple:
    """``values`` (one per channel, checked) or ``default``."""
    if values is None:
        return default
    if len(values) != len(default):
        raise ValueError(f"{what} must name {len(default)} channels, got {len(values)}: {values}")
    return tuple(type(d)(v) for d, v in zip(default, values, strict=True))


class OnsetTracker:
    """Online onset detection over a batch, collecting :class:`DetectionEvent` per run.

    Args:
        detector: Detector name for the events.
        min_separation: Shortest gap between episodes, s, >= 0.
        joints: Joint index reported for each channel; default ``1..nv``.
        channels: Label reported for each channel; default none (``""``).

    Attributes:
        events: After :meth:`reset`, one list of events per run, in time order.
    """

    def __init__(
        self,
        detector: str,
        *,
        min_separation: float = 0.0,
        joints: tuple[int, ...] | None = None,
        channels: tuple[str, ...] | None = None,
    ) -> None:
        self.detector = detector
        self.min_separation = _check_separation(min_separation)
        self.joints = joints
        self.channels = channels
        self.events: list[list[DetectionEvent]] = []

    def reset(self, batch: int, nv: int) -> None:
        """Clear the state and the collected events for ``batch`` runs of ``nv`` channels."""
        self._names = _per_channel(self.joints, tuple(range(1, nv + 1)), "joints")
        self._labels = _per_channel(self.channels, ("",) * nv, "channels")
        self._prev = np.zeros((batch, nv), dtype=bool)
        self._last = np.full((batch, nv), -np.inf)
        self.events = [[] for _ in range(batch)]

    def restart(self, rows: ArrayLike) -> None:
        """Forget the current alarm episode of ``rows``: their next alarm is an onset."""
        idx = np.asarray(rows, dtype=np.intp)
        self._prev[idx] = False
        self._last[idx] = -np.inf

    def update(
        self, alarms: ArrayLike, t: float, statistic: ArrayLike, threshold: ArrayLike
    ) -> NDArray[np.bool_]:
        """Record the onsets among this step's alarms ``(B, nv)``; return the onset flags."""
        a = np.asarray(alarms, dtype=bool)
        fresh = np.greater(a, self._prev)  # a & ~prev: alarming now and not at the last step
        if not fresh.any():  # an episode going on, or none: no onset (the common step)
            np.copyto(self._last, t, where=a)
            self._prev[...] = a
            return fresh
        onset = fresh & ((t - self._last) >= self.min_separation)
        np.copyto(self._last, t, where=a)
        self._prev[...] = a
        if onset.any():
            stat = np.asarray(statistic, dtype=np.float64)
            thr = np.broadcast_to(np.asarray(threshold, dtype=np.float64), (a.shape[1],))
            for b, j in zip(*np.nonzero(onset), strict=True):
                self.events[int(b)].append(
                    DetectionEvent(
                        time=float(t),
                        joint=self._names[int(j)],
                        statistic=float(stat[b, j]),
                        threshold=float(thr[j]),
                        detector=self.detector,
                        channel=self._labels[int(j)],
                    )
                )
        return onset
