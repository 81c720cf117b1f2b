"""Diagnose a recorded arm: the loop's observers, detectors and isolator on a rosbag2 recording.

::

    result = diagnose("run.bag", "ur5", nominal="healthy.bag")   # or nominal_until=60.0
    write_outputs(result, "out/")                                # diagnosis.mcap, events.csv

In order, on the recording's uniform grid (period ``dt = 1 / rate``):

1. the torque input: the measured effort (``effort`` of the joint states, a
   motor current times its torque constant), or the commanded effort when an
   effort source is given (``DiagnoseSettings.effort_topic``);
2. from the nominal data (a fault-free recording of the same arm, or the part
   of this one before ``nominal_until``): the sensor noise
   (:func:`estimate_noise`, unless given), the arm's inertias and friction
   (:func:`fdi.identify.identify` on up to ten seconds of the nominal data as
   runs, :func:`identification_runs`), and the
   detectors' thresholds (:func:`fdi.monitor.calibrate_series` on the
   observers' outputs over the nominal data, to ``false_alarms_per_hour``);
3. the observers over the recording on the identified model, as one batch of
   overlapping segments (:mod:`fdi.ros2.observe`: the one approximation, an
   observer state error below ``exp(-10)`` of its initial one at each cut);
4. every detector and the isolator over the stitched series, sample by sample
   on the loop's own diagnosis step (:mod:`fdi.monitor.watch`).

With ``nominal_until = T`` the observers run once over the whole recording;
the thresholds are fitted on the outputs before ``T`` and the detectors watch
from ``T`` on. Lost grid points are not alarms here (a recorder drops
messages; :attr:`Recording.counts` says how many): the observers hold across
them and the consistency residual is NaN there.
"""

from __future__ import annotations

import dataclasses
import os
import time
import warnings
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import cast

import numpy as np

from fdi._blas import one_blas_thread
from fdi.detect.calibration_set import CalibrationSet
from fdi.errors import ConfigError, RecordingError
from fdi.identify import IdentifiedModel, identify
from fdi.monitor.fitted import FittedDiagnosis
from fdi.monitor.pipeline import IsolationEvent
from fdi.monitor.spec import DiagnosisSpec
from fdi.monitor.watch import Detections, watch_series
from fdi.monitor.wiring import warmup_steps
from fdi.observers.sensor_model import SensorNoise
from fdi.records import NO_JOINT
from fdi.robot import Robot
from fdi.ros2.nominal import (
    calibrate_nominal,
    estimate_noise,
    identification_runs,
    recording_rows,
    torque_input,
)
from fdi.ros2.observe import hold_finite, observe
from fdi.ros2.read import read_recording
from fdi.ros2.recording import Recording

__all__ = ["DiagnoseSettings", "RecordingDiagnosis", "diagnose", "fit_nominal"]


@dataclass(frozen=True)
class DiagnoseSettings:
    """How a recording is read and diagnosed.

    Attributes:
        topic: The ``sensor_msgs/msg/JointState`` topic of the measured state.
        effort_topic: Commanded-effort topic, or None to use the measured effort
            (see :func:`fdi.ros2.read_recording` for the types).
        joint_map: Recorded joint name -> URDF joint name.
        torque_constants: URDF joint -> N·m/A, when the effort is a motor current.
        rate_hz: Grid rate, Hz (default the recording's median rate).
        diagnosis: Observers, detectors and their settings (a scenario's
            ``[diagnosis]`` table; its calibration and model keys are not used).
        noise: Sensor noise the observers assume; None estimates it from the
            nominal data (:func:`estimate_noise`).
        velocity_weight: ``w`` of the consistency residual (0.5, the trapezoid, for
            a physical arm; 1.0 for a simulated semi-implicit Euler plant).
        segments: Segments the observers run as (None: :func:`fdi.ros2.observe.segments_for`).
    """

    topic: str = "/joint_states"
    effort_topic: str | None = None
    joint_map: Mapping[str, str] = field(default_factory=dict)
    torque_constants: Mapping[str, float] | None = None
    rate_hz: float | None = None
    diagnosis: DiagnosisSpec = field(default_factory=DiagnosisSpec)
    noise: SensorNoise | None = None
    velocity_weight: float = 0.5
    segments: int | None = None

    def read(self, path: str | os.PathLike[str], robot: Robot) -> Recording:
        """Read ``path`` with these settings, the columns in ``robot``'s joint order."""
        return read_recording(
            Path(path),
            joints=robot.joint_names,
            topic=self.topic,
            effort_source=self.effort_topic,
            rate_hz=self.rate_hz,
            torque_constants=self.torque_constants,
            joint_map=self.joint_map,
        )


@dataclass
class RecordingDiagnosis:
    """The diagnosis of one recording.

    Attributes:
        recording: The recording diagnosed (on its grid).
        robot: The arm's nominal model.
        model: The model identified on the nominal data (``None``: a given fit on
            the nominal model).
        calibration: The detectors as calibrated on the nominal data.
        noise: The sensor noise the observers assumed.
        series: Observer outputs on the grid (residual, d_hat, d_std, nis, consistency).
        tau: The torque input ``(n, nv)``, N·m (held over lost points).
        detections: BatchDetector events, statistics and thresholds.
        isolations: Isolation results, in time order.
        watch_from: First grid point the detectors watch (the warm-up, or ``nominal_until``).
        nominal_source: What the thresholds were fitted on, in words.
        settings: The settings it ran with.
        seconds: Wall time of each stage, s.
        nominal_steps: Grid points ``[0, nominal_steps)`` of this recording declared
            fault-free and calibrated on (``nominal_until``); 0 with a nominal recording.
    """

    recording: Recording
    robot: Robot
    model: IdentifiedModel | None
    calibration: CalibrationSet
    noise: SensorNoise
    series: dict[str, np.ndarray]
    tau: np.ndarray
    detections: Detections
    isolations: list[IsolationEvent]
    watch_from: int
    nominal_source: str
    settings: DiagnoseSettings
    seconds: dict[str, float] = field(default_factory=dict)
    nominal_steps: int = 0

    def summary_lines(self) -> list[str]:
        """One line per event: time, detector, joint, and the class isolated from it.

        Isolations open on the primary detector's events; its lines name the result,
        that of the last attempt on the event's window (:mod:`fdi.isolate.retry`).
        """
        names, primary = self.robot.joint_names, self.settings.diagnosis.primary
        lines = []
        for e in self.detections.events:
            joint = names[e.joint - 1] if e.joint else NO_JOINT
            iso = next(
                (
                    i
                    for i in reversed(self.isolations)
                    if e.detector == primary and abs(i.detection_time - e.time) < 0.5 * self.dt
                ),
                None,
            )
            what = ""
            if iso is not None:
                cls = iso.fault_class.value if iso.fault_class is not None else "none"
                where = names[iso.joint - 1] if iso.joint else NO_JOINT
                low = ", low confidence" if iso.low_confidence else ""
                again = f", attempt {iso.attempt}" if iso.attempt > 1 else ""
                what = f"  -> {cls} on {where} ({iso.confidence:.2f}{low}{again})"
            lines.append(
                f"{e.time:10.3f} s  {e.detector:<9} {joint:<24} "
                f"{e.statistic:.4g} > {e.threshold:.4g}{what}"
            )
        return lines

    @property
    def dt(self) -> float:
        """Grid period, s."""
        return self.recording.dt


def _read(
    recording: Recording | str | os.PathLike[str], arm: Robot, cfg: DiagnoseSettings
) -> Recording:
    """The recording (read with ``cfg`` from a path) of ``arm``'s joints, with velocities."""
    r = recording if isinstance(recording, Recording) else cfg.read(recording, arm)
    if r.joints != arm.joint_names:
        raise RecordingError(
            f"recording {r.source}: joints {list(r.joints)}, robot {arm.name!r} "
            f"has {list(arm.joint_names)}"
        )
    if r.velocity_missing:
        raise RecordingError(
            f"topic {r.topic!r} carries no velocity; the observers need measured velocities"
        )
    return r


def _observe(
    r: Recording,
    tau: np.ndarray,
    spec: DiagnosisSpec,
    arm: Robot,
    model: IdentifiedModel | None,
    noise: SensorNoise,
    segments: int | None,
    velocity_weight: float,
) -> dict[str, np.ndarray]:
    """Stage 3 of :func:`diagnose`: the observers over ``r`` on ``model`` (``arm`` if None)."""
    return observe(
        r.q,
        r.v,
        tau,
        spec=spec,
        model=arm if model is None else model.to_robot(arm),
        noise=noise,
        dt=r.dt,
        friction=None if model is None else model.friction_function(),
        batch=segments,
        velocity_weight=velocity_weight,
    )


def _fit(
    healthy: Recording,
    arm: Robot,
    cfg: DiagnoseSettings,
    seconds: dict[str, float],
    *,
    observed: tuple[Recording, np.ndarray, int] | None = None,
    source: str | None = None,
) -> tuple[FittedDiagnosis, dict[str, np.ndarray]]:
    """Stage 2 of :func:`diagnose`: noise, model and thresholds from the nominal data.

    The thresholds are fitted on the observers' outputs over ``healthy``, or over
    the first ``stop`` points of ``observed = (recording, torque, stop)`` (the
    recording whose nominal part ``healthy`` is). Returns the fit and the
    observers' outputs it was calibrated on.
    """
    spec, src = cfg.diagnosis, source or healthy.source
    tau_h = torque_input(healthy)
    t0 = time.perf_counter()
    noise = cfg.noise or estimate_noise(healthy)
    model = identify(identification_runs(healthy, arm, tau_h), arm, v_s=None)
    seconds["identify"] = time.perf_counter() - t0
    rec, tau, stop = observed or (healthy, tau_h, healthy.n)
    t0 = time.perf_counter()
    series = _observe(rec, tau, spec, arm, model, noise, cfg.segments, cfg.velocity_weight)
    seconds["observe"] = seconds.get("observe", 0.0) + time.perf_counter() - t0
    t0 = time.perf_counter()
    calibration = calibrate_nominal(series, stop, spec, robot=arm, dt=rec.dt, source=src)
    seconds["calibrate"] = time.perf_counter() - t0
    fit = FittedDiagnosis(spec, arm, model, noise, calibration, rec.dt, cfg.velocity_weight, src)
    return fit, series


def fit_nominal(
    nominal: Recording | str | os.PathLike[str],
    robot: Robot | str | os.PathLike[str],
    *,
    settings: DiagnoseSettings | None = None,
) -> FittedDiagnosis:
    """Stage 2 of :func:`diagnose` alone: the diagnosis fitted on a nominal recording.

    Raises:
        ConfigError: Nominal data too short to calibrate on.
        RecordingError: A bag that does not read, a missing joint, no velocity or effort.
        IdentificationError: Nominal data that does not identify the arm.
    """
    cfg = settings or DiagnoseSettings()
    with one_blas_thread():
        arm = _load_robot(robot)
        return _fit(_read(nominal, arm, cfg), arm, cfg, {})[0]


def _load_robot(robot: Robot | str | os.PathLike[str]) -> Robot:
    return robot if isinstance(robot, Robot) else Robot.load(robot)


def _split(rec: Recording, until: float) -> int:
    """Grid points before ``until`` s (the nominal segment)."""
    t_end = float(rec.t[-1]) if rec.n else 0.0
    if not (np.isfinite(until) and 0.0 < until < t_end):
        raise ConfigError(
            f"must be a time inside the recording, 0 < T < {t_end:g} s (its length), got {until}",
            key="nominal_until",
        )
    return int(np.searchsorted(rec.t, until))


def diagnose(
    recording: Recording | str | os.PathLike[str],
    robot: Robot | str | os.PathLike[str],
    *,
    nominal: Recording | str | os.PathLike[str] | None = None,
    nominal_until: float | None = None,
    settings: DiagnoseSettings | None = None,
    fit: FittedDiagnosis | None = None,
) -> RecordingDiagnosis:
    """Diagnose a recording of ``robot`` (see the module docstring for the stages).

    Args:
        recording: The recording, or the path of its bag folder or ``.mcap`` file.
        robot: The arm: a :class:`~fdi.robot.Robot`, a robot name or a URDF path.
        nominal: A fault-free recording of the same arm (or its path).
        nominal_until: Or: the recording is fault-free before this time, s from its start.
        settings: Topics, joint map, torque constants, rate and the diagnosis settings.
        fit: Or: the diagnosis already fitted (:func:`fit_nominal`,
            :func:`fdi.monitor.fitted.fit_scenario`): stage 2 is skipped and its
            settings, model, noise and calibration are used, the detectors watching
            from the observers' warm-up.

    Raises:
        ConfigError: Neither or both of ``nominal`` and ``nominal_until``, a time
            outside the recording, or nominal data too short to calibrate on.
        RecordingError: A bag that does not read, a missing topic or joint, no
            velocity, or no effort to use as the torque input.
        RobotLoadError: An unknown robot or a bad URDF.
        IdentificationError: Nominal data that does not identify the arm.
    """
    cfg = settings or DiagnoseSettings()
    if fit is None and (nominal is None) == (nominal_until is None):
        raise ConfigError(
            "give fault-free data to calibrate on: a nominal recording (--nominal BAG) "
            "or the fault-free part of this one (--nominal-until T), one of them",
            key="nominal",
        )
    with one_blas_thread():
        seconds: dict[str, float] = {}
        t0 = time.perf_counter()
        arm = _load_robot(robot)
        rec = _read(recording, arm, cfg)
        nom = None if nominal is None or fit is not None else _read(nominal, arm, cfg)
        seconds["read"] = time.perf_counter() - t0
        tau = hold_finite(torque_input(rec))
        split, series = 0, None
        if fit is not None:
            if abs(rec.dt - fit.dt) > 1e-9 * fit.dt:
                raise RecordingError(
                    f"recording {rec.source}: its grid is {rec.rate_hz:g} Hz, the fit's "
                    f"{1.0 / fit.dt:g} Hz ({fit.source}); give the fit's rate (--rate)"
                )
            fitted = fit
        elif nom is None:  # the part before nominal_until is the nominal data
            until = cast(float, nominal_until)
            split = _split(rec, until)
            healthy = recording_rows(rec, slice(0, split))
            source = f"{rec.source} before {until:g} s"
            fitted, series = _fit(
                healthy, arm, cfg, seconds, observed=(rec, tau, split), source=source
            )
        else:
            if nom.stamp0_ns == rec.stamp0_ns and np.array_equal(nom.q, rec.q, equal_nan=True):
                warnings.warn(
                    f"the nominal recording {nom.source} holds the same samples as the "
                    f"diagnosed one {rec.source}: thresholds fitted on the data they judge "
                    "cannot raise an alarm there; give a fault-free recording of another "
                    "time, or --nominal-until T",
                    RuntimeWarning,
                    stacklevel=2,
                )
            if abs(nom.rate_hz - rec.rate_hz) > 1e-9 * rec.rate_hz:
                raise RecordingError(
                    f"the nominal recording's grid is {nom.rate_hz:g} Hz, this one's "
                    f"{rec.rate_hz:g} Hz; give both the same rate (--rate)"
                )
            fitted = _fit(nom, arm, cfg, seconds)[0]
        if series is None:
            t0 = time.perf_counter()
            f = fitted
            series = _observe(
                rec, tau, f.spec, f.robot, f.model, f.noise, cfg.segments, f.velocity_weight
            )
            seconds["observe"] = seconds.get("observe", 0.0) + time.perf_counter() - t0
        start = max(warmup_steps(fitted.spec, fitted.dt), split)
        t0 = time.perf_counter()
        detections, isolations = watch_series(
            series,
            q=rec.q,
            v=rec.v,
            tau=tau,
            calibration=fitted.calibration,
            spec=fitted.spec,
            model=fitted.diagnosis_model,
            noise=fitted.noise,
            dt=fitted.dt,
            start=start,
            velocity_weight=fitted.velocity_weight,
        )
        seconds["detect"] = time.perf_counter() - t0
    return RecordingDiagnosis(
        recording=rec,
        robot=arm,
        model=fitted.model,
        calibration=fitted.calibration,
        noise=fitted.noise,
        series=series,
        tau=tau,
        detections=detections,
        isolations=isolations,
        watch_from=start,
        nominal_source=fitted.source,
        settings=dataclasses.replace(
            cfg, diagnosis=fitted.spec, velocity_weight=fitted.velocity_weight
        ),
        seconds=seconds,
        nominal_steps=split,
    )
