"""Fault-free runs of a scenario's training motions: a fitted normalisation and calibration.

:func:`training_motions` derives the motions of ``[diagnosis.training]``
(:mod:`fdi.monitor.training_spec`) from the scenario, for any arm: the task, the
task at another rate, the task's path from rest to rest, and the identification's
excitation. :func:`training_outputs` runs ``training.runs`` fault-free copies of
each (the scenario's physical arm, controller and sensors; the observers on the
fit's model and Kalman intensity; no normalisation), one batch per motion.
On those runs :func:`fit_motion_normalisation` fits the coefficients of a
``"motion"`` normalisation given without them
(:func:`fdi.monitor.normalise.fit_normalisation`, on the residual and measured
velocity after the observer warm-up), and :func:`calibrate_training` calibrates the
detectors on the union of every motion's runs (``calibration_motions =
"training"``), their residual normalised as the loop normalises it
(:func:`fdi.monitor.normalise.motion_scale_series`).

The copies' seeds come from the fit's record (:func:`training_fingerprint`) and
the motion (``SeedSequence([fingerprint, tag, motion index])``), not from the
scenario's seed: every seed of a scenario gets the same coefficients and thresholds.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

import numpy as np

from fdi.detect.calibration_set import CalibrationSet
from fdi.errors import ConfigError, LimitViolation, ShortDataError, UnreachableTarget
from fdi.monitor.normalise import NormalisationSpec, fit_normalisation, motion_scale_series
from fdi.monitor.spec import DiagnosisSpec
from fdi.monitor.training_spec import TRAINING_MOTIONS
from fdi.monitor.wiring import calibrate_series, warmup_steps
from fdi.scenario import Scenario, TimingKind
from fdi.sim.calibration import fingerprint, fitting_durations, sensor_model
from fdi.sim.calibration_context import calibration_context
from fdi.sim.execute import run_group
from fdi.sim.fitted import Fitted, fit_fingerprint
from fdi.sim.identification import excitation_for, excitation_plan, excitation_spec
from fdi.sim.plan import PlannedReference, plan_reference
from fdi.sim.prepare import RobotCache, prepare

__all__ = [
    "REST_RAMP_S",
    "TrainingMotion",
    "TrainingRuns",
    "calibrate_training",
    "fit_on_training",
    "fit_motion_normalisation",
    "pooled",
    "provenance",
    "training_fingerprint",
    "training_motions",
    "training_outputs",
    "training_seeds",
]

#: Time the rest-to-rest motion takes to reach its speed, s: ``a_max = v / REST_RAMP_S``.
REST_RAMP_S = 0.25
#: Time its acceleration takes to build up, s: ``j_max = a_max / REST_JERK_S``.
REST_JERK_S = 0.1
#: Times the rest-to-rest speed is lowered by 0.8 while its reference leaves a limit.
REST_SLOWDOWNS = 5
_TAG = 0x7EA1


@dataclass(frozen=True)
class TrainingMotion:
    """One training motion: the copies' scenario, or a joint reference they track instead.

    Attributes:
        name: Its name in :data:`~fdi.monitor.training_spec.TRAINING_MOTIONS`.
        scenario: The scenario its copies run (the task's, another trajectory).
        plan: A joint reference the copies track instead of the trajectory (the
            excitation), or ``None``.
        description: What it is, in words.
    """

    name: str
    scenario: Scenario
    plan: PlannedReference | None = None
    description: str = ""


@dataclass(frozen=True)
class TrainingRuns:
    """The fault-free outputs of one training motion's copies.

    Attributes:
        motion: The motion.
        series: Diagnosis output name -> ``(n, B, nv)`` or ``(n, B)`` over the copies
            that did not diverge, plus ``"v_meas"``, the measured velocity.
        seeds: The copies' noise seeds (all of them).
        ok: How many copies did not diverge.
    """

    motion: TrainingMotion
    series: Mapping[str, np.ndarray]
    seeds: tuple[int, ...]
    ok: int


def training_fingerprint(record: Mapping[str, Any]) -> str:
    """The hash the training copies' seeds come from.

    The fit's record without ``diagnosis.calibration_motions`` and a saved
    calibration's content: a calibration on the task or on the training motions, and
    a scenario naming the set either fitted, get the same training runs and so the
    same normalisation (which a saved set is checked against).
    """
    diag = {
        k: v for k, v in dict(record.get("diagnosis", {})).items() if k != "calibration_motions"
    }
    rest = {k: v for k, v in record.items() if k != "calibration_file"}
    return fit_fingerprint({**rest, "diagnosis": diag})


def training_seeds(fp: str, motion: str, runs: int) -> np.ndarray:
    """Noise seeds of ``runs`` copies of training motion ``motion`` of the fit ``fp``."""
    index = TRAINING_MOTIONS.index(motion)
    return np.random.SeedSequence([int(fp, 16) % 2**32, _TAG, index]).generate_state(runs)


def training_motions(scenario: Scenario, robots: RobotCache) -> dict[str, TrainingMotion]:
    """The motions ``scenario.diagnosis.training.motions`` names, derived from the scenario.

    Raises:
        ConfigError: A motion that cannot be derived (a limit the task at another rate
            leaves, naming the motion and the ``[diagnosis.training]`` key).
    """
    spec = scenario.diagnosis.training
    traj = scenario.trajectory
    out: dict[str, TrainingMotion] = {}
    for name in spec.motions:
        if name == "task":
            out[name] = TrainingMotion(name, scenario, description="the task")
        elif name == "speed":
            f = spec.speed
            if traj.timing is TimingKind.NATIVE:
                fast = dataclasses.replace(traj, omega=f * float(traj.omega or 0.0))
            else:  # a time scaling t -> f t of the profile
                fast = dataclasses.replace(
                    traj,
                    v_max=f * float(traj.v_max or 0.0),
                    a_max=f**2 * float(traj.a_max or 0.0),
                    j_max=None if traj.j_max is None else f**3 * traj.j_max,
                )
            out[name] = TrainingMotion(
                name, scenario.replace(trajectory=fast), description=f"the task at {f:g}x its rate"
            )
        elif name == "rest_to_rest":
            out[name] = _rest_to_rest(scenario, robots)
        else:  # excitation
            nominal = robots(scenario.robot, options=scenario.robot_options)
            ident = scenario.diagnosis.identification
            design = excitation_for(scenario, nominal, excitation_spec(ident), ident)
            plan = excitation_plan(design, nominal, scenario.dt, scenario.duration)
            out[name] = TrainingMotion(
                name, scenario, plan, description="the identification's Fourier excitation"
            )
    for name, m in out.items():  # a derived motion the planner refuses: name it
        if m.plan is None and m.scenario is not scenario:
            try:
                plan_reference(m.scenario, robots(scenario.robot, options=scenario.robot_options))
            except (ConfigError, LimitViolation, UnreachableTarget) as e:
                raise ConfigError(
                    f"training motion {name!r} ({m.description}) cannot be planned: {e}; "
                    "leave it out of motions",
                    key="diagnosis.training.motions",
                    source=scenario.name,
                ) from e
    return out


def _rest_to_rest(scenario: Scenario, robots: RobotCache) -> TrainingMotion:
    """The task's path from rest to rest at its mean path speed, slowed until it plans.

    The speed is taken 0.8 times lower (at most :data:`REST_SLOWDOWNS` times) while
    the planned reference leaves a joint limit: the path speed is constant where the
    task's native timing varies it, so a joint can move faster than in the task.
    """
    nominal = robots(scenario.robot, options=scenario.robot_options)
    v = _mean_path_speed(scenario, robots)
    for i in range(REST_SLOWDOWNS + 1):
        a = v / REST_RAMP_S
        rest = dataclasses.replace(
            scenario.trajectory,
            timing=TimingKind.SCURVE,
            omega=None,
            v_max=v,
            a_max=a,
            j_max=a / REST_JERK_S,
        )
        moved = scenario.replace(trajectory=rest)
        try:
            plan_reference(moved, nominal)
        except LimitViolation:
            if i == REST_SLOWDOWNS:
                raise
            v *= 0.8
            continue
        break
    what = f"the task's path once from rest to rest (S-curve, {v:.3g} m/s)"
    return TrainingMotion("rest_to_rest", moved, description=what)


def _mean_path_speed(scenario: Scenario, robots: RobotCache) -> float:
    """The task's mean end-effector path speed over the run, m/s."""
    nominal = robots(scenario.robot, options=scenario.robot_options)
    x = plan_reference(scenario, nominal).x_nominal
    speed = float(np.mean(np.linalg.norm(np.diff(x, axis=0), axis=1)) / scenario.dt)
    if not speed > 0:
        raise ConfigError(
            "the task does not move: no rest-to-rest training motion; leave "
            "'rest_to_rest' out of motions",
            key="diagnosis.training.motions",
            source=scenario.name,
        )
    return speed


def training_outputs(
    scenario: Scenario,
    robots: RobotCache,
    observers: Fitted,
    fp: str,
    *,
    duration: float | None = None,
) -> list[TrainingRuns]:
    """Run ``training.runs`` fault-free copies of each training motion (one batch each).

    Args:
        scenario: The scenario (its model a file or ``"nominal"``, its intensity a number).
        robots: Robot cache.
        observers: The fit's model and Kalman intensity the copies' observers run on.
        fp: The fit's fingerprint (the copies' seeds).
        duration: Length of the copies, s (default the scenario's).

    Raises:
        ConfigError: If every copy of a motion diverged.
    """
    spec = scenario.diagnosis
    runs = spec.training.runs
    length = scenario.duration if duration is None else duration
    diag = dataclasses.replace(
        spec, enabled=True, calibration="", normalisation=NormalisationSpec()
    )
    observers = dataclasses.replace(observers, calibration=None, normalisation=None)
    out = []
    for name, motion in training_motions(scenario.replace(duration=length), robots).items():
        seeds = training_seeds(fp, name, runs)
        base = motion.scenario.pin_arm().replace(
            duration=length, faults=(), disturbances=(), diagnosis=diag
        )
        rows = [
            base.replace(name=f"{scenario.name}-training-{name}-{i}", seed=int(s))
            for i, s in enumerate(seeds)
        ]
        prepared = prepare(rows, robots, fits=lambda _: observers)
        if motion.plan is not None:
            for p in prepared:
                p.plan = motion.plan
        result = run_group(prepared, robots)
        ok = result.diverged_at < 0
        if result.diagnosis is None or not ok.any():
            raise ConfigError(
                f"every fault-free run of training motion {name!r} ({motion.description}) "
                "diverged; leave it out of diagnosis.training.motions",
                key="diagnosis.training.motions",
                source=scenario.name,
            )
        series = {k: a[:, ok] for k, a in result.diagnosis.outputs.items()}
        series["v_meas"] = result.series["v_meas"][:, ok]
        out.append(TrainingRuns(motion, series, tuple(int(s) for s in seeds), int(ok.sum())))
    return out


def fit_motion_normalisation(
    spec: DiagnosisSpec, runs: list[TrainingRuns], dt: float
) -> NormalisationSpec:
    """``c_v``, ``c_a`` fitted on every training run's residual and measured velocity."""
    residuals, velocities = [], []
    for tr in runs:
        r, v = tr.series["residual"], tr.series["v_meas"]
        for b in range(r.shape[1]):
            residuals.append(r[:, b])
            velocities.append(v[:, b])
    return fit_normalisation(
        residuals,
        velocities,
        dt=dt,
        kdt=spec.momentum_gain * dt,
        skip=warmup_steps(spec, dt),
    )


def pooled(runs: list[TrainingRuns], spec: DiagnosisSpec, dt: float) -> dict[str, np.ndarray]:
    """The union of every motion's runs, ``(n, sum B, ...)``, its residual normalised by ``spec``.

    Raises:
        ConfigError: No runs, or motions whose series differ in length or outputs.
    """
    if not runs:
        raise ConfigError("no training runs to pool", key="diagnosis.training.motions")
    names = set(runs[0].series)
    n = runs[0].series["residual"].shape[0]
    for tr in runs:
        if set(tr.series) != names or tr.series["residual"].shape[0] != n:
            raise ConfigError(
                f"training motion {tr.motion.name!r} has other outputs or length than "
                f"{runs[0].motion.name!r}",
                key="diagnosis.training.motions",
            )
    out = {k: np.concatenate([tr.series[k] for tr in runs], axis=1) for k in names}
    norm = spec.normalisation
    if norm.active:  # r <- r / s(t), as the loop normalises it
        kdt = spec.momentum_gain * dt
        out["residual"] = out["residual"] / motion_scale_series(norm, out["v_meas"], dt=dt, kdt=kdt)
    return out


def calibrate_training(
    scenario: Scenario,
    robots: RobotCache,
    observers: Fitted,
    fp: str,
    first: list[TrainingRuns],
) -> tuple[CalibrationSet, list[TrainingRuns]]:
    """Calibrate the detectors on the union of the training motions' copies.

    ``first`` are the copies of the scenario's length; when a detector finds too
    little data there, longer copies are run (:func:`fitting_durations`).
    ``scenario.diagnosis.normalisation`` must hold its coefficients.

    Returns:
        The calibration set, and the runs it was fitted on.
    """
    spec = scenario.diagnosis
    nominal = robots(scenario.robot, options=scenario.robot_options)
    error: ShortDataError | None = None
    for i, length in enumerate(fitting_durations(scenario)):
        runs = (
            first if i == 0 else training_outputs(scenario, robots, observers, fp, duration=length)
        )
        what = ", ".join(f"{tr.ok} of {tr.motion.name}" for tr in runs)
        source = f"fault-free training runs of {scenario.name} ({what}; {length:g} s each)"
        try:
            cal = calibrate_series(
                spec,
                pooled(runs, spec, scenario.dt),
                dt=scenario.dt,
                robot=nominal.name,
                joint_names=tuple(nominal.joint_names),
                fingerprint=fingerprint(scenario),
                source=source,
                sensors=sensor_model(scenario),
            )
        except ShortDataError as e:
            error = e
            continue
        context = calibration_context(scenario, nominal.nv)
        return dataclasses.replace(cal, context=context), runs
    if error is None:  # fitting_durations is never empty
        raise RuntimeError("no fitting duration")
    raise ShortDataError(
        f"{error.detail} (on training copies of up to {length:g} s each)",
        key=error.key,
        source=error.source,
    ) from error


def provenance(runs: list[TrainingRuns], dt: float) -> dict[str, Any]:
    """Per motion: what it is, its copies' seeds and how many completed; their length, s."""
    return {
        "copy_s": runs[0].series["residual"].shape[0] * dt if runs else 0.0,
        "motions": {
            tr.motion.name: {
                "description": tr.motion.description,
                "seeds": list(tr.seeds),
                "ok": tr.ok,
            }
            for tr in runs
        },
    }


def fit_on_training(
    scenario: Scenario, robots: RobotCache, observers: Fitted, fp: str
) -> tuple[Scenario, NormalisationSpec | None, CalibrationSet | None, dict[str, Any]]:
    """The fit's training stages: the normalisation's coefficients, then the thresholds.

    Args:
        scenario: The scenario, its model a file or ``"nominal"`` and its intensity a number.
        robots: Robot cache.
        observers: The fit's model and Kalman intensity.
        fp: The fit's fingerprint (the copies' seeds).

    Returns:
        The scenario with the fitted normalisation (unchanged when it has its
        coefficients); the fitted normalisation or ``None``; the calibration set
        fitted on the training motions (``calibration_motions = "training"`` without a
        saved set) or ``None``; and the provenance of both.
    """
    spec = scenario.diagnosis
    on_training = spec.calibrates_on_training and not spec.calibration
    if not (spec.normalisation.to_fit or on_training):
        return scenario, None, None, {}
    runs = training_outputs(scenario, robots, observers, fp)
    prov: dict[str, Any] = {}
    norm = None
    if spec.normalisation.to_fit:
        norm = fit_motion_normalisation(spec, runs, scenario.dt)
        scenario = scenario.replace(diagnosis=dataclasses.replace(spec, normalisation=norm))
        prov["normalisation"] = {
            "source": "fitted",
            "velocity": list(norm.velocity),
            "acceleration": list(norm.acceleration),
            **provenance(runs, scenario.dt),
        }
    cal = None
    if on_training:
        cal, used = calibrate_training(scenario, robots, observers, fp, runs)
        prov["calibration"] = {"source": "fitted", "calibration_motions": "training"}
        prov["calibration"].update(provenance(used, scenario.dt))
    return scenario, norm, cal, prov
