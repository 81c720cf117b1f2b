"""Detectors replayed offline on logged residuals, at any threshold or a sweep of them.

A run log carries every series a detector watches (momentum and consistency
residuals, NIS; :mod:`fdi.io.runlog`) and, in ``run.metadata["diagnosis"]``, each
detector's calibration (configuration, noise model) with the observer warm-up and
the minimum separation of events. :func:`replay_input` rebuilds from these the
input one detector saw online; :func:`replay` runs the detector over many runs
at once with the detector's own offline pass (:meth:`fdi.detect.BatchDetector.run` on
the stacked series ``(n, B, channels)``, or, for a detector with a compiled onset
pass such as the GLR, :meth:`~fdi.detect.BatchDetector.onsets_compiled` on the runs'
own series), one pass per threshold, and turns the alarms into onset events exactly
as the loop does
(the onsets of :func:`fdi.detect.events.alarm_onsets` found on every run at once,
the events as :func:`fdi.detect.events.alarm_events` makes them)::

    r = replay(runs, "cusum", factors=[0.5, 1.0, 2.0])
    r.events[1][0]            # run 0's cusum events at the calibrated threshold

At the calibrated threshold (factor 1) the events equal the run's online
``detection`` events bit for bit, up to a run's first ``rebase`` event (the
online detectors restart there, :mod:`fdi.monitor.rebase`; the replay does not).
A threshold is given as a factor of the calibrated one (``factors``, which keeps
per-channel thresholds in proportion) or as a value of the statistic
(``thresholds``, one per channel alike). Runs of different lengths are padded
with NaN at the end (a missing sample raises no alarm); runs whose calibrations
differ are replayed in groups.

:func:`replay_diagnosis` replays a run's whole diagnosis instead (every
detector, the validity check and the isolations) on the loop's own diagnosis
step (:func:`fdi.monitor.watch.watch_series`), sample by sample from the logged
observer series, measured samples and torque input: its events equal the run's
``detection`` and ``isolation`` events and its statistics the logged ones, bit
for bit (a run without re-basing; the re-basing corrects the observers as they run)::

    detections, isolations = replay_diagnosis(run)
    diagnosis_events(detections.events, isolations, run.joint_names) == [
        e for e in run.events if e.kind in ("detection", "isolation")]
"""

from __future__ import annotations

import dataclasses
import json
import math
from collections.abc import Iterable, Sequence
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from fdi.detect.base import BatchDetector, DetectorTrace, Onsets
from fdi.detect.events import DetectionEvent
from fdi.detect.record import Calibration
from fdi.errors import ConfigError, LogFormatError
from fdi.records import Event, Run, channel_label

if TYPE_CHECKING:
    from fdi.monitor.pipeline import IsolationEvent
    from fdi.monitor.watch import Detections

__all__ = [
    "Replay",
    "ReplayInput",
    "diagnosis_events",
    "online_detections",
    "replay",
    "replay_diagnosis",
    "replay_input",
    "stack_inputs",
]

#: Runs scored together by :mod:`fdi.analysis.evaluation` (bounds its memory).
BATCH_RUNS = 256
#: Samples (steps × channels) of one offline pass at most, about 130 MB per float64
#: array: the memory of a replay is flat in the number of runs.
PASS_ELEMENTS = 1 << 24
#: Channels of one pass at most: the detectors that step through time (CUSUM, GLR)
#: gain up to here from a wider batch per step, in samples/s.
PASS_CHANNELS = 4096


@dataclass(frozen=True)
class ReplayInput:
    """What one detector watched in one run, rebuilt from its log.

    Attributes:
        run: The run's name.
        detector: The detector's name.
        calibration: Its calibration as the run used it.
        x: Its input ``(n, channels)``: the watched outputs side by side.
        joints: Joint of each channel (0: a per-step output such as the NIS).
        dt: Control period, s.
        warmup: Steps before the detector watched.
        min_separation: Shortest gap between two events on a channel, s.
        key: Runs with equal keys replay in one pass: the calibration as recorded
            (JSON), the channels' joints and the timing.
        channels: Label of each channel (:func:`fdi.records.channel_label`).
        joint_names: The run's joint names, in joint-space order.
    """

    run: str
    detector: str
    calibration: Calibration
    x: NDArray[np.float64]
    joints: tuple[int, ...]
    dt: float
    warmup: int
    min_separation: float
    key: str = ""
    channels: tuple[str, ...] = ()
    joint_names: tuple[str, ...] = ()

    @property
    def n_steps(self) -> int:
        """Steps of the run."""
        return int(self.x.shape[0])


@dataclass(frozen=True)
class Replay:
    """Events of one detector replayed over runs and thresholds.

    Attributes:
        detector: The detector's name.
        runs: The runs' names, in the order given.
        factors: Each replayed threshold as a factor of the calibrated one ``(T,)``
            (NaN where a value was given instead).
        thresholds: Each replayed threshold per run and channel ``(T, B, channels)``.
        events: ``events[i][b]``: the onsets of run ``b`` at threshold ``i``, in time order.
        hours: Hours each run was watched (after the warm-up) ``(B,)``.
        joint_names: Each run's joint names, in joint-space order.
    """

    detector: str
    runs: tuple[str, ...]
    factors: NDArray[np.float64]
    thresholds: NDArray[np.float64]
    events: tuple[tuple[tuple[DetectionEvent, ...], ...], ...]
    hours: NDArray[np.float64]
    joint_names: tuple[tuple[str, ...], ...] = ()

    def first_alarm(self) -> NDArray[np.float64]:
        """Time of each run's first event at each threshold ``(T, B)``, s (NaN: none)."""
        out = np.full((len(self.events), len(self.runs)), np.nan)
        for i, per_run in enumerate(self.events):
            for b, ev in enumerate(per_run):
                if ev:
                    out[i, b] = ev[0].time
        return out

    def counts(self) -> NDArray[np.int64]:
        """Events of each run at each threshold ``(T, B)``."""
        return np.array([[len(ev) for ev in per_run] for per_run in self.events], dtype=np.int64)

    def run_events(self, i: int, b: int) -> list[Event]:
        """Run ``b``'s events at threshold ``i`` as run events (kind ``"detection"``)."""
        return [e.to_event(self.joint_names[b]) for e in self.events[i][b]]


def replay_input(run: Run, detector: str) -> ReplayInput:
    """The input ``detector`` watched in ``run``, from the run's log alone.

    Raises:
        LogFormatError: If the run records no calibration of ``detector`` (a log
            written before detectors were replayable, or a run without it), or lacks
            a series it watches.
    """
    diag = run.metadata.get("diagnosis") or {}
    settings = (diag.get("detectors") or {}).get(detector)
    if not settings or "calibration" not in settings:
        have = ", ".join(diag.get("detectors") or {}) or "none"
        raise LogFormatError(
            f"run {run.name!r} records no calibration of detector {detector!r} "
            f"(detectors with one: {have}); it cannot be replayed"
        )
    recorded = settings["calibration"]
    calibration = Calibration.from_dict(recorded, source=f"run {run.name!r}")
    dt = float(run.metadata.get("dt", settings["calibration"].get("data", {}).get("dt", 1e-3)))
    parts, joints, channels = [], [], []
    names = run.joint_names
    for output in settings["watches"]:
        a = getattr(run, output, None)
        if a is None:
            raise LogFormatError(
                f"run {run.name!r} has no series {output!r}, which {detector!r} watches"
            )
        a = np.asarray(a, dtype=np.float64)
        if a.ndim == 1:
            parts.append(a[:, None])
            joints.append(0)
            channels.append(channel_label(output, None))
        else:
            parts.append(a)
            joints += range(1, a.shape[1] + 1)
            channels += [channel_label(output, j) for j in names]
    warmup, sep = _warmup(run, diag, dt), _min_separation(run, diag)
    cal = json.dumps(recorded, sort_keys=True, default=str)
    return ReplayInput(
        run=run.name,
        detector=detector,
        calibration=calibration,
        x=np.concatenate(parts, axis=1),
        joints=tuple(joints),
        dt=dt,
        warmup=warmup,
        min_separation=sep,
        key=f"{cal}|{tuple(channels)}|{dt!r}|{warmup}|{sep!r}",
        channels=tuple(channels),
        joint_names=names,
    )


def stack_inputs(inputs: Sequence[ReplayInput]) -> NDArray[np.float64]:
    """The inputs of runs as one series ``(n_max, B, channels)``, NaN after a run's end."""
    n = max(i.n_steps for i in inputs)
    if all(i.n_steps == n for i in inputs):
        return np.stack([i.x for i in inputs], axis=1)
    c = inputs[0].x.shape[1]
    x = np.full((n, len(inputs), c), np.nan)
    for b, i in enumerate(inputs):
        x[: i.n_steps, b] = i.x
    return x


def replay(
    runs: Iterable[Run | ReplayInput],
    detector: str,
    *,
    factors: ArrayLike | None = None,
    thresholds: ArrayLike | None = None,
    compiled: bool = True,
) -> Replay:
    """Replay ``detector`` over ``runs`` at each threshold.

    Args:
        runs: Runs (read logs), or their :func:`replay_input` for ``detector``.
        detector: The detector's name (as in the run's diagnosis).
        factors: Thresholds as factors of each run's calibrated threshold, > 0;
            default ``[1.0]``, the calibrated one.
        thresholds: Thresholds as values of the statistic, > 0 (instead of ``factors``).
        compiled: Run the detector's compiled kernels where it has them
            (:meth:`fdi.detect.BatchDetector.use_compiled`; the GLR's whole pass is one
            kernel); ``False`` runs the numpy reference. Both give the same events.

    Raises:
        ConfigError: If both ``factors`` and ``thresholds`` are given, or a value is
            not finite and > 0.
    """
    if factors is not None and thresholds is not None:
        raise ConfigError("give factors or thresholds, not both", key="thresholds")
    given = np.atleast_1d(
        np.asarray(
            thresholds if thresholds is not None else (factors if factors is not None else [1.0])
        )
    )
    values = given.astype(np.float64).ravel()
    key = "thresholds" if thresholds is not None else "factors"
    if values.size == 0 or not np.all(np.isfinite(values) & (values > 0)):
        raise ConfigError(f"must be finite and > 0, got {given.tolist()}", key=key)
    inputs = [r if isinstance(r, ReplayInput) else replay_input(r, detector) for r in runs]
    n_t, n_b = values.size, len(inputs)
    events: list[list[tuple[DetectionEvent, ...]]] = [[()] * n_b for _ in range(n_t)]
    channels = max((r.x.shape[1] for r in inputs), default=0)
    limits = np.full((n_t, n_b, channels), np.nan)
    groups: dict[str, list[int]] = {}
    for b, inp in enumerate(inputs):
        key = inp.key or f"{id(inp.calibration)}|{inp.joints}|{inp.dt!r}|{inp.warmup}"
        groups.setdefault(f"{key}|{inp.min_separation!r}", []).append(b)
    for rows in groups.values():
        first = inputs[rows[0]]
        n = max(inputs[b].n_steps for b in rows)
        c = first.x.shape[1]
        per_pass = max(1, min(PASS_CHANNELS, PASS_ELEMENTS // max(n, 1)) // c)
        for start in range(0, len(rows), per_pass):
            part = rows[start : start + per_pass]
            n_part = max(inputs[b].n_steps for b in part)
            t = np.arange(first.warmup, max(first.warmup, n_part), dtype=np.float64) * first.dt
            x: NDArray[np.float64] | None = None  # the stacked series, for a pass with a trace
            for i, v in enumerate(values):
                det = _detector(first, v if thresholds is not None else None, v)
                det.use_compiled(compiled)
                if t.size == 0:  # every run ends within the warm-up: nothing watched
                    det.reset(1, c)
                    onsets, threshold = Onsets.none(), det.threshold
                elif det.compiled and det.has_onset_kernel:  # the onsets in one kernel
                    onsets = det.onsets_compiled(
                        [inputs[b].x for b in part],
                        t,
                        start=first.warmup,
                        min_separation=first.min_separation,
                    )
                    threshold = det.threshold
                else:
                    if x is None:
                        x = stack_inputs([inputs[b] for b in part])[first.warmup :]
                    trace = det.run(x, t)
                    onsets = _trace_onsets(trace, t, first.min_separation)
                    threshold = trace.threshold
                limits[i, part, : threshold.shape[0]] = threshold
                found = _events_by_run(
                    onsets,
                    t,
                    threshold,
                    det.name,
                    joints=first.joints,
                    channels=first.channels,
                )
                for j, run_events in found.items():
                    end = inputs[part[j]].n_steps * first.dt
                    events[i][part[j]] = tuple(e for e in run_events if e.time < end)
    hours = np.array([max(0, r.n_steps - r.warmup) * r.dt / 3600.0 for r in inputs])
    return Replay(
        detector=detector,
        runs=tuple(r.run for r in inputs),
        factors=np.full(n_t, np.nan) if thresholds is not None else values,
        thresholds=limits,
        events=tuple(tuple(per_run) for per_run in events),
        hours=hours,
        joint_names=tuple(r.joint_names for r in inputs),
    )


def replay_diagnosis(run: Run) -> tuple[Detections, list[IsolationEvent]]:
    """The run's diagnosis replayed from its log on the loop's step (module docstring).

    The diagnosis settings, sensor noise and model come from the scenario the run
    recorded (``run.metadata["scenario"]``: the nominal robot, or the model file it
    ran on), each detector's calibration from ``run.metadata["diagnosis"]``.

    Raises:
        LogFormatError: If the run records no diagnosis or scenario, lacks a series
            the diagnosis reads, or re-based (its observers were corrected online; a
            run with ``diagnosis.rebase`` on that never re-based replays).
    """
    from fdi.detect.calibration_set import CalibrationSet
    from fdi.monitor.watch import watch_series
    from fdi.monitor.wiring import CONSISTENCY
    from fdi.observers.registry import OBSERVERS
    from fdi.observers.sensor_model import SensorNoise
    from fdi.robot_of_run import run_robot
    from fdi.scenario import Integrator, Scenario
    from fdi.sim.prepare import load_model

    diag = run.metadata.get("diagnosis") or {}
    if not diag.get("detectors") or "scenario" not in run.metadata:
        raise LogFormatError(f"run {run.name!r} records no diagnosis to replay")
    scenario = Scenario.from_dict(run.metadata["scenario"], source=f"run {run.name!r}")
    spec = scenario.diagnosis
    rebased = [e for e in run.events if e.kind == "rebase"]
    if rebased:
        raise LogFormatError(
            f"run {run.name!r} re-based its observers online at {rebased[0].time:.3f} s "
            "(diagnosis.rebase); its diagnosis does not replay from the log"
        )
    nominal = run_robot(run)
    model = nominal
    if spec.model not in ("nominal", "identified"):
        model = load_model(spec.model, nominal, source=f"run {run.name!r}").to_robot(nominal)
    dt = float(run.metadata.get("dt", scenario.dt))
    detectors = {}
    for name, settings in diag["detectors"].items():
        detectors[name] = Calibration.from_dict(settings["calibration"], source=f"run {run.name!r}")
    calibration = CalibrationSet(
        robot=nominal.name, dt=dt, nv=nominal.nv, fingerprint="", detectors=detectors
    )
    names = [out.name for o in spec.observers for out in OBSERVERS.get(o).outputs]
    series = {}
    for name in (*names, CONSISTENCY.name):
        a = getattr(run, name, None) if hasattr(run, name) else run.observed.get(name)
        if a is None:
            raise LogFormatError(f"run {run.name!r} has no series {name!r} to replay")
        series[name] = np.asarray(a, dtype=np.float64)
    tau = run.tau_meas if run.tau_meas is not None else run.tau_cmd
    euler = scenario.plant.integrator is Integrator.SEMI_IMPLICIT_EULER
    return watch_series(
        series,
        q=np.asarray(run.q_meas, dtype=np.float64),
        v=np.asarray(run.v_meas, dtype=np.float64),
        tau=np.asarray(tau, dtype=np.float64),
        calibration=calibration,
        spec=spec,
        model=model,
        noise=SensorNoise.from_spec(scenario.sensors),
        dt=dt,
        start=_warmup(run, diag, dt),
        velocity_weight=1.0 if euler else 0.5,
        bridge=False,
        validity=True,  # only a sensor fault loses a sample, and the loop checks those
    )


def diagnosis_events(
    detections: Iterable[DetectionEvent],
    isolations: Iterable[IsolationEvent],
    joint_names: Sequence[str],
) -> list[Event]:
    """The run log's ``detection`` and ``isolation`` events of a diagnosis, in time order.

    Args:
        detections: The detectors' onset events.
        isolations: The isolator's events.
        joint_names: The robot's joint names, in joint-space order (the events' joints).
    """
    events = [d.to_event(joint_names) for d in detections]
    events += [i.to_event(joint_names) for i in isolations]
    events.sort(key=lambda e: e.time)
    return events


def online_detections(run: Run, detector: str) -> list[Event]:
    """The run's online ``detection`` events of ``detector``, as logged (for comparison)."""
    return [e for e in run.events if e.kind == "detection" and e.detector == detector]


# -- helpers -------------------------------------------------------------------------------
def _trace_onsets(trace: DetectorTrace, t: NDArray[np.float64], min_separation: float) -> Onsets:
    """The onsets of each run of ``trace (n, B, c)``, by run, then time, then channel.

    An onset as :func:`~fdi.detect.events.alarm_onsets` finds it, from the alarm
    samples alone: an alarm at ``k`` whose channel's previous alarm ``k'`` (if any)
    is not ``k - 1`` and lies ``t_k - t_k' >= min_separation`` before it.
    """
    n, _, c = trace.alarms.shape
    ks, cols = np.nonzero(trace.alarms.reshape(n, -1))  # by time, then channel
    order = np.argsort(cols, kind="stable")  # by channel, then time
    ks, cols = ks[order], cols[order]
    new = np.ones(ks.size, dtype=bool)
    new[1:] = cols[1:] != cols[:-1]
    prev = np.roll(ks, 1)
    onset = new | ((ks - prev != 1) & (t[ks] - t[prev] >= min_separation))
    ks, cols = ks[onset], cols[onset]
    bs, js = np.divmod(cols, c)
    order = np.lexsort((js, ks, bs))  # by run, then time, then channel
    ks, bs, js = ks[order], bs[order], js[order]
    return Onsets(bs, ks, js, trace.statistic[ks, bs, js])


def _events_by_run(
    onsets: Onsets,
    t: NDArray[np.float64],
    threshold: NDArray[np.float64],
    name: str,
    *,
    joints: tuple[int, ...],
    channels: tuple[str, ...] = (),
) -> dict[int, list[DetectionEvent]]:
    """The onset events of each run that alarms, by run index.

    The events are those :func:`~fdi.detect.events.alarm_events` makes for one
    run: in time order, ties by channel.
    """
    c = len(joints)
    times = t[onsets.sample].tolist()
    stat = onsets.statistic.tolist()
    thr = np.broadcast_to(np.asarray(threshold, dtype=np.float64), (c,)).tolist()
    out: dict[int, list[DetectionEvent]] = {}
    runs, cols = onsets.run.tolist(), onsets.channel.tolist()
    for k, b, j in zip(range(len(times)), runs, cols, strict=True):
        event = DetectionEvent(
            time=float(times[k]),
            joint=int(joints[j]),
            statistic=float(stat[k]),
            threshold=float(thr[j]),
            detector=name,
            channel=channels[j] if channels else "",
        )
        out.setdefault(b, []).append(event)
    return out


def _detector(inp: ReplayInput, value: float | None, factor: float) -> BatchDetector:
    """The calibrated detector, its threshold set to ``value`` or scaled by ``factor``."""
    cal = inp.calibration
    if value is None and factor == 1.0:
        return cal.make_detector(name=inp.detector)  # as online, bit for bit
    base = cal.make_detector(name=inp.detector)
    base.reset(1, inp.x.shape[1])
    h = np.asarray(base.threshold, dtype=np.float64)
    target = h * factor if value is None else np.full_like(h, value)
    if not hasattr(cal.detector, "threshold"):
        raise ConfigError(
            f"detector {inp.detector!r}: its configuration has no threshold to replay at",
            key="threshold",
        )
    if np.all(target == target[0]):
        setting: Any = float(target[0])
    else:  # a per-channel threshold, where the configuration takes one
        setting = tuple(float(v) for v in target)
    config = dataclasses.replace(cal.detector, threshold=setting)
    return dataclasses.replace(cal, detector=config).make_detector(name=inp.detector)


def _warmup(run: Run, diag: dict[str, Any], dt: float) -> int:
    if "warmup_steps" in diag:
        return int(diag["warmup_steps"])
    gain = diag.get("momentum_gain")  # five observer time constants, as the loop waits
    if gain is None:
        raise LogFormatError(f"run {run.name!r} records neither warm-up nor observer gain")
    return int(math.ceil(5.0 / float(gain) / dt))


def _min_separation(run: Run, diag: dict[str, Any]) -> float:
    if "min_separation" in diag:
        return float(diag["min_separation"])
    scenario = run.metadata.get("scenario") or {}
    return float((scenario.get("diagnosis") or {}).get("min_separation", 0.05))
