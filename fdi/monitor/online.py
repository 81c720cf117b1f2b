"""The diagnosis of a live arm, one sample at a time: :class:`Monitor`.

A monitor is the loop's diagnosis step (:class:`fdi.monitor.BatchDiagnosis`, one
row, streaming: it keeps the last step and the isolator's window only) fed from
outside. Each sample ``(t, q, v, tau)`` lands on the grid ``k = round((t - t_0) /
dt)`` of the period the diagnosis was fitted at, ``t_0`` the first sample's time::

    monitor = Monitor.from_scenario("arm2dof-nominal")     # as fdi.simulate fits it
    for t, q, v, tau in samples:                           # s, rad, rad/s, N·m
        for event in monitor.step(t, q, v, tau):           # detections, isolations
            print(event.to_event(monitor.joint_names))

``tau`` is the torque the diagnosis model should see: the commanded one (as the
loop's ``tau_cmd``) or a measured one, as the diagnosis was fitted on.

Missed samples (``k`` more than one step after the last): each missed grid
point is stepped as a lost sample, as the loop steps one (the observers hold
their last measurement and the Kalman filter predicts without a correction,
the consistency residual is NaN and raises no alarm) with the last torque
held, and counted in :attr:`Monitor.missed`; it is a transport loss, not a
sensor fault, so the validity check does not fire on it, and the isolator reads
``q`` and ``v`` interpolated linearly between the samples either side (as the
diagnosis of a recording reads a lost point, :mod:`fdi.monitor.watch`). A gap
longer than ``max_gap`` seconds restarts the monitor instead: fresh observers
and detectors from that sample on (a new ``t_0`` and warm-up), counted in
:attr:`Monitor.restarts`.

Late samples (``k`` not after the last step: a time that does not increase, or
one within half a period of the last) are dropped and counted in
:attr:`Monitor.late`. A delivered sample with a non-finite value is a lost
measurement, reported by the validity check as in the loop.
"""

from __future__ import annotations

import importlib
import math
import os
from collections.abc import Sequence
from typing import TYPE_CHECKING

import numpy as np

from fdi.detect.events import DetectionEvent
from fdi.errors import ConfigError
from fdi.monitor.fitted import FittedDiagnosis, fit_scenario
from fdi.monitor.pipeline import BatchDiagnosis, IsolationEvent
from fdi.monitor.rebase import RebaseEvent
from fdi.monitor.warm import rehearse
from fdi.robot import Robot

if TYPE_CHECKING:
    from fdi.ros2.diagnose import DiagnoseSettings
    from fdi.ros2.recording import Recording
    from fdi.scenario import Scenario
    from fdi.sim.fitted import Fitted

__all__ = ["MAX_GAP", "Monitor", "MonitorEvent"]

#: Longest gap between two samples stepped over as missed samples, s; a longer one restarts.
MAX_GAP = 1.0

MonitorEvent = DetectionEvent | IsolationEvent | RebaseEvent


class Monitor:
    """The diagnosis of one arm, stepped one sample at a time (see the module docstring).

    Args:
        fit: The fitted diagnosis (:func:`fdi.monitor.fitted.fit_scenario`,
            :func:`fdi.ros2.diagnose.fit_nominal`); its grid period ``dt`` is the monitor's.
        max_gap: Longest gap stepped over as missed samples, s; a longer one restarts.

    Attributes:
        missed: Grid points stepped over as missed samples.
        late: Samples dropped as late.
        restarts: Restarts after a gap longer than ``max_gap``.
        events: Every event so far, in the order :meth:`step` returned them.
        joint_names: The robot's joint names, in joint-space order (what an
            event's ``to_event`` names its joint by).
    """

    def __init__(self, fit: FittedDiagnosis, *, max_gap: float = MAX_GAP) -> None:
        dt = fit.dt
        if not (math.isfinite(dt) and dt > 0):
            raise ConfigError(f"must be a period > 0 s, got {dt}", key="dt")
        if not (math.isfinite(max_gap) and max_gap >= dt):
            raise ConfigError(f"must be a time >= dt = {dt:g} s, got {max_gap}", key="max_gap")
        # the isolator's filter imports scipy.signal on its first use (about 2 s here):
        # paid now, not at the monitor's first isolation
        importlib.import_module("scipy.signal")
        self.fit = fit
        self._model, self._friction = fit.diagnosis_model, fit.friction
        self.dt, self.nv, self.max_gap = float(dt), fit.robot.nv, float(max_gap)
        self.joint_names: tuple[str, ...] = fit.robot.joint_names
        self.missed = self.late = self.restarts = 0
        self.events: list[MonitorEvent] = []
        self._start()
        self.warm()

    def _start(self) -> None:
        fit = self.fit
        self._diag = BatchDiagnosis(
            fit.spec,
            self._model,
            fit.noise,
            dt=self.dt,
            n_steps=None,
            batch=1,
            calibration=fit.calibration,
            velocity_weight=fit.velocity_weight,
            friction=self._friction,
        )
        self._t0 = math.nan
        self._k = -1
        self._tau = np.zeros((1, self.nv))
        self._q = np.zeros((1, self.nv))  # the last sample, to bridge missed ones
        self._v = np.zeros((1, self.nv))
        self._nan = np.full((1, self.nv), np.nan)
        self._seen = [0, 0, 0]  # detection, isolation and rebase events returned
        self._checks = 0  # the diagnosis's onset checks when its detections were last counted
        self._diag.warm()  # its kernels' tables: built now, not by the first step

    def warm(self) -> None:
        """Make the first calls of every part of a step now, so that no :meth:`step` pays them.

        The constructor calls it. A scratch diagnosis of the same fit steps a synthetic
        detection, isolation and re-base (:func:`fdi.monitor.warm.rehearse`): each
        kernel's dispatch, each Pinocchio algorithm and Python path a step, an isolation's
        stages or a re-base run is then set up. The monitor's own diagnosis is untouched
        (its kernels' tables were built with it).
        """
        rehearse(self.fit, self._model)

    @property
    def diagnosis(self) -> BatchDiagnosis:
        """The diagnosis step it runs (its outputs hold the last step, read only)."""
        return self._diag

    @property
    def k(self) -> int:
        """Grid step of the last sample since the (re)start (-1 before the first)."""
        return self._k

    def step(self, t: float, q: np.ndarray, v: np.ndarray, tau: np.ndarray) -> list[MonitorEvent]:
        """Diagnose one sample; return the events it raised, in time order.

        Args:
            t: Sample time, s (any origin; the grid starts at the first sample).
            q: Measured positions ``(nv,)``, rad.
            v: Measured velocities ``(nv,)``, rad/s.
            tau: Torque ``(nv,)``, N·m (commanded, or measured as fitted).

        Returns:
            The detections (:class:`~fdi.detect.DetectionEvent`), isolations
            (:class:`~fdi.monitor.IsolationEvent`) and re-basings this sample raised;
            ``.to_event(monitor.joint_names)`` of each is the run log's event.
            Empty for a late sample.

        Raises:
            ConfigError: If ``t`` is not finite, or a sample is not ``(nv,)``.
        """
        t = float(t)
        if not math.isfinite(t):
            raise ConfigError(f"must be a finite time, s, got {t}", key="t")
        whole = self._sample(q, v, tau)  # (3, nv), a copy: its rows are kept
        y_q, y_v, u = whole[0:1], whole[1:2], whole[2:3]
        if self._k < 0:
            self._t0 = t
        k = int(round((t - self._t0) / self.dt))
        if k <= self._k:
            self.late += 1
            return []
        if self._k >= 0 and (k - self._k) * self.dt > self.max_gap:
            self.restarts += 1
            self._start()
            self._t0, k = t, 0
        diag = self._diag
        for j in range(self._k + 1, k):  # missed grid points: lost samples, the torque held
            diag.measure(j, self._nan, self._nan)
            diag.command(j, self._tau)
            self.missed += 1
        # a finite sum: every value finite (a NaN or an infinity makes the sum one)
        finite = math.isfinite(float(np.add.reduce(whole, axis=None)))
        diag.check_validity(k, None if finite else np.isfinite(y_q) & np.isfinite(y_v))
        diag.measure(k, y_q, y_v)
        if k > self._k + 1 and self._k >= 0:
            diag.bridge_missed(self._k, self._q, self._v, k, y_q, y_v)
        self._q, self._v = y_q, y_v
        if finite or np.isfinite(u).all():
            self._tau = u
        diag.command(k, self._tau)
        self._k = k
        return self._new()

    def finish(self) -> list[MonitorEvent]:
        """Isolate what is still pending with the samples there are; return those events."""
        self._diag.finish(self._k + 1)
        return self._new()

    def _new(self) -> list[MonitorEvent]:
        diag, seen = self._diag, self._seen
        out: list[MonitorEvent] = []
        if self._any_detection():
            events: Sequence[MonitorEvent] = diag.detections(0)
            out += events[seen[0] :]
            seen[0] = len(events)
        for i, events in ((1, diag.isolations[0]), (2, diag.rebases[0])):
            if len(events) > seen[i]:
                out += events[seen[i] :]
                seen[i] = len(events)
        if out:
            out.sort(key=lambda e: e.time)
            self.events += out
        return out

    def _any_detection(self) -> bool:
        diag = self._diag
        if diag.onset_checks == self._checks:  # no onset checked: no detection added
            return False
        self._checks = diag.onset_checks
        return diag.detection_count(0) > self._seen[0]

    def _sample(self, q: np.ndarray, v: np.ndarray, tau: np.ndarray) -> np.ndarray:
        """``q``, ``v`` and ``tau`` copied into the rows of one ``(3, nv)`` array.

        Raises:
            ConfigError: If one of them is not ``(nv,)``.
        """
        try:
            whole = np.array((q, v, tau), dtype=np.float64)
        except (TypeError, ValueError):  # ragged: the one that is not (nv,) is named below
            whole = None
        if whole is None or whole.shape != (3, self.nv):
            rows = (self._row(q, "q"), self._row(v, "v"), self._row(tau, "tau"))
            whole = np.concatenate(rows)
        return whole

    def _row(self, x: np.ndarray, name: str) -> np.ndarray:
        a = np.asarray(x, dtype=np.float64)
        if a.shape != (self.nv,):
            raise ConfigError(
                f"must be one sample of the {self.nv} joints, shape ({self.nv},), "
                f"got shape {a.shape}",
                key=name,
            )
        return a.reshape(1, self.nv)

    # -- built from a fitted diagnosis -----------------------------------------------------
    @classmethod
    def from_scenario(
        cls,
        scenario: Scenario | str,
        *,
        cache: bool = True,
        fitted: Fitted | None = None,
        max_gap: float = MAX_GAP,
    ) -> Monitor:
        """The diagnosis of ``scenario`` fitted as :func:`fdi.simulate` fits it.

        See :func:`fdi.monitor.fitted.fit_scenario`: fed a run's measured samples and
        commands, the monitor repeats the run's diagnosis. ``fitted``: run on this fit
        (``fdi fit``'s file, :func:`fdi.load_fitted`) instead of fitting.
        """
        return cls(fit_scenario(scenario, cache=cache, fitted=fitted), max_gap=max_gap)

    @classmethod
    def from_recording(
        cls,
        nominal: Recording | str | os.PathLike[str],
        robot: Robot | str | os.PathLike[str],
        *,
        settings: DiagnoseSettings | None = None,
        max_gap: float = MAX_GAP,
    ) -> Monitor:
        """The diagnosis fitted on a fault-free recording, as ``fdi diagnose`` fits it.

        See :func:`fdi.ros2.diagnose.fit_nominal`; the monitor then diagnoses later
        samples of the same arm at the recording's grid period.
        """
        from fdi.ros2.diagnose import fit_nominal

        return cls(fit_nominal(nominal, robot, settings=settings), max_gap=max_gap)
