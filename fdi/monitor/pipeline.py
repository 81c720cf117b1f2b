"""The diagnosis of one batch inside the closed loop: observers, detectors, isolation.

At every control step ``k`` (``t = k dt``) the loop hands over the measured
signals the controller used and the torque it commanded; then, per row::

    tau_o = clip(tau_cmd) - tau_f(v_h)                       torque the observers see
    r, d_hat, d_std, nis = observers(y_q, y_v, tau_o)         the diagnosis model (Pinocchio)
    c = (y_q[k] - y_q[k-1]) / dt - (w y_v[k] + (1 - w) y_v[k-1])    kinematic consistency, rad/s
    alarms_d = detector_d([r, c]) for the residual detectors ; chi2(nis)  (after the warm-up)
    alarm_validity = not finite(y_q, y_v)                    measurement validity check
    events  = onsets of the alarms (per detector and joint)

The diagnosis model is the robot's nominal URDF model, or an identified one
(``diagnosis.model``, :class:`fdi.identify.IdentifiedModel`): its inertias in
the observers and the isolator, and its friction ``tau_f(v) = viscous v +
coulomb tanh(v / v_s)`` taken off the command, evaluated at ``v_h``, the last
finite measured velocity (the sample the observers' own ``C(q, v) v`` uses;
the nominal model has no friction, ``tau_f = 0``). The isolator reads the
command as given.

The consistency residual ``c`` compares the measured position's increment with
the measured velocity, weighted as the plant integrates (``w = 1`` for the
semi-implicit Euler step ``q[k] = q[k-1] + v[k] dt``, exact; ``w = 1/2``, the
trapezoid, for a continuous or Runge-Kutta plant, exact up to ``O(dt^2)``): it
is noise on a healthy arm whatever the torques, and a position or velocity
sensor fault shows in it at once while
the momentum residual (which sees a sensor fault only through the controller's
reaction and ``M(q)``, ``g(q)``) may stay quiet. The residual detectors watch
``2 nv`` channels, the momentum residual and then ``c`` of each joint.

The first event of the primary detector (or of the validity check) opens an
isolation: ``isolation_delay`` seconds later the isolator scores the window from
``0.2 s`` before the event to now (momentum residual, measured ``q``, ``v``,
commanded torque) and names the joint and the class. When nothing in that window
stands out (no class), a second attempt scores the window to ``2 isolation_delay``
after the event, its torque test on the mean shift (:mod:`fdi.isolate.retry`), as an
event of its own (``attempt = 2``). A later event, after
``min_separation``, opens another. A payload (a mass added at the tool) is
confirmed ``IsolatorConfig.persistence_time`` after the event: a tool force
pushing down that has ended by then is the collision it was
(:mod:`fdi.isolate.persistence`). The diagnosis keeps that window itself, a
ring buffer of the last ``ISOLATION_HISTORY`` seconds and the longest wait, and
reads nothing back from the loop.

The isolation of a window runs in :data:`~fdi.isolate.isolator.STAGES` stages,
one per step (:meth:`fdi.isolate.Isolator.stages`), and is taken at the last:
``STAGES - 1`` steps after it fell due, its event keeping the time of its
window's end. The re-basing's estimate likewise
(:meth:`fdi.monitor.rebase.Rebaser.decide_stages`, at most
:data:`~fdi.monitor.rebase.DECIDE_STAGES`), the re-base happening at its last
stage. The tool Jacobians those windows read are computed one per step as their
samples arrive (:class:`fdi.monitor.jacobians.JacobianCache`). So no step
carries a whole isolation or estimate. The loop and the monitor run this
schedule; :meth:`BatchDiagnosis.feed` (given series, no re-basing, nothing that
reads an isolation before it is taken) runs an isolation's stages at once, with
the same result.

Three options make the residual evaluation hold off the conditions it was fitted
in, each in its own module and off by default (then the steps above are all):

- ``adaptation`` (:mod:`fdi.monitor.adaptation`): a slowly adapted correction of
  the model's friction and offset, ``theta_hat . phi(v_h)``, is taken off the torque
  the observers see besides ``tau_f(v_h)``, and updated on each step's residual; an
  event that opens an isolation restores the row's estimate from ``ISOLATION_HISTORY``
  seconds before it (kept every :data:`ROLLBACK_EVERY` s), so that what it learnt of
  the fault before its detection is not left in the model;
- ``rebase`` (:mod:`fdi.monitor.rebase`): ``rebase.delay`` after the detection of
  a fault isolated as an actuator, external (one joint), friction (a model change on
  one joint) or payload fault, it is estimated and its filtered torque taken off the
  residual, and the detectors of
  the row restart (a ``rebase`` event, :attr:`BatchDiagnosis.rebases`); on a row
  carrying a payload, its release is a payload change
  (:meth:`fdi.monitor.rebase.Rebaser.payload_change`, :meth:`~fdi.monitor.rebase.Rebaser.decide`);
- ``normalisation`` (:mod:`fdi.monitor.normalise`): the residual the detectors
  watch (and the one recorded) is divided by its spread along the motion, ``r /
  s(t)``; the isolator and the re-basing read it undivided.

In that order, per step: the residual is re-based, the adaptation learns from it,
then it is normalised.

This is the one diagnosis step of the project. The loop steps it
(:meth:`BatchDiagnosis.measure`, :meth:`BatchDiagnosis.command`), as does the
online monitor, one row and one live sample at a time with ``n_steps=None``
(:class:`fdi.Monitor`); the diagnosis of recordings and the replay of run logs,
whose observer series exist already, run its second half on them
(:meth:`BatchDiagnosis.feed`, :mod:`fdi.monitor.watch`).
"""

from __future__ import annotations

import math
from collections.abc import Callable, Generator, Mapping, Sequence
from dataclasses import dataclass
from types import ModuleType

import numpy as np

from fdi import _interrupt
from fdi.detect.base import BatchDetector, DetectionEvent
from fdi.detect.calibration_set import CalibrationSet
from fdi.detect.events import OnsetTracker
from fdi.errors import ConfigError
from fdi.faults.spec import FaultClass
from fdi.isolate.isolator import (
    STAGES,
    Isolation,
    Isolator,
    IsolatorConfig,
    ResidualWindow,
    run_out,
)
from fdi.isolate.persistence import confirmed_payload, ended_collision, persists, tail_length
from fdi.isolate.retry import FIRST, SECOND, second_steps
from fdi.isolate.signatures import use_compiled_filter
from fdi.monitor.adaptation import ExcursionHold, ModelAdaptation
from fdi.monitor.compiled import use_compiled
from fdi.monitor.fused import FusedDetectors, FusedObservers
from fdi.monitor.history import ISOLATION_HISTORY, History, bridge_lost
from fdi.monitor.jacobians import JacobianCache
from fdi.monitor.normalise import MotionScale
from fdi.monitor.rebase import RebaseDecision, RebaseEvent, Rebaser
from fdi.monitor.regular import RegularStep
from fdi.monitor.spec import VALIDITY, DiagnosisSpec
from fdi.monitor.wiring import (
    CONSISTENCY,
    DetectorSlot,
    detector_slots,
    diagnosis_outputs,
    stack,
    warmup_steps,
)
from fdi.observers.base import Observer, ObserverBank
from fdi.observers.registry import OBSERVERS, ObserverContext
from fdi.observers.sensor_model import SensorNoise
from fdi.records import (
    NO_JOINT,
    ChannelDecl,
    Event,
    channel_label,
    declare_channel,
    detector_channels,
    joint_name,
    statistic_channels,
)
from fdi.robot import Robot

__all__ = ["ISOLATION_HISTORY", "ROLLBACK_EVERY", "BatchDiagnosis", "IsolationEvent"]

#: Period of the adaptation's snapshots a detection rolls back to, s.
ROLLBACK_EVERY = 0.02

#: The widest batch whose windows' Jacobians are computed as their samples arrive (a
#: wider one computes them when a window is read).
_CACHED_ROWS = 8


@dataclass(frozen=True)
class IsolationEvent:
    """An isolation result at a time of one run.

    Attributes:
        time: When it was decided, s.
        detection_time: The detection that opened it, s.
        joint: Isolated joint from 1 (0: none).
        fault_class: Isolated class, or ``None``.
        confidence: Score of the class, in [0, 1].
        explanation: The features that decided, in words.
        margin: Lead of the class over its nearest rival (:mod:`fdi.isolate.confidence`).
        low_confidence: The margin is below the isolator's ``min_margin``.
        attempt: Which isolation of its detection's window it is: 1, or 2 for the
            second attempt on a longer window after a first that named no class
            (:mod:`fdi.isolate.retry`).
    """

    time: float
    detection_time: float
    joint: int
    fault_class: FaultClass | None
    confidence: float
    explanation: str
    margin: float = 0.0
    low_confidence: bool = False
    attempt: int = 1

    def to_event(self, joint_names: Sequence[str]) -> Event:
        """The run log's ``isolation`` event: class, joint, confidence and margin in words.

        A low-confidence isolation's message starts with ``low-confidence``; a second
        attempt's (:attr:`attempt`, also the event's typed ``attempt``) names it.

        Args:
            joint_names: The robot's joint names, in joint-space order.
        """
        cls = self.fault_class.value if self.fault_class is not None else NO_JOINT
        joint = joint_name(joint_names, self.joint)
        where = f"joint {joint}" if joint is not None else "no single joint"
        low = "low-confidence " if self.low_confidence else ""
        again = (
            f", attempt {self.attempt} on {self.time - self.detection_time:.3f} s"
            if self.attempt > 1
            else ""
        )
        return Event(
            self.time,
            "isolation",
            joint,
            self.confidence,
            f"{low}{cls} on {where} (confidence {self.confidence:.2f}, margin "
            f"{self.margin:.2f}; detection at "
            f"{self.detection_time:.3f} s{again}): {self.explanation}",
            channel=cls,
            attempt=self.attempt,
        )


class BatchDiagnosis:
    """Observers, detectors and isolation of a batch of rows sharing a robot and sensors.

    Args:
        spec: The diagnosis settings (shared by the batch).
        nominal: The model the observers and the isolator run on: the nominal one,
            or an identified one (:meth:`fdi.identify.IdentifiedModel.to_robot`).
        noise: The sensors' noise model.
        dt: Control period, s.
        n_steps: Steps of the run; ``None`` streams: every output holds the last step
            only (``(1, B, nv)``, ``(1, B)``), for an unbounded run (:class:`fdi.Monitor`).
        batch: Rows.
        calibration: Calibrated detectors; ``None`` runs the observers only (for calibration).
        velocity_weight: ``w`` of the consistency residual (see the module docstring).
        friction: The model's joint friction ``tau_f(v)`` ``(B, nv) -> (B, nv)``, N·m,
            taken off the torque the observers see; ``None`` (the nominal model): none.
        watch_from: First step the detectors watch (default the observers' warm-up,
            :func:`fdi.monitor.wiring.warmup_steps`).
        bridge: The isolator reads ``q`` and ``v`` interpolated linearly over lost
            (non-finite) samples of its window (a recording's dropped messages, a
            monitor's missed samples); ``False`` reads them as measured.
        fused: With ``spec.compiled``, step the observers, the command and the
            detectors in one kernel call each (:mod:`fdi.monitor.fused`); ``False``:
            one kernel call per part (the same results, bit for bit).

    Attributes:
        outputs: Every output by name (its observers' declared outputs, the
            consistency residual, and each detector's statistic and threshold on each
            output it watches, see :func:`fdi.records.detector_channels`): ``(n, B, nv)``
            per joint, ``(n, B)`` per step. A statistic is NaN before the warm-up
            ends and the detector watches.
        logged: The names of the outputs logged and copied to each run (all of them).
        channels: The log channels of the detectors' statistics and thresholds.
        residual, d_hat, d_std: ``(n, B, nv)`` observer series, N·m.
        consistency: ``(n, B, nv)`` kinematic consistency residual, rad/s.
        nis: ``(n, B)`` Kalman NIS.
        events: Per row, its detection events (every detector), in time order.
        isolations: Per row, its isolation results.
        rebases: Per row, its re-basing events (``rebase`` enabled), in time order.
        adaptation: The model adaptation (``adaptation`` enabled), else ``None``.
        jacobians: The tool Jacobians of the samples since a detection, computed one
            per step while an isolation or a re-base is due, that the isolator and the
            re-basing read (:class:`fdi.monitor.jacobians.JacobianCache`; on batches
            of up to 8 rows, a wider one computes them when read).
        diagnosed: ``(B, nv)`` bool: joints isolated with an actuator or external fault.
    """

    def __init__(
        self,
        spec: DiagnosisSpec,
        nominal: Robot,
        noise: SensorNoise,
        *,
        dt: float,
        n_steps: int | None,
        batch: int,
        calibration: CalibrationSet | None,
        velocity_weight: float = 0.5,
        friction: Callable[[np.ndarray], np.ndarray] | None = None,
        watch_from: int | None = None,
        bridge: bool = False,
        fused: bool = True,
    ) -> None:
        nv = nominal.nv
        self._keep = n_steps is not None  # every step recorded, else the last one only
        n_steps = n_steps if n_steps is not None else 1
        self._bridge = bool(bridge)
        self._w = float(velocity_weight)
        self.spec, self.dt, self.nv, self.batch = spec, dt, nv, batch
        # The observers of the table (fdi.observers.registry), one model evaluation per step;
        # each declared output is recorded at every step into its own series.
        ctx = ObserverContext(nominal, dt, noise, spec)
        observers = {name: OBSERVERS.get(name).build(ctx) for name in spec.observers}
        self._bank = ObserverBank(observers)
        self._bank.reset(batch)
        self.outputs: dict[str, np.ndarray] = {}
        self._record: list[tuple[np.ndarray, Observer, str]] = []
        for name, obs in observers.items():
            entry = OBSERVERS.get(name)
            for out in entry.outputs:
                shape = (n_steps, batch, nv) if out.dims == ("nv",) else (n_steps, batch)
                self.outputs[out.name] = np.empty(shape)
                self._record.append((self.outputs[out.name], obs, entry.attribute(out.name)))
        self.outputs[CONSISTENCY.name] = np.zeros((n_steps, batch, nv))
        self.residual = self.outputs["residual"]
        self.d_hat = self.outputs["d_hat"]
        self.d_std = self.outputs["d_std"]
        self.nis = self.outputs["nis"]
        self.consistency = self.outputs[CONSISTENCY.name]
        self._given = frozenset(self.outputs)  # what feed() may be given
        self._prev_q = np.zeros((batch, nv))
        self._prev_v = np.zeros((batch, nv))
        # The observers see the command the actuators can deliver: clip(tau_cmd, ±tau_max).
        hi = np.broadcast_to(nominal.effort_max, (batch, nv))
        self._tau_hi = np.array(hi, dtype=np.float64, order="C")  # writable: a kernel's argument
        self._tau_lo = -self._tau_hi
        self._tau_obs = np.empty((batch, nv))
        self._friction = friction
        self._v_held = np.zeros((batch, nv))  # v_h: the last finite measured velocity
        kdt = spec.momentum_gain * dt
        self.adaptation = (
            ModelAdaptation(spec.adaptation, nominal.effort_max, dt=dt, kdt=kdt, batch=batch)
            if spec.adaptation.enabled
            else None
        )
        self._scale = (
            MotionScale(spec.normalisation, nv, dt=dt, kdt=kdt, batch=batch)
            if spec.normalisation.active
            else None
        )
        self._rebaser = (
            Rebaser(nominal, dt=dt, kdt=kdt, batch=batch)
            if spec.rebase.enabled and calibration is not None
            else None
        )
        self._hold_v = (
            friction is not None or self.adaptation is not None or self._scale is not None
        )
        self._r_iso = np.zeros((batch, nv))  # the residual before normalisation
        # the primary detector's alarm per row, and the excursions that hold the adaptation
        self._primary_alarm = np.zeros(batch, dtype=bool)
        self._excursion = np.zeros(batch, dtype=bool)  # |z| > hold_level on a joint
        self._hold = (
            ExcursionHold(batch, hold=spec.adaptation.hold, gap=5.0 * dt / kdt)
            if self.adaptation is not None
            else None
        )
        self._isolated = np.zeros(batch, dtype=bool)  # isolated and not yet re-based
        # the adaptation's state every ROLLBACK_EVERY s, back to ISOLATION_HISTORY s: a
        # detection restores the row's from before the fault's onset (what it learnt of it)
        self._snap_every = max(1, int(round(ROLLBACK_EVERY / dt)))
        self._snaps: list[tuple[int, tuple[np.ndarray, np.ndarray]]] = []
        self.rebases: list[list[RebaseEvent]] = [[] for _ in range(batch)]
        self._rebase_due: list[tuple[int, int, int, Isolation]] = []
        # re-base estimates under way, one stage per step: (row, detection step, stages)
        self._rebasing: list[tuple[int, int, Generator[None, None, RebaseDecision | None]]] = []
        self._rebased_at = [0] * batch  # per row, the step of its last re-base
        self._warmup = warmup_steps(spec, dt) if watch_from is None else int(watch_from)
        # Each detector reads one input buffer (B, channels), filled once per step for
        # every detector that watches the same outputs (see fdi.monitor.wiring).
        self._inputs: dict[tuple[str, ...], np.ndarray] = {}
        self._fill: list[tuple[np.ndarray, np.ndarray]] = []  # (buffer columns, series)
        self._detectors: list[tuple[BatchDetector, OnsetTracker, np.ndarray]] = []
        self._slots: list[DetectorSlot] = []
        self._statistics: list[np.ndarray] = []  # per detector, its statistic (n, B, channels)
        #: Each detector's alarms ``(n, B, channels)`` as it raised them, by name.
        self.alarms: dict[str, np.ndarray] = {}
        self._alarm_log: list[np.ndarray] = []
        self.joint_names = nominal.joint_names
        self.channels: list[ChannelDecl] = []
        if calibration is not None:
            for slot in detector_slots(spec, nv):
                det = calibration.detectors[slot.name].make_detector(name=slot.name)
                det.reset(batch, slot.channels)
                self._log_statistic(spec, slot, det, n_steps)
                tracker = OnsetTracker(
                    slot.name,
                    min_separation=spec.min_separation,
                    joints=slot.joints,
                    channels=statistic_channels(self.channels[-2], nominal.joint_names),
                )
                tracker.reset(batch, slot.channels)
                buf = self._inputs.get(slot.entry.watches)
                if buf is None:
                    buf = self._inputs[slot.entry.watches] = np.zeros((batch, slot.channels))
                    col = 0
                    for output in slot.entry.watches:
                        src = self.outputs[output]
                        dest = buf[:, col] if src.ndim == 2 else buf[:, col : col + nv]
                        self._fill.append((dest, src))
                        col += 1 if src.ndim == 2 else nv
                self._detectors.append((det, tracker, buf))
                self._slots.append(slot)
        self.logged = tuple(self.outputs)
        self._z_noise = self._primary_residual_noise() if self.adaptation is not None else None
        self._glue: ModuleType | None = None  # fdi.monitor._step_kernel when compiled
        if spec.compiled:  # the kernels of fdi.monitor.compiled; numpy is the reference
            # compiled at import: Ctrl-C waits for its end
            self._glue = _interrupt.import_module("fdi.monitor._step_kernel")
            use_compiled_filter()  # the isolation's and the re-base's window filters
            use_compiled(
                observers.values(),
                (det for det, _, _ in self._detectors),
                parts=(self.adaptation, self._hold, self._bank.terms),
            )
        # the observers, and the detectors of the shipped kinds, in one kernel call each
        # per step (fdi.monitor.fused)
        self._observe: FusedObservers | None = None
        if self._glue is not None and fused:
            observe = FusedObservers(self._glue, self._bank, self._record)
            self._observe = observe if observe.active else None
        self._fused: FusedDetectors | None = None
        if self._glue is not None and fused and self._detectors:
            dets, bufs = [d for d, _, _ in self._detectors], [b for _, _, b in self._detectors]
            together = FusedDetectors(self._glue, dets, bufs, self._statistics, self._alarm_log)
            self._fused = together if together.any else None
        self._alarmed = [False] * len(self._detectors)
        #: Onset checks run (any detector's or the validity check's): a count that moves
        #: whenever an event may have been added.
        self.onset_checks = 0
        self._updates = [
            det.update_buffer if type(det).update is BatchDetector.update else det.update
            for det, _, _ in self._detectors
        ]
        names = [det.name for det, _, _ in self._detectors]
        self._primary = names.index(spec.primary) if spec.primary in names else -1
        self._validity = OnsetTracker(
            VALIDITY,
            min_separation=spec.min_separation,
            channels=tuple(channel_label(VALIDITY, j) for j in nominal.joint_names),
        )
        self._validity.reset(batch, nv)
        self._valid_before = True  # every sample of the last check_validity step was valid
        self._detect = calibration is not None
        self._isolator = Isolator(
            nominal,
            dt,
            noise,
            IsolatorConfig(observer_gain=spec.momentum_gain),
            velocity_weight=self._w,
        )
        self._delay = max(1, int(round(spec.isolation_delay / dt)))
        # a first attempt that names no class: a second on the window to this after the
        # detection (fdi.isolate.retry)
        self._second = second_steps(self._delay)
        self._history = int(round(ISOLATION_HISTORY / dt))
        self._rebase_steps = max(1, int(round(spec.rebase.delay / dt)))
        # the window of an isolation, or of a re-base (whose isolation may end its
        # stages after the re-base was due)
        size = self._history + self._second + 1
        if self._rebaser is not None:
            size = max(size, self._history + self._rebase_steps + 2, size + STAGES)
        # a payload isolation is confirmed persistence_time s after its detection
        self._confirm_steps = int(round(self._isolator.config.persistence_time / dt))
        # (due, row, k_det, iso, attempt)
        self._confirm: list[tuple[int, int, int, Isolation, int]] = []
        size = max(size, self._history + self._confirm_steps + 2)
        self._recent = History(size, batch, nv)
        # J(q) of each sample since a detection, computed as it arrives (one Pinocchio
        # call per step and pending row) rather than all at once when the window is read;
        # a wide batch (throughput, not latency) computes them when read
        self._keeps_jacobians = batch <= _CACHED_ROWS
        self.jacobians = JacobianCache(nominal, size * batch if self._keeps_jacobians else 1)
        self._isolator.jacobian = self.jacobians.jacobian
        if self._rebaser is not None:
            self._rebaser.jacobian = self.jacobians.jacobian
        # the whole series the isolator reads instead (feed): q, v, tau, residual, nis
        self._source: tuple[np.ndarray, ...] | None = None
        # (due step, row, detection step, attempt)
        self._pending: list[tuple[int, int, int, int]] = []
        # isolations under way, one stage per step: (window end, row, detection, stages,
        # attempt)
        self._staged: list[tuple[int, int, int, Generator[None, None, Isolation], int]] = []
        self._last_open = np.full(batch, -np.inf)
        self.isolations: list[list[IsolationEvent]] = [[] for _ in range(batch)]
        self.diagnosed = np.zeros((batch, nv), dtype=bool)
        self._y_q = self._y_v = np.zeros((batch, nv))  # step k's samples, for command()
        # steps k > 0 in three kernel calls and one RNEA call (fdi.monitor.regular)
        self._regular: RegularStep | None = None
        if self._observe is not None:
            regular = _interrupt.import_module("fdi.monitor._regular_kernel")
            self._regular = RegularStep.of(regular, self)

    def warm(self) -> None:
        """Build the regular step's kernel tables now, not at the first step's :meth:`command`.

        :meth:`fdi.monitor.regular.RegularStep.prepare`; the results are the same.
        """
        if self._regular is not None:
            self._regular.prepare()

    @property
    def bank(self) -> ObserverBank:
        """The observers and their shared terms, as after the last :meth:`step` (read only)."""
        return self._bank

    def step(self, k: int, y_q: np.ndarray, y_v: np.ndarray, tau_cmd: np.ndarray) -> None:
        """Advance the observers and detectors with step ``k``'s signals, each ``(B, nv)``.

        The same as :meth:`measure` then :meth:`command`. ``y_q`` and ``y_v`` are the
        measured samples, NaN where one is lost: the observers then hold their last
        sample (the Kalman filter skips its correction) and the consistency residual is
        NaN, which raises no alarm; the loss itself is reported through
        :meth:`check_validity`. ``tau_cmd`` is the command as the controller gave it
        (after any compensation): the observers see it within the effort limits and
        less the model's friction, the isolator as it was.
        """
        self.measure(k, y_q, y_v)
        self.command(k, tau_cmd)

    def measure(self, k: int, y_q: np.ndarray, y_v: np.ndarray) -> None:
        """Step the observers and detectors on step ``k``'s measured samples ``(B, nv)``.

        Every residual of step ``k`` needs the command of step ``k - 1`` only, so the
        diagnosis of step ``k`` is known before the controller acts; :meth:`command`
        then takes ``tau_k`` (and runs the isolations due at ``k``).
        """
        regular = self._regular
        if regular is not None and regular.covers(y_q, y_v):  # the same, in three kernel calls
            i = k if self._keep else 0
            mask = regular.measure(k, i, y_q, y_v)  # sets _y_q, _y_v
            if self.adaptation is not None and self._detect and k % self._snap_every == 0:
                self._snapshot(k)
            if mask or True in self._alarmed:
                self._fused_onsets(k, i, mask)
            return
        if self._hold_v:
            # v_h: the last finite measured velocity, for tau_f(v_h) in command()
            if math.isfinite(np.add.reduce(y_v, axis=None)):  # every sample finite
                np.copyto(self._v_held, y_v)
            else:
                np.copyto(self._v_held, y_v, where=np.isfinite(y_v))
        i = k if self._keep else 0
        if self._observe is not None:  # the same, one kernel call after RNEA
            self._observe.measure(y_q, y_v, i)
        else:
            self._bank.measure(y_q, y_v)
            for series, obs, attr in self._record:
                series[i] = getattr(obs, attr)
        self._y_q, self._y_v = y_q, y_v
        r = self.residual[i]
        if self._rebaser is not None and self._rebaser.any:
            self._rebaser.correct(r, self._prev_q, self._prev_v, y_q, y_v)  # r <- r - c_f
        if self.adaptation is not None:
            self.adaptation.update(r, self._frozen(k * self.dt), bounded=k >= self._warmup)
            if self._detect and k % self._snap_every == 0:
                self._snapshot(k)
        if self._scale is not None:
            np.copyto(self._r_iso, r)
            r /= self._scale.update(self._v_held)  # r <- r / s(t)
        if self._z_noise is not None:
            # the next step's hold: |z_j| = |r_j - offset_j| / scale_j > hold_level on a joint
            off, inv = self._z_noise
            z = np.abs(r - off) * inv
            np.any(z > self.spec.adaptation.hold_level, axis=1, out=self._excursion)
        c = self.consistency[i]
        if self._glue is not None:  # the same, compiled (fdi.monitor._step_kernel)
            self._glue.consistency_step(
                c,
                np.ascontiguousarray(y_q, dtype=np.float64),
                np.ascontiguousarray(y_v, dtype=np.float64),
                self._prev_q,
                self._prev_v,
                1.0 / self.dt,
                self._w,
                k == 0,
            )
            self._watch(k, i)
            return
        if k > 0:
            # c = (y_q[k] - y_q[k-1]) / dt - (w y_v[k] + (1 - w) y_v[k-1])
            np.subtract(y_q, self._prev_q, out=c)
            c *= 1.0 / self.dt
            if self._w == 1.0:
                c -= y_v
            else:
                c -= self._w * y_v + (1.0 - self._w) * self._prev_v
        self._prev_q[...] = y_q
        self._prev_v[...] = y_v
        self._watch(k, i)

    def feed(
        self,
        outputs: Mapping[str, np.ndarray],
        y_q: np.ndarray,
        y_v: np.ndarray,
        tau_cmd: np.ndarray,
        valid: np.ndarray | None = None,
    ) -> None:
        """The second half of :meth:`step` over observer series computed beforehand.

        For a recording's or a run log's series (:mod:`fdi.monitor.watch`):
        ``outputs`` holds each observer output and the consistency residual over
        steps ``0..n-1`` (``(n, B, nv)`` or ``(n, B)``, as :attr:`outputs` declares
        them), ``y_q``, ``y_v`` and ``tau_cmd`` ``(n, B, nv)`` what the isolator
        reads. Each detector runs its offline pass over its input from the warm-up
        on (:meth:`fdi.detect.BatchDetector.run`, equal to stepping it), then the onsets,
        the validity check (``valid (n, B, nv)``, False for a lost measurement;
        ``None``: none) and the isolations are stepped as :meth:`step` steps them.
        The observers do not step; re-basing is not available here (it corrects the
        observers' residual as they run) and the isolator reads the residual as given.

        Raises:
            ConfigError: If the diagnosis re-bases or streams, or ``outputs`` names an
                output it does not have.
        """
        if self._rebaser is not None:
            raise ConfigError(
                "re-basing corrects the observers as they run; it cannot watch given series",
                key="diagnosis.rebase.enabled",
            )
        if not self._keep:
            raise ConfigError("a streaming diagnosis (n_steps=None) steps samples", key="n_steps")
        n = len(y_q)
        for name, x in outputs.items():
            if name not in self._given:
                raise ConfigError(
                    f"no observer output {name!r}; the diagnosis has {sorted(self._given)}",
                    key="outputs",
                )
            self.outputs[name][:n] = x
        k0 = min(self._warmup, n)
        t = np.arange(n) * self.dt
        traces = []
        if self._detect and n > k0:
            for (det, _, _), slot, stat, log in zip(
                self._detectors, self._slots, self._statistics, self._alarm_log, strict=True
            ):
                trace = det.run(stack(slot, self.outputs)[k0:n], t[k0:])
                stat[k0:n] = trace.statistic
                log[k0:n] = trace.alarms
                traces.append(trace)
        # Only the steps where something can happen are stepped: an alarm or the step
        # after one (its tracker sees it end), a lost sample or the step after one; the
        # isolations due in between run at their due steps, on the whole series.
        active = np.zeros(n, dtype=bool)
        for trace in traces:
            alarmed: np.ndarray = np.any(trace.alarms.reshape(n - k0, -1), axis=1)
            active[k0:] |= alarmed
            active[k0 + 1 :] |= alarmed[:-1]
        if valid is not None:
            bad: np.ndarray = ~np.all(valid.reshape(n, -1), axis=1)
            active |= bad
            active[1:] |= bad[:-1]
        self._source = (y_q, y_v, tau_cmd, self.residual, self.nis)
        for k in np.flatnonzero(active).tolist():
            if self._pending:
                self._isolate_due(k - 1)
            if valid is not None:
                self.check_validity(k, valid[k])
            if traces and k >= k0:
                j = k - k0
                for i, ((det, tracker, _), trace) in enumerate(
                    zip(self._detectors, traces, strict=True)
                ):
                    self._onsets(
                        i, det, tracker, trace.alarms[j], k, trace.statistic[j], trace.threshold
                    )
            if self._pending:
                self._isolate_due(k)
        if self._pending:
            self._isolate_due(n - 1)

    def _watch(self, k: int, i: int) -> None:
        """The detectors on step ``k``'s outputs (slot ``i``), their onsets, isolations opened."""
        if self._detect and k >= self._warmup:
            for dest, src in self._fill:
                dest[...] = src[i]
            t = k * self.dt
            if self._fused is not None:
                self._watch_fused(k, i, t)
                return
            for j, (det, tracker, buf) in enumerate(self._detectors):
                # unchecked on the diagnosis's own buffer (update() where a class overrides it)
                alarms = self._updates[j](buf, t)
                statistic = det.statistic
                self._statistics[j][i] = statistic
                self._alarm_log[j][i] = alarms
                self._onsets(j, det, tracker, alarms, k, statistic)

    def _watch_fused(self, k: int, i: int, t: float) -> None:
        """:meth:`_watch`'s detectors, those of :attr:`_fused` in one kernel call."""
        fused = self._fused
        if fused is None:
            return
        mask = fused.step(t, i)
        detectors, alarmed, logs = self._detectors, self._alarmed, self._alarm_log
        for kind, j in enumerate(fused.fused):
            if j < 0:
                continue
            if (mask >> kind) & 1 or alarmed[j]:
                det, tracker, _ = detectors[j]
                self._onsets(j, det, tracker, logs[j][i], k, det.statistic)
            elif j == self._primary and self.adaptation is not None:
                self._primary_alarm.fill(False)
        for j in fused.rest:
            det, tracker, buf = detectors[j]
            alarms = self._updates[j](buf, t)
            statistic = det.statistic
            self._statistics[j][i] = statistic
            logs[j][i] = alarms
            self._onsets(j, det, tracker, alarms, k, statistic)

    def _fused_onsets(self, k: int, i: int, mask: int) -> None:
        """The onsets of the fused detectors alarming at step ``k`` (slot ``i``) or at ``k - 1``.

        ``mask``: bit ``m`` set when the detector of kind slot ``m`` alarmed.
        """
        fused = self._fused
        if fused is None:
            return
        for kind, j in enumerate(fused.fused):
            if j >= 0 and ((mask >> kind) & 1 or self._alarmed[j]):
                det, tracker, _ = self._detectors[j]
                self._onsets(j, det, tracker, self._alarm_log[j][i], k, det.statistic)

    def _onsets(
        self,
        j: int,
        det: BatchDetector,
        tracker: OnsetTracker,
        alarms: np.ndarray,
        k: int,
        statistic: np.ndarray,
        threshold: np.ndarray | None = None,
    ) -> None:
        """Detector ``j``'s alarms ``(B, channels)`` at step ``k``: onsets, isolations opened.

        ``threshold`` ``None``: the detector's, read only when an alarm needs it.
        """
        t = k * self.dt
        primary = j == self._primary
        hit = np.count_nonzero(alarms) > 0  # alarms.any(), cheaper on a few channels
        if primary and self.adaptation is not None:
            if hit:
                np.any(alarms, axis=1, out=self._primary_alarm)
            else:
                self._primary_alarm.fill(False)
        if hit:
            self._alarmed[j] = True
            self.onset_checks += 1
            h = det.threshold if threshold is None else threshold
            onset = tracker.update(alarms, t, statistic, h)
            if primary and onset.any():
                self._open(k, np.flatnonzero(onset.any(axis=1)))
        elif self._alarmed[j]:  # the tracker must see the alarms end
            self._alarmed[j] = False
            self.onset_checks += 1
            h = det.threshold if threshold is None else threshold
            tracker.update(alarms, t, statistic, h)

    def bridge_missed(
        self, k0: int, q0: np.ndarray, v0: np.ndarray, k: int, q: np.ndarray, v: np.ndarray
    ) -> None:
        """The isolator reads ``q``, ``v`` of the steps ``k0 < j < k`` interpolated.

        For samples that never arrived (stepped as lost, a monitor's missed samples):
        ``q0``, ``v0`` and ``q``, ``v`` ``(B, nv)`` are the samples of steps ``k0`` and
        ``k``. Call it after :meth:`measure` of step ``k``, before :meth:`command`.
        """
        if self._detect:
            self._recent.bridge(k0, k, q0, v0, q, v)

    def command(self, k: int, tau_cmd: np.ndarray) -> None:
        """Take step ``k``'s command ``(B, nv)``, after :meth:`measure` of that step."""
        tau_obs = self._tau_obs
        i = k if self._keep else 0
        if self._regular is not None and getattr(tau_cmd, "shape", None) == tau_obs.shape:
            # the same and the history's write, one kernel call (fdi.monitor.regular)
            self._regular.command(k, i, tau_cmd)
            self._schedule(k, i, tau_cmd, written=True)
            return
        adaptation = self.adaptation
        fused = self._observe is not None and (adaptation is None or adaptation.compiled)
        if fused and self._observe is not None and np.shape(tau_cmd) == tau_obs.shape:
            # the same, one kernel call (fdi.monitor.fused)
            friction = self._friction(self._v_held) if self._friction is not None else None
            self._observe.command(
                tau_cmd, tau_obs, self._tau_lo, self._tau_hi, friction, adaptation, self._v_held
            )
            self._schedule(k, k if self._keep else 0, tau_cmd)
            return
        np.minimum(np.maximum(tau_cmd, self._tau_lo, out=tau_obs), self._tau_hi, out=tau_obs)
        if self._friction is not None:
            # tau_o = clip(tau_cmd) - tau_f(v_h)
            tau_obs -= self._friction(self._v_held)
        if self.adaptation is not None:
            # tau_o -= theta_hat . phi(v_h)
            tau_obs -= self.adaptation.torque(self._v_held)
        self._bank.command(tau_obs)
        self._schedule(k, k if self._keep else 0, tau_cmd)

    def _schedule(self, k: int, i: int, tau_cmd: np.ndarray, written: bool = False) -> None:
        """Keep step ``k``'s window samples (slot ``i``, unless ``written``); run what is due."""
        if self._detect:  # what the isolator reads back
            if not written:
                r = self._r_iso if self._scale is not None else self.residual[i]
                self._recent.write(k, self._y_q, self._y_v, tau_cmd, r, self.nis[i])
            waiting = self._pending or self._staged or self._confirm or self._rebase_due
            if self._keeps_jacobians and waiting:
                self._keep_jacobians()
        if self._staged:
            self._advance()
        if self._pending:
            self._isolate_due(k)
        if self._confirm:
            self._confirm_due(k)
        if self._rebasing:
            self._advance_rebases(k)
        if self._rebase_due:
            self._rebase(k)

    def _keep_jacobians(self) -> None:
        """``J(q_k)`` of this step's sample on each row with an isolation or a re-base due.

        That is an isolation pending or in its stages, a payload awaiting its
        confirmation, or a re-base due.
        """
        rows = {p[1] for p in self._pending}
        rows.update(job[1] for job in self._staged)
        rows.update(c[1] for c in self._confirm)
        rows.update(due[1] for due in self._rebase_due)
        for b in rows:
            self.jacobians.add(self._y_q[b])

    def _frozen(self, t: float) -> np.ndarray:
        """Rows whose adaptation holds: an excursion under test (for ``hold`` s), or isolated."""
        if self._hold is None:
            return self._isolated
        return self._hold.update(self._primary_alarm | self._excursion, t) | self._isolated

    def _primary_residual_noise(self) -> tuple[np.ndarray, np.ndarray] | None:
        """The primary detector's fault-free offset and ``1 / scale`` on the momentum residual.

        ``None`` when the level never triggers (``hold_level = inf``) or the primary
        detector does not watch the momentum residual (the χ² test): its alarms alone
        then hold the adaptation.
        """
        if not math.isfinite(self.spec.adaptation.hold_level):
            return None
        nv = self.nv
        for (det, _, _), slot in zip(self._detectors, self._slots, strict=True):
            if det.name != self.spec.primary or "residual" not in slot.entry.watches:
                continue
            col = 0
            for output in slot.entry.watches:
                if output == "residual":
                    break
                col += 1 if self.outputs[output].ndim == 2 else nv
            if det.noise is None:
                return np.zeros(nv), np.ones(nv)
            off = np.asarray(det.noise.offset, dtype=float)[col : col + nv]
            scale = np.asarray(det.noise.scale, dtype=float)[col : col + nv]
            return off, 1.0 / scale
        return None

    def _rebase(self, k: int) -> None:
        """Start the re-bases due at step ``k``: their estimate's first stage now.

        The estimate's stages (:meth:`fdi.monitor.rebase.Rebaser.decide_stages`) run one
        per step, this one and the next ones' :meth:`command`; the re-base (the
        correction, the detectors' restart, its event) happens at the step of the last.
        """
        if self._rebaser is None:  # only scheduled with a rebaser
            return
        keep = []
        for due, b, k_det, iso in self._rebase_due:
            if due > k or iso.fault_class is None:
                if due > k:
                    keep.append((due, b, k_det, iso))
                else:
                    self._isolated[b] = False
                continue
            # the healthy reference: before the detection, after the row's last re-base
            k0 = max(0, k_det - self._history, self._rebased_at[b])
            q, v, _, residual, _ = self._recent.read(k0, k + 1, b)
            q, v = bridge_lost(q), bridge_lost(v)  # a lost sample in the window: the last one
            m = k_det - k0
            stages = self._rebaser.decide_stages(
                b, iso.fault_class, iso.joint, q[m:], v[m:], residual[m:], residual[:m]
            )
            self._rebasing.append((b, k_det, stages))
            self._advance_rebases(k, len(self._rebasing) - 1)
        self._rebase_due = keep

    def _advance_rebases(self, k: int, first: int = 0) -> None:
        """One stage of each re-base estimate under way from ``first``; re-base those that end."""
        keep = self._rebasing[:first]
        for job in self._rebasing[first:]:
            try:
                next(job[2])
            except StopIteration as done:
                self._rebased(k, job[0], job[1], done.value)
            else:
                keep.append(job)
        self._rebasing = keep

    def _rebased(self, k: int, b: int, k_det: int, found: RebaseDecision | None) -> None:
        """Re-base row ``b`` at step ``k`` on its estimate ``found`` (``None``: not)."""
        self._isolated[b] = False
        if found is None or self._rebaser is None:
            return
        cls, joint, size, coulomb = found.fault_class, found.joint, found.size, found.coulomb
        self._rebaser.add(b, joint, size, self._r_iso_row(k, b), coulomb, found.joint_kg)
        for det, tracker, _ in self._detectors:
            det.restart([b])
            tracker.restart([b])
        if self._fused is not None:  # the kernel's arguments: the detectors' state arrays
            self._fused.refresh()
        self._primary_alarm[b] = False
        self._excursion[b] = False
        if self._hold is not None:
            self._hold.restart([b])
        self._rebased_at[b] = k
        self.rebases[b].append(
            RebaseEvent(
                time=k * self.dt,
                detection_time=k_det * self.dt,
                joint=joint,
                fault_class=cls,
                estimate=size,
                unit=found.unit,
                coulomb=coulomb,
            )
        )

    def _r_iso_row(self, k: int, b: int) -> np.ndarray:
        """Row ``b``'s residual at step ``k`` before normalisation ``(nv,)``."""
        r = self._r_iso if self._scale is not None else self.residual[k if self._keep else 0]
        return r[b].copy()

    def _log_statistic(
        self, spec: DiagnosisSpec, slot: DetectorSlot, det: BatchDetector, n_steps: int
    ) -> None:
        """Record ``det``'s statistic at every step, and declare its log channel.

        The statistic ``(n, B, channels)`` is split by watched output into views
        ``{name}_{output}``; the threshold is constant over the run, a broadcast view.
        """
        decls = diagnosis_outputs(spec)
        watched = tuple(decls[o] for o in slot.entry.watches)
        channel, limit = detector_channels(
            slot.name, watched, slot.entry.statistic, slot.entry.unit
        )
        for c in (channel, limit):
            declare_channel(c, replace=True)
            self.channels.append(c)
        stat = np.empty((n_steps, self.batch, slot.channels))
        stat[: min(self._warmup, n_steps) if self._keep else n_steps] = np.nan  # not watching yet
        self._statistics.append(stat)
        self._alarm_log.append(np.zeros((n_steps, self.batch, slot.channels), dtype=bool))
        self.alarms[slot.name] = self._alarm_log[-1]
        h = np.asarray(det.threshold, dtype=np.float64)
        col = 0
        for w, s_decl, h_decl in zip(watched, channel.series, limit.series, strict=True):
            if w.dims == ():
                self.outputs[s_decl.name] = stat[:, :, col]
                self.outputs[h_decl.name] = np.broadcast_to(h[col], (n_steps, self.batch))
                col += 1
            else:
                cols = slice(col, col + self.nv)
                self.outputs[s_decl.name] = stat[:, :, cols]
                self.outputs[h_decl.name] = np.broadcast_to(h[cols], (n_steps, self.batch, self.nv))
                col += self.nv

    def check_validity(self, k: int, valid: np.ndarray | None) -> None:
        """Record step ``k``'s measurement validity ``(B, nv)`` (False: a lost sample).

        ``None``: every sample valid.
        """
        if self._valid_before and (valid is None or np.count_nonzero(valid) == valid.size):
            return  # no sample lost now or at the last step: no onset, no change of state
        if valid is None:
            valid = np.ones((self.batch, self.nv), dtype=bool)
        bad = ~valid
        self._valid_before = not bad.any()
        self.onset_checks += 1
        t = k * self.dt
        onset = self._validity.update(bad, t, bad.astype(np.float64), 0.5)
        if self._detect and onset.any():
            self._open(k, np.flatnonzero(onset.any(axis=1)))

    def _snapshot(self, k: int) -> None:
        """Keep the adaptation's state at step ``k``, and those back to the isolator's history."""
        if self.adaptation is None:
            return
        self._snaps.append((k, self.adaptation.snapshot()))
        while len(self._snaps) > 1 and self._snaps[1][0] <= k - self._history:
            self._snaps.pop(0)

    def _roll_back(self, k: int, b: int) -> None:
        """Row ``b``'s adaptation takes back its state from ``ISOLATION_HISTORY`` s before ``k``.

        Between a fault's onset and its detection the adaptation learns from the fault's
        residual (the hold starts at the detection); restored, the correction is the
        fault-free one again, the residual shows all of the fault, and a fault that ends
        leaves no correction of it behind.
        """
        if self.adaptation is None or not self._snaps:
            return
        before = [state for step, state in self._snaps if step <= k - self._history]
        self.adaptation.restore([b], before[-1] if before else self._snaps[0][1])

    def _open(self, k: int, rows: np.ndarray) -> None:
        t = k * self.dt
        for b in rows.tolist():
            if t - self._last_open[b] >= self.spec.min_separation:
                self._last_open[b] = t
                self._pending.append((k + self._delay, b, k, FIRST))
                self._roll_back(k, b)

    def _isolate_due(self, k: int, force: bool = False) -> None:
        pending, self._pending = self._pending, []  # a first attempt may add a second
        keep = []
        for due, b, k_det, attempt in pending:
            if due <= k or force:
                self._isolate(min(due, k), b, k_det, now=force, attempt=attempt)
            else:
                keep.append((due, b, k_det, attempt))
        self._pending = keep + self._pending

    def _isolate(self, k: int, b: int, k_det: int, now: bool = False, attempt: int = FIRST) -> None:
        """Isolate row ``b``'s window ``k_det - history .. k``: its first stage now.

        The isolator's stages (:meth:`fdi.isolate.Isolator.stages`) run one per step,
        this one and the next ones' :meth:`command`, and the result is taken at the
        last: an isolation of :data:`~fdi.isolate.isolator.STAGES` stages due at ``k``
        is known at step ``k + STAGES - 1`` (its event keeps the time of ``k``, the
        end of its window). Series given to :meth:`feed`, ``now`` or a run finishing:
        all its stages at once (nothing there reads it in between). A second attempt
        (:mod:`fdi.isolate.retry`) is dropped when another isolation of the row opened
        after its detection, when the row was re-based since, or when its window ends
        no later than the first's.
        """
        k0 = max(0, k_det - self._history)
        split = k_det - k0
        if k + 1 - k0 < split + 2:
            return
        if attempt != FIRST and (
            self._last_open[b] > k_det * self.dt
            or self._rebased_at[b] > k_det
            or k <= k_det + self._delay
        ):
            return
        q, v, tau, residual, nis = self._window(k0, k + 1, b)
        window = ResidualWindow(residual=residual, q=q, v=v, tau=tau, split=split, nis=nis)
        stages = self._isolator.stages(window, averaged=attempt != FIRST)
        if now or self._source is not None:
            self._isolated_as(k, b, k_det, run_out(stages), attempt)
            return
        self._staged.append((k, b, k_det, stages, attempt))
        self._advance(len(self._staged) - 1)

    def _advance(self, first: int = 0) -> None:
        """One stage of each isolation under way from ``first``; take those that end."""
        keep = self._staged[:first]
        for job in self._staged[first:]:
            try:
                next(job[3])
            except StopIteration as done:
                self._isolated_as(job[0], job[1], job[2], done.value, job[4])
            else:
                keep.append(job)
        self._staged = keep

    def _isolated_as(
        self, k: int, b: int, k_det: int, iso: Isolation, attempt: int = FIRST
    ) -> None:
        """Take row ``b``'s isolation ``iso`` (its ``attempt``) of the window ending at ``k``."""
        if self._rebaser is not None:  # a payload carried and released
            iso = self._rebaser.payload_change(b, iso, self._isolator.config)
        if _picked_up(iso) and k < k_det + self._confirm_steps:
            # a payload or a collision pushing down: told apart by whether it lasts
            self._confirm.append((k_det + self._confirm_steps, b, k_det, iso, attempt))
            return
        self._accept(k, b, k_det, iso, attempt=attempt)

    def _window(self, k0: int, k1: int, b: int) -> tuple[np.ndarray, ...]:
        """Row ``b``'s ``q, v, tau, residual, nis`` over ``[k0, k1)``, lost samples bridged."""
        if self._source is not None:  # fed series: the window from them
            q, v, tau, residual, nis = (a[k0:k1, b] for a in self._source)
        else:
            q, v, tau, residual, nis = self._recent.read(k0, k1, b)
        if self._bridge:
            q, v = bridge_lost(q), bridge_lost(v)
        return q, v, tau, residual, nis

    def _confirm_due(self, k: int, force: bool = False) -> None:
        keep = []
        for due, b, k_det, iso, attempt in self._confirm:
            if due <= k or force:
                self._confirm_payload(min(due, k), b, k_det, iso, attempt)
            else:
                keep.append((due, b, k_det, iso, attempt))
        self._confirm = keep

    def _confirm_payload(
        self, k: int, b: int, k_det: int, iso: Isolation, attempt: int = FIRST
    ) -> None:
        """Record the payload isolation ``iso`` of row ``b`` at step ``k``, or its collision.

        Its static torque ``dm J_p(q)^T g0`` must still be in the residual since the
        detection (less the median before it) over the window's last quarter
        (:func:`fdi.isolate.persistence.persists`): then it is a payload, not a collision
        (:func:`~fdi.isolate.persistence.confirmed_payload`); a tool force that has ended
        is the collision it was (:func:`~fdi.isolate.persistence.ended_collision`), not
        re-based on.
        """
        k0 = max(0, k_det - self._history)
        split = k_det - k0
        q, _, _, residual, _ = self._window(k0, k + 1, b)
        ref = residual[split:]
        if split > 0:
            ref = ref - np.median(residual[:split], axis=0)  # r - r_ref
        n = ref.shape[0]
        tail = tail_length(n)
        robot = self._isolator.robot
        jac = self._isolator.jacobian(np.ascontiguousarray(q[split + n - tail :]))[:, :3, :]
        g0 = np.asarray(robot.model.gravity.linear, dtype=np.float64)
        torque = float(iso.features["payload_kg"]) * np.einsum("kij,i->kj", jac, g0)
        after = (k - k_det) * self.dt
        if n >= 4 and persists(torque, ref[n - tail :]):
            confirmed = confirmed_payload(iso, after, self._isolator.config)
            self._accept(k, b, k_det, confirmed, attempt=attempt)
            return
        ended = ended_collision(iso, after, self._isolator.config)
        self._accept(k, b, k_det, ended, rebase=False, attempt=attempt)

    def _accept(
        self,
        k: int,
        b: int,
        k_det: int,
        iso: Isolation,
        rebase: bool = True,
        attempt: int = FIRST,
    ) -> None:
        """Row ``b``'s isolation ``iso`` at step ``k``: its event, and the re-base it asks for.

        A first attempt that names no class schedules the second
        (:mod:`fdi.isolate.retry`) ``SECOND_WINDOW`` times its delay after the detection.
        """
        self.isolations[b].append(
            IsolationEvent(
                time=k * self.dt,
                detection_time=k_det * self.dt,
                joint=iso.joint,
                fault_class=iso.fault_class,
                confidence=iso.confidence,
                explanation=iso.explanation,
                margin=iso.margin,
                low_confidence=iso.low_confidence,
                attempt=attempt,
            )
        )
        if iso.fault_class is None and attempt == FIRST:
            self._pending.append((k_det + self._second, b, k_det, SECOND))
        if iso.fault_class in (FaultClass.ACTUATOR, FaultClass.EXTERNAL) and iso.joint > 0:
            self.diagnosed[b, iso.joint - 1] = True
        payload = iso.fault_class is FaultClass.MODEL_CHANGE and iso.joint == 0
        if self._rebaser is not None and payload and self._isolated[b]:
            # a payload (change) supersedes the row's pending re-base: the change at the
            # tool explains what an earlier window, which began before it, saw of it
            self._rebase_due = [d for d in self._rebase_due if d[1] != b]
            self._rebasing = [job for job in self._rebasing if job[0] != b]
            self._isolated[b] = False
        if self._rebaser is not None and rebase and _rebases_on(iso) and not self._isolated[b]:
            self._isolated[b] = True
            self._rebase_due.append((max(k, k_det + self._rebase_steps), b, k_det, iso))

    def finish(self, n: int) -> None:
        """Close the run at ``n`` steps: isolate what is still pending with the data there is."""
        staged, self._staged = self._staged, []
        for k, b, k_det, stages, attempt in staged:  # the isolations under way, at once
            self._isolated_as(k, b, k_det, run_out(stages), attempt)
        if self._pending:
            self._isolate_due(n - 1, force=True)
        if self._confirm:
            self._confirm_due(n - 1, force=True)

    @property
    def statistics(self) -> dict[str, np.ndarray]:
        """Detector name -> its statistic ``(n, B, channels)`` (NaN before it watches)."""
        return {
            det.name: s for (det, _, _), s in zip(self._detectors, self._statistics, strict=True)
        }

    @property
    def thresholds(self) -> dict[str, np.ndarray]:
        """Detector name -> its threshold per channel ``(channels,)``."""
        return {
            det.name: np.broadcast_to(np.asarray(det.threshold, dtype=np.float64), (buf.shape[1],))
            for det, _, buf in self._detectors
        }

    def detection_count(self, row: int) -> int:
        """How many detection events ``row`` has (all detectors and the validity check)."""
        return sum(len(tracker.events[row]) for _, tracker, _ in self._detectors) + len(
            self._validity.events[row]
        )

    def detections(self, row: int) -> list[DetectionEvent]:
        """Every detection event of ``row`` (all detectors and the validity check), by time."""
        events = [e for _, tracker, _ in self._detectors for e in tracker.events[row]]
        events += self._validity.events[row]
        return sorted(events, key=lambda e: e.time)


def _picked_up(iso: Isolation) -> bool:
    """Whether an isolation names a payload added at the tool (``dm > 0``), to be confirmed."""
    return (
        iso.fault_class is FaultClass.MODEL_CHANGE
        and iso.joint == 0
        and float(iso.features.get("payload_kg", 0.0)) > 0.0
    )


def _rebases_on(iso: Isolation) -> bool:
    """Whether an isolation names a fault the diagnosis re-bases on (:mod:`fdi.monitor.rebase`).

    A low-confidence isolation does not: a wrong class taken into the model stays there.
    """
    if iso.low_confidence:
        return False
    one_joint = iso.fault_class in (FaultClass.ACTUATOR, FaultClass.EXTERNAL) and iso.joint > 0
    # a model change at the tool is a payload; on one joint, a friction change
    return one_joint or iso.fault_class is FaultClass.MODEL_CHANGE
