"""Fault-free runs of a scenario's training motions: a fitted normalisation and calibration.

:func:`~fdi.sim.training_motions.training_motions` derives the motions of ``[diagnosis.training]``
(:mod:`fdi.monitor.training_spec`) from the scenario, for any arm: the task, the
task at another rate, the task's path from rest to rest, and the identification's
excitation. :func:`training_outputs` runs ``training.runs`` fault-free copies of
each (the scenario's physical arm, controller and sensors; the observers on the
fit's model and Kalman intensity; no normalisation), every motion's copies in one
batch.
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
from fdi.errors import ConfigError, ShortDataError
from fdi.monitor.normalise import NormalisationSpec, fit_normalisation, motion_scale_series
from fdi.monitor.spec import DiagnosisSpec
from fdi.monitor.training_spec import TRAINING_MOTIONS
from fdi.monitor.wiring import warmup_steps
from fdi.scenario import Scenario
from fdi.sim.calibration import calibrate_copies, fitting_durations
from fdi.sim.execute import group_rows, run_group
from fdi.sim.fitted import Fitted, fit_fingerprint
from fdi.sim.loop import BatchResult
from fdi.sim.prepare import Prepared, RobotCache, prepare
from fdi.sim.training_motions import TrainingMotion, training_motions

__all__ = [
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

_TAG = 0x7EA1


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


def training_seeds(fp: str, motion: str, runs: int, draw: int = 0) -> np.ndarray:
    """Noise seeds of ``runs`` copies of training motion ``motion`` of the fit ``fp``.

    ``draw`` is ``[diagnosis.training] seed``: 0 the fit's own draw, another value
    another one.
    """
    index = TRAINING_MOTIONS.index(motion)
    entropy = [int(fp, 16) % 2**32, _TAG, index] + ([draw] if draw else [])
    return np.random.SeedSequence(entropy).generate_state(runs)


def training_outputs(
    scenario: Scenario,
    robots: RobotCache,
    observers: Fitted,
    fp: str,
    *,
    duration: float | None = None,
) -> list[TrainingRuns]:
    """Run ``training.runs`` fault-free copies of each training motion, all in one batch.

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
    motions = training_motions(scenario.replace(duration=length), robots)
    seeds = {name: training_seeds(fp, name, runs, spec.training.seed) for name in motions}
    prepared: list[Prepared] = []
    for name, motion in motions.items():
        base = motion.scenario.pin_arm().replace(
            duration=length, faults=(), disturbances=(), diagnosis=diag
        )
        rows = [
            base.replace(name=f"{scenario.name}-training-{name}-{i}", seed=int(s))
            for i, s in enumerate(seeds[name])
        ]
        done = prepare(rows, robots, fits=lambda _: observers)
        if motion.plan is not None:
            for p in done:
                p.plan = motion.plan
        prepared += done
    # every motion's copies in one lockstep batch per group key (one when the motions
    # share the controller and length): each row's series is the same as in a batch of
    # its motion alone, the loop being row by row
    results = _run_grouped(prepared, robots)
    out = []
    for m, (name, motion) in enumerate(motions.items()):
        batch = results[m * runs][0]  # a motion's copies differ in their seeds alone
        cols = np.array([results[m * runs + i][1] for i in range(runs)])
        ok = batch.diverged_at[cols] < 0
        if batch.diagnosis is None or not ok.any():
            raise ConfigError(
                f"every fault-free run of training motion {name!r} ({motion.description}) "
                "diverged; leave it out of diagnosis.training.motions",
                key="diagnosis.training.motions",
                source=scenario.name,
            )
        keep = cols[ok]
        series = {k: a[:, keep] for k, a in batch.diagnosis.outputs.items()}
        series["v_meas"] = batch.series["v_meas"][:, keep]
        out.append(TrainingRuns(motion, series, tuple(int(s) for s in seeds[name]), int(ok.sum())))
    return out


def _run_grouped(prepared: list[Prepared], robots: RobotCache) -> list[tuple[BatchResult, int]]:
    """Run ``prepared`` in one batch per :func:`~fdi.sim.execute.group_rows` group.

    Returns:
        Per row of ``prepared``, in order: its batch's result and its column there.
    """
    where: list[tuple[BatchResult, int] | None] = [None] * len(prepared)
    for rows in group_rows(prepared):
        result = run_group([prepared[i] for i in rows], robots)
        for col, i in enumerate(rows):
            where[i] = (result, col)
    return [w for w in where if w is not None]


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
            return calibrate_copies(
                scenario, nominal, pooled(runs, spec, scenario.dt), source
            ), runs
        except ShortDataError as e:
            error = e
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
