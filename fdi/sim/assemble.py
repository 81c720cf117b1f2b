"""One :class:`Run` out of a batch: its slice of the series, events, metadata and metrics."""

from __future__ import annotations

import dataclasses
import functools
import warnings
from typing import TYPE_CHECKING, Any

import numpy as np

from fdi._config import plain_copy, to_dict
from fdi._version import __version__
from fdi.analysis.alarm_state import in_alarm
from fdi.analysis.effort import effort_guard, effort_warning, fault_free_steps
from fdi.analysis.metrics import tracking_metrics
from fdi.analysis.scoring import REBASE_EVENT, detector_metrics, diagnosis_metrics
from fdi.analysis.settling import normalised_residuals
from fdi.detect.calibration_set import CalibrationSet
from fdi.faults.parse import format_fault
from fdi.faults.registry import fault_codes
from fdi.faults.validate import ResolvedFault
from fdi.io import git_revision
from fdi.kinematics import Planar2R
from fdi.monitor.pipeline import BatchDiagnosis
from fdi.monitor.spec import VALIDITY, DiagnosisSpec
from fdi.monitor.wiring import warmup_steps
from fdi.records import NO_JOINT, Event, Run, joint_name
from fdi.robot import Robot
from fdi.scenario import Scenario
from fdi.sim.disturbances import disturbance_events
from fdi.sim.loop import BatchResult
from fdi.sim.prepare import Prepared
from fdi.sim.sections import SectionsKey
from fdi.sim.torque_sensing import scenario_sensing

if TYPE_CHECKING:
    from fdi.sim.fitted import Fitted

__all__ = ["make_run"]

#: The attributes of :class:`Run` proper; other diagnosis series go to ``Run.observed``.
_RUN_FIELDS = frozenset(f.name for f in dataclasses.fields(Run))


@functools.lru_cache(maxsize=16)
def _planar(robot: Robot) -> Planar2R | None:
    return Planar2R.of(robot)


def _ee_positions(robot: Robot, q: np.ndarray) -> np.ndarray:
    """End-effector positions ``(n, 3)`` of joint positions ``(n, nv)``.

    A planar 2R uses its closed-form kinematics over the whole series at once;
    other arms take one Pinocchio forward-kinematics call per sample.
    """
    if q.shape[0] == 0:
        return np.zeros((0, 3))
    planar = _planar(robot)
    if planar is not None:
        return np.asarray(planar.fk(q))
    return robot.end_effector_position(q)


def _fault_events(
    faults: tuple[ResolvedFault, ...], duration: float, names: tuple[str, ...]
) -> list[Event]:
    events = []
    for f in faults:
        if f.key.startswith("disturbances"):
            continue  # reported as disturbance events
        joint = None if f.joint is None else names[f.joint]
        size = 0.0 if f.spec.size is None else float(f.spec.size)
        text, kind = format_fault(f.spec), f.spec.type
        events.append(Event(float(f.spec.t), "fault_onset", joint, size, text, channel=kind))
        if f.spec.duration is not None and f.spec.t + f.spec.duration < duration:
            end = float(f.spec.t + f.spec.duration)
            events.append(Event(end, "fault_end", joint, size, text, channel=kind))
    return events


def make_run(p: Prepared, nominal: Robot, result: BatchResult, row: int) -> Run:
    """Cut row ``row`` out of a batch's result and attach events, metadata and metrics."""
    scenario, plan = p.scenario, p.plan
    diverged_at = int(result.diverged_at[row])
    n = scenario.n_steps if diverged_at < 0 else diverged_at
    arrays: dict[str, Any] = {
        name: result.row_series(a, row, n) for name, a in result.series.items()
    }
    t = np.arange(n) * scenario.dt
    t_end = n * scenario.dt
    names = nominal.joint_names
    events: list[Event] = list(plan.events) + disturbance_events(
        scenario.disturbances, scenario.duration, names
    )
    events += [e for e in _fault_events(p.faults, scenario.duration, names) if e.time < t_end]
    if result.v_hat is not None:  # the velocity estimate the controller read
        arrays["v_hat"] = result.row_series(result.v_hat, row, n)
    diag = result.diagnosis
    observed: dict[str, np.ndarray] = {}
    if diag is not None:  # the series its observers declare (fdi.observers.registry)
        for name in diag.logged:
            a = result.row_series(diag.outputs[name], row, n)
            if name in _RUN_FIELDS:
                arrays[name] = a
            else:
                observed[name] = a
    alarm_flags: dict[str, np.ndarray] = {}
    if diag is not None and p.calibration is not None:  # as the detectors raised them
        alarm_flags = {k: result.row_series(a, row, n) for k, a in diag.alarms.items()}
    if result.labels is not None and (diag is not None or p.faults):
        # a run's own faults or diagnosis decide, not its batch-mates': a fault-free run
        # logs the same with or without faulty runs beside it
        arrays["labels"] = result.row_series(result.labels, row, n)
    elif diag is not None:
        arrays["labels"] = np.zeros((n, nominal.nv), dtype=np.int8)
    status = "ok"
    if diverged_at >= 0:
        status = "diverged"
        events.append(
            Event(
                float(t[-1]) if n else 0.0,
                "diverged",
                None,
                0.0,
                "state left the divergence bounds; the run was stopped",
            )
        )
    detections = []
    if diag is not None and p.calibration is not None:
        detections = [d for d in diag.detections(row) if d.time < t_end]
        events += [d.to_event(names) for d in detections]
        events += [i.to_event(names) for i in diag.isolations[row] if i.time < t_end]
        events += [r.to_event(names) for r in diag.rebases[row] if r.time < t_end]
    events.sort(key=lambda e: e.time)
    run = Run(
        name=scenario.name,
        t=t,
        q_ref=np.ascontiguousarray(plan.q[:n]),
        v_ref=np.ascontiguousarray(plan.qd[:n]),
        a_ref=np.ascontiguousarray(plan.qdd[:n]),
        ee_pos=_ee_positions(nominal, arrays["q"]),
        ee_ref=np.ascontiguousarray(plan.x_nominal[:n]),
        events=events,
        status=status,
        observed=observed,
        alarm_flags=alarm_flags,
        metadata={
            "scenario": _scenario_table(scenario),
            "seed": scenario.seed,
            "package_version": __version__,
            "git_revision": git_revision(),
            "robot": nominal.name,
            "joint_names": list(nominal.joint_names),
            "dt": scenario.dt,
            "limits_relaxed": scenario.relax_limits,
            "limit_violations": [{**to_dict(v), "message": v.describe()} for v in plan.violations],
            "integrator": scenario.plant.integrator.value,
            # the true arm's drawn parameters (plain numbers per body and joint)
            "mismatch": {"ideal": True} if p.arm is None else p.arm.to_dict(),
            # what the observers read as the joint torque, and its arm's drawn constants
            "torque_sensing": _sensing_record(scenario, nominal.nv),
            "faults": [format_fault(f.spec) for f in p.faults if f.key.startswith("faults")],
            "fault_codes": fault_codes(),
        },
        **arrays,
    )
    if p.fitted is not None and p.fitted.diagnosed:  # what the observers and detectors ran on
        run.metadata["fit"] = _fit_record(p.fitted)
    if status == "diverged":
        run.metadata["diverged_at_s"] = float(t[-1]) if n else 0.0
    run.metrics = tracking_metrics(run) if n > 1 else {}
    if n > 1:  # the scenario's period and simulated time, not differences of sample times
        run.metrics.update(
            dt_s=scenario.dt, duration_s=scenario.duration if n == scenario.n_steps else t_end
        )
    if n > 1:
        # time at the effort limit and chatter there (fdi.analysis.effort): a loop held
        # by the clip tracks and never diverges, so it gets its own status and a warning
        judged = fault_free_steps(run.t, run.events)  # the loop, not what a fault does
        guard = effort_guard(run.tau_cmd, nominal.effort_max, scenario.dt, judged=judged)
        run.metrics["effort"] = guard
        if status == "ok" and guard["status"] != "ok":
            status = run.status = guard["status"]
            text = effort_warning(guard, run=scenario.name, joint_names=nominal.joint_names)
            warnings.warn(f"WARNING: {text}", RuntimeWarning, stacklevel=2)
    run.metrics["status"] = status
    if diag is not None and p.calibration is not None and n > 1:
        run.metrics.update(_diagnosis(p, diag, row, detections, run, t_end))
        assert p.calibration is not None
        # the same for every run of a calibration: built once, copied per run
        settings = _settings(_Same(p.calibration), p.diagnosis, p.scenario.dt)
        run.metadata["diagnosis"] = plain_copy(settings)
    return run


#: The scenario's fields in which the runs of a batch differ.
_PER_RUN = frozenset({"name", "seed"})


@functools.lru_cache(maxsize=4)
def _table(same: SectionsKey) -> dict[str, Any]:
    return same.scenario.to_dict()


def _scenario_table(scenario: Scenario) -> dict[str, Any]:
    """``scenario.to_dict()``, the table of the sections a batch shares built once."""
    out: dict[str, Any] = plain_copy(_table(SectionsKey(scenario, _PER_RUN)))
    out["name"], out["seed"] = scenario.name, scenario.seed  # their own, in their place
    return out


def _fit_record(fitted: Fitted) -> dict[str, Any]:
    """The run's fit: fingerprint, Kalman intensity and provenance, as plain values."""
    q_d = fitted.intensity
    return {
        "fingerprint": fitted.fingerprint,
        "intensity": list(q_d) if isinstance(q_d, tuple) else q_d,
        "provenance": plain_copy(dict(fitted.provenance)),
    }


def _sensing_record(scenario: Scenario, nv: int) -> dict[str, Any]:
    """The run's torque measurement as plain numbers (``{"kind": "command"}`` when none)."""
    draw = scenario_sensing(scenario, nv)
    return {"kind": "command"} if draw is None else draw.to_dict()


class _Same:
    """An object as a cache key by identity (the key keeps it alive)."""

    __slots__ = ("obj",)

    def __init__(self, obj: Any) -> None:
        self.obj = obj

    def __hash__(self) -> int:
        return id(self.obj)

    def __eq__(self, other: object) -> bool:
        return isinstance(other, _Same) and other.obj is self.obj


@functools.lru_cache(maxsize=4)
def _settings(calibration: _Same, spec: DiagnosisSpec, dt: float) -> dict[str, Any]:
    """The run's detectors as calibrated: threshold, and input offset and scale per channel.

    Residual detectors have ``2 nv`` channels (momentum residual in N·m, then the
    kinematic consistency residual in rad/s, per joint); ``chi2`` one (the NIS summed
    over ``chi2_window`` samples): what each watches, and its statistic's name and
    unit, come from the detector table. A detector alarms when its statistic on
    ``z = (x - offset) / scale`` exceeds the threshold.
    """
    cal_set: CalibrationSet = calibration.obj
    detectors = cal_set.run_settings(spec.detector_names)
    return {
        "primary": spec.primary,
        "momentum_gain": spec.momentum_gain,
        "chi2_window": spec.chi2_window,
        "min_separation": spec.min_separation,
        "warmup_steps": warmup_steps(spec, dt),
        "calibration": cal_set.fingerprint,
        "detectors": detectors,
    }


def _diagnosis(
    p: Prepared, diag: BatchDiagnosis, row: int, detections: list[Any], run: Run, t_end: float
) -> dict[str, Any]:
    """``diagnosis`` (per fault), ``false_alarms``, ``late_alarms``, ``detectors`` of a run."""
    spec = p.diagnosis
    settings = _settings(_Same(p.calibration), spec, p.scenario.dt)  # as the log records it
    kwargs: dict[str, Any] = dict(
        t=run.t,
        dt=p.scenario.dt,
        duration=t_end,
        grace=spec.grace,
        short_window=spec.isolation_delay,
        rebases=[float(e.time) for e in run.events if e.kind == REBASE_EVENT],
        settle_z=normalised_residuals(run.residual, run.consistency, settings),
        joint_names=run.joint_names,
    )
    # an isolation in which nothing stood out names no class: it isolates nothing
    isolations = [i for i in diag.isolations[row] if i.time < t_end and i.fault_class is not None]
    decisive = [d for d in detections if d.detector in (spec.primary, VALIDITY)]
    main = diagnosis_metrics(
        p.faults,
        decisive,
        isolations,
        ee_error=run.ee_error,
        in_alarm=in_alarm(run, spec.primary),
        **kwargs,
    )
    per: dict[str, Any] = {}
    scores = detector_metrics(p.faults, detections, (*spec.detector_names, VALIDITY), **kwargs)
    for name, m in scores.items():
        per[name] = {
            "detected": [e["detected"] for e in m["diagnosis"]],
            "delay": [e["delay"] for e in m["diagnosis"]],
            "false_alarms": m["false_alarms"]["count"],
        }
    out: dict[str, Any] = {}
    if spec.rebase.enabled:
        out.update(_rebase_metrics(diag.rebases[row], t_end, run.joint_names))
    return {
        **out,
        "detector": spec.primary,
        "diagnosis": main["diagnosis"],
        "false_alarms": main["false_alarms"],
        "late_alarms": main["late_alarms"],
        "blind_s": main["blind_s"],
        "detectors": per,
    }


def _rebase_metrics(rebases: list[Any], t_end: float, names: tuple[str, ...]) -> dict[str, Any]:
    """``rebases``: each re-base's time, detection, joint, class, estimate and unit.

    ``joint`` is the URDF name, ``"none"`` for a payload (no single joint).

    The blind time is the scoring's ``blind_s`` (:mod:`fdi.analysis.scoring`).
    """
    done = [r for r in rebases if r.time < t_end]
    return {
        "rebases": [
            {
                "time": r.time,
                "detection_time": r.detection_time,
                "joint": joint_name(names, r.joint) or NO_JOINT,
                "class": r.fault_class.value,
                "estimate": r.estimate,
                "unit": r.unit,
                **({} if r.coulomb is None else {"coulomb": r.coulomb}),
            }
            for r in done
        ]
    }
