"""The batched online detector interface and its offline twin (events: :mod:`fdi.detect.events`).

A detector watches ``nv`` channels (one per joint, usually) of a statistic in
each of ``B`` runs at once::

    det.reset(batch=B, nv=nv)
    for k in range(n):
        alarms = det.update(r[k], t[k])     # r[k]: (B, nv) -> alarms: (B, nv) bool

Each channel is first normalised, ``z = (r - offset) / scale``
(:class:`~fdi.detect.noise.NoiseModel`; the identity when none is given), then
the detector updates its decision statistic ``s`` and raises an alarm where
``s > h``. :meth:`BatchDetector.run` does the same over a whole series ``(n, nv)`` or
``(n, B, nv)`` and returns exactly the alarms of the online loop.
"""

from __future__ import annotations

import abc
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any, ClassVar

import numpy as np
from numpy.typing import ArrayLike, NDArray

from fdi import _interrupt
from fdi.detect._levels import levels
from fdi.detect.events import DetectionEvent, alarm_events
from fdi.detect.noise import NoiseModel, as_series

__all__ = ["BatchDetector", "DetectionEvent", "DetectorTrace", "LevelDetector", "Onsets"]


@dataclass(frozen=True)
class DetectorTrace:
    """A detector's output over a whole series (see :meth:`BatchDetector.run`).

    Attributes:
        detector: Name of the detector.
        t: Sample times, s, ``(n,)``.
        alarms: Alarm flags, shaped like the input series (``(n, nv)`` or ``(n, B, nv)``).
        statistic: Decision statistic, same shape (NaN where undefined).
        threshold: Threshold per channel, ``(nv,)``, same unit as ``statistic``.
    """

    detector: str
    t: NDArray[np.float64]
    alarms: NDArray[np.bool_]
    statistic: NDArray[np.float64]
    threshold: NDArray[np.float64]

    def events_by_run(
        self, *, min_separation: float = 0.0, joints: tuple[int, ...] | None = None
    ) -> list[list[DetectionEvent]]:
        """Onset events of each run (one list for an unbatched trace).

        Args:
            min_separation: Alarms closer than this after the previous alarm on
                the same channel belong to the same episode, s (see
                :func:`fdi.detect.events.alarm_onsets`).
            joints: Joint index reported for each channel (default ``1..nv``).
        """
        alarms = self.alarms if self.alarms.ndim == 3 else self.alarms[:, None, :]
        stat = self.statistic if self.statistic.ndim == 3 else self.statistic[:, None, :]
        return [
            alarm_events(
                alarms[:, b],
                self.t,
                stat[:, b],
                self.threshold,
                self.detector,
                min_separation=min_separation,
                joints=joints,
            )
            for b in range(alarms.shape[1])
        ]

    def events(
        self, *, min_separation: float = 0.0, joints: tuple[int, ...] | None = None
    ) -> list[DetectionEvent]:
        """Onset events of an unbatched trace, in time order.

        Raises:
            ValueError: If the trace holds a batch of runs (use :meth:`events_by_run`).
        """
        if self.alarms.ndim != 2:
            raise ValueError(
                f"trace holds a batch of {self.alarms.shape[1]} runs; use events_by_run()"
            )
        return self.events_by_run(min_separation=min_separation, joints=joints)[0]


@dataclass(frozen=True)
class Onsets:
    """Alarm onsets of a pass over runs, ordered by run, then sample, then channel.

    Attributes:
        run: Index of the run of each onset ``(E,)``.
        sample: Its sample, from the first watched one ``(E,)``.
        channel: Its channel ``(E,)``.
        statistic: The decision statistic there ``(E,)``.
    """

    run: NDArray[np.int64]
    sample: NDArray[np.int64]
    channel: NDArray[np.int64]
    statistic: NDArray[np.float64]

    @classmethod
    def none(cls) -> Onsets:
        """No onsets."""
        empty = np.zeros(0, dtype=np.int64)
        return cls(empty, empty, empty, np.zeros(0))


class BatchDetector(abc.ABC):
    """A batched, stateful change detector on ``nv`` channels.

    Subclasses implement :meth:`_reset_state` and :meth:`_step` on the
    normalised input ``z`` and may override :meth:`_run` with a vectorised
    offline pass that gives the same result as the loop.

    Attributes:
        name: Name reported in events.
        dt: Sampling period, s.
        noise: Input normalisation, or ``None`` for the identity.
        batch: Batch size of the last :meth:`reset` (0 before).
        nv: Channels of the last :meth:`reset` (0 before).
        time: Time of the last :meth:`update`, s.
    """

    #: Its kind: its name in the detector registry (:data:`fdi.DETECTORS`).
    kind: ClassVar[str]

    def __init__(
        self, *, noise: NoiseModel | None = None, dt: float = 1e-3, name: str | None = None
    ) -> None:
        if not (isinstance(dt, int | float) and dt > 0):
            raise ValueError(f"dt must be > 0 s, got {dt!r}")
        self.name = name if name is not None else self.kind
        self.dt = float(dt)
        self.noise = noise
        self.batch = 0
        self.nv = 0
        self.time = float("nan")
        self._offset = np.zeros(0)
        self._inv_scale = np.ones(0)
        self._z = np.zeros((0, 0))
        self._stat = np.zeros((0, 0))
        self._offset_full = np.zeros((0, 0))
        self._inv_scale_full = np.zeros((0, 0))
        self._compiled = False  # update() runs _step_compiled (use_compiled)

    # -- the online interface -------------------------------------------------

    def reset(self, batch: int, nv: int) -> None:
        """Allocate and clear the state for ``batch`` runs of ``nv`` channels.

        Raises:
            ValueError: If ``batch`` or ``nv`` is not a positive integer, or the
                noise model has another number of channels.
        """
        for label, value in (("batch", batch), ("nv", nv)):
            if isinstance(value, bool) or not isinstance(value, int | np.integer) or value < 1:
                raise ValueError(f"{label} must be a positive integer, got {value!r}")
        if self.noise is not None and self.noise.nv != nv:
            raise ValueError(
                f"detector {self.name!r} is normalised for {self.noise.nv} channels, "
                f"reset asked for nv = {nv}"
            )
        self.batch, self.nv = int(batch), int(nv)
        if self.noise is None:
            self._offset = np.zeros(self.nv)
            self._inv_scale = np.ones(self.nv)
        else:
            offset, scale = self.noise.arrays()
            self._offset = offset
            self._inv_scale = 1.0 / scale
        self._z = np.zeros((self.batch, self.nv))
        self._stat = np.zeros((self.batch, self.nv))
        # full (B, nv) operands of the per-step normalisation: numpy is slower when one broadcasts
        self._offset_full = np.tile(self._offset, (self.batch, 1))
        self._inv_scale_full = np.tile(self._inv_scale, (self.batch, 1))
        self.time = float("nan")
        self._reset_state()

    def update(self, stat: ArrayLike, t: float) -> NDArray[np.bool_]:
        """Take one sample per run and channel; return the alarms.

        Args:
            stat: The monitored statistic ``(B, nv)`` (a residual, in its unit, or a
                NIS); NaN marks a missing sample, which raises no alarm.
            t: Time of the sample, s.

        Returns:
            A new boolean array ``(B, nv)``: ``True`` where the channel is in alarm.
        """
        x = np.asarray(stat, dtype=np.float64)
        if x.shape != self._z.shape:
            raise ValueError(
                f"detector {self.name!r} was reset for shape {self._z.shape}, got {x.shape}"
            )
        return self.update_buffer(np.ascontiguousarray(x), float(t))

    def update_buffer(self, x: NDArray[np.float64], t: float) -> NDArray[np.bool_]:
        """:meth:`update` of a C-contiguous float64 array of the reset shape, unchecked.

        For a caller that owns such a buffer and steps it at every sample (the
        diagnosis step); anything else goes through :meth:`update`.
        """
        self.time = t
        if self._compiled:
            return self._step_compiled(x)
        # z = (r - offset) / scale
        np.subtract(x, self._offset_full, out=self._z)
        np.multiply(self._z, self._inv_scale_full, out=self._z)
        return self._step(self._z)

    @property
    def compiled(self) -> bool:
        """Whether :meth:`update` runs the compiled kernel (:mod:`fdi.detect._kernels`)."""
        return self._compiled

    def use_compiled(self, on: bool = True) -> bool:
        """Update with the compiled kernel (``on``) or the numpy reference; the state is kept.

        The kernel module (and numba) is imported on the first call with ``on``. A
        detector without a kernel (:attr:`has_kernel` false) stays on its numpy step.

        Returns:
            Whether the detector now runs compiled.
        """
        if on and self.has_kernel and BatchDetector._kernels is None:
            # compiled at import (Ctrl-C waits for its end); on the class: picklable instances
            BatchDetector._kernels = _interrupt.import_module("fdi.detect._kernels")
        self._compiled = bool(on) and self.has_kernel
        return self._compiled

    def restart(self, rows: ArrayLike) -> None:
        """Return rows ``rows`` to the state of a fresh :meth:`reset`; the other rows keep theirs.

        The state is whatever :meth:`_reset_state` allocates: arrays ``(B, ...)``
        (batch first) or ``(W, B, nv)`` (a ring of ``W`` samples, batch second), of
        which the rows are taken from a fresh allocation; scalars (a ring's position)
        are kept.
        """
        idx = np.asarray(rows, dtype=np.intp).reshape(-1)
        if idx.size == 0:
            return
        kept = {k: v for k, v in vars(self).items() if isinstance(v, np.ndarray)}
        scalars = {k: v for k, v in vars(self).items() if not isinstance(v, np.ndarray)}
        self._reset_state()
        for name, fresh in list(vars(self).items()):
            old = kept.get(name)
            if not isinstance(fresh, np.ndarray) or old is None or old.shape != fresh.shape:
                continue
            if fresh.ndim == 3 and fresh.shape[1] == self.batch:
                old[:, idx] = fresh[:, idx]
            elif fresh.ndim >= 1 and fresh.shape[0] == self.batch:
                old[idx] = fresh[idx]
            setattr(self, name, old)
        for name, value in scalars.items():
            setattr(self, name, value)
        self._stat[idx] = 0.0

    @property
    def statistic(self) -> NDArray[np.float64]:
        """Decision statistic at the last update, ``(B, nv)`` (overwritten by the next one)."""
        return self._stat

    @property
    @abc.abstractmethod
    def threshold(self) -> NDArray[np.float64]:
        """Threshold per channel ``(nv,)`` in the unit of :attr:`statistic`."""

    # -- offline ----------------------------------------------------------------

    def run(self, series: ArrayLike, t: ArrayLike | None = None) -> DetectorTrace:
        """Run the detector over a whole series from a fresh state.

        The result equals exactly that of a :meth:`reset` followed by one
        :meth:`update` per sample. The detector is left in the state after the
        last sample.

        Args:
            series: The statistic ``(n, nv)`` or ``(n, B, nv)``.
            t: Sample times, s, ``(n,)``; default ``k · dt``.
        """
        x = as_series(series)
        n, batch, nv = x.shape
        times = np.asarray(np.arange(n) * self.dt if t is None else t, dtype=np.float64)
        if times.shape != (n,):
            raise ValueError(f"t must have shape ({n},), got {times.shape}")
        self.reset(batch, nv)
        alarms, stat = self._run(x, times)
        if np.ndim(series) == 2:
            alarms, stat = alarms[:, 0, :], stat[:, 0, :]
        return DetectorTrace(self.name, times, alarms, stat, self.threshold.copy())

    def _run(
        self, x: NDArray[np.float64], t: NDArray[np.float64]
    ) -> tuple[NDArray[np.bool_], NDArray[np.float64]]:
        """Offline pass over ``x (n, B, nv)`` after :meth:`reset` (default: the online loop)."""
        alarms = np.zeros(x.shape, dtype=bool)
        stat = np.empty(x.shape)
        for k in range(x.shape[0]):
            alarms[k] = self.update(x[k], t[k])
            stat[k] = self._stat
        return alarms, stat

    # -- for subclasses -----------------------------------------------------------

    #: Whether the class implements :meth:`_step_compiled`.
    has_kernel: ClassVar[bool] = False
    #: :mod:`fdi.detect._kernels`, once a detector has switched to it.
    _kernels: ClassVar[Any] = None

    def _step_compiled(self, x: NDArray[np.float64]) -> NDArray[np.bool_]:
        """:meth:`_step` on the raw sample ``x (B, nv)`` with the class's compiled kernel."""
        raise NotImplementedError(f"{type(self).__name__} has no compiled kernel")

    #: Whether the class implements :meth:`onsets_compiled`.
    has_onset_kernel: ClassVar[bool] = False

    def onsets_compiled(
        self,
        runs: Sequence[NDArray[np.float64]],
        t: NDArray[np.float64],
        *,
        start: int = 0,
        min_separation: float = 0.0,
    ) -> Onsets:
        """The alarm onsets of :meth:`run` over each run, in one compiled pass.

        What :func:`fdi.analysis.replay.replay` runs where a class has it
        (:attr:`has_onset_kernel`): the onsets of each run's alarms as
        :func:`fdi.detect.events.alarm_onsets` finds them, without the trace.

        Args:
            runs: Each run's raw samples ``(n_b, nv)``; a run is watched from row
                ``start`` to its end.
            t: Time of each watched row ``start + k``, s, ``(max n_b - start,)``.
            start: First row watched (the observers' warm-up), samples.
            min_separation: Shortest gap between two episodes on a channel, s.
        """
        raise NotImplementedError(f"{type(self).__name__} has no compiled onset pass")

    @abc.abstractmethod
    def _reset_state(self) -> None:
        """Allocate the state for ``self.batch`` runs of ``self.nv`` channels."""

    @abc.abstractmethod
    def _step(self, z: NDArray[np.float64]) -> NDArray[np.bool_]:
        """Update on the normalised sample ``z (B, nv)``, fill ``self._stat``, return alarms."""


class LevelDetector(BatchDetector):
    """The batched detector of a shipped kind: its parameters, a threshold per channel.

    Args:
        config: The detector whose parameters it runs (default: ``config_type()``).
        noise: Input normalisation (identity when ``None``).
        dt: Sampling period, s.
        name: Name reported in events (default: its kind).
    """

    #: The class of its parameters, set by the :class:`~fdi.detect.native.NativeDetector`
    #: subclass naming it as its ``engine``.
    config_type: ClassVar[type | None] = None

    def __init__(
        self,
        config: Any = None,
        *,
        noise: NoiseModel | None = None,
        dt: float = 1e-3,
        name: str | None = None,
    ) -> None:
        super().__init__(noise=noise, dt=dt, name=name)
        if config is None:
            if self.config_type is None:
                raise TypeError(f"{type(self).__name__} needs its config: no class names it")
            config = self.config_type()
        self.config = config
        self._h = np.zeros(0)

    @property
    def threshold(self) -> NDArray[np.float64]:
        """``h`` per channel, ``(nv,)``."""
        return self._h.copy()

    def _reset_levels(self) -> None:
        """``h`` per channel, and as a full ``(B, nv)`` operand (no broadcast per step)."""
        self._h = levels(self.config.threshold, self.nv, self.name)
        self._h_full = np.tile(self._h, (self.batch, 1))
