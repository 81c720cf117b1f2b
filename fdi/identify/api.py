"""Identify an arm's inertias and friction from fault-free runs: the library entry point."""

from __future__ import annotations

import dataclasses
import os
import warnings
from collections.abc import Sequence
from pathlib import Path

import numpy as np
import pinocchio as pin

from fdi.errors import IdentificationError
from fdi.identify.fit import (
    DEFAULT_RIDGE,
    STRIBECK_VELOCITIES,
    V_S_BOUNDS,
    coulomb_velocity,
    fit,
    friction_velocities,
)
from fdi.identify.holdout import HoldoutErrors, holdout_errors, require_better
from fdi.identify.model import DEFAULT_STRIBECK_VELOCITY, FitReport, IdentifiedModel
from fdi.identify.regressor import DEFAULT_V_S
from fdi.identify.samples import DEFAULT_CUTOFF_HZ, Samples, prepare_samples
from fdi.records import COMPLETED_STATUSES, Run
from fdi.robot import Robot
from fdi.robot_of_run import run_robot

__all__ = ["identify"]


def _load(run: Run | str | os.PathLike[str]) -> Run:
    if isinstance(run, Run):
        return run
    from fdi.io import load_run

    return load_run(Path(run))


def _robot_of(run: Run) -> tuple[str, str]:
    """(name the run's metadata gives, name or path to load it by), ``("", "")`` if none."""
    name = run.metadata.get("robot")
    scenario = run.metadata.get("scenario")
    source = scenario.get("robot") if isinstance(scenario, dict) else None
    name = str(name) if name else ""
    return name, str(source or name)


def _check_runs(runs: Sequence[Run], robot: Robot | str | None) -> Robot:
    for run in runs:
        if run.status not in COMPLETED_STATUSES:
            raise IdentificationError(
                f"run {run.name!r} has status {run.status!r}; identification needs runs that "
                f"completed (status {', '.join(repr(s) for s in COMPLETED_STATUSES)})"
            )
        # a fault present from the first step to the last is part of the arm identified
        # (a payload carried throughout); one that starts or ends within the run is not
        labels = run.labels
        changed = None if labels is None else np.nonzero(np.diff(labels, axis=0))
        if labels is not None and changed is not None and len(changed[0]):
            k, j = int(changed[0][0]) + 1, int(changed[1][0])
            before, after = int(labels[k - 1, j]), int(labels[k, j])
            raise IdentificationError(
                f"run {run.name!r}: its fault labels on joint {j + 1} change from {before} to "
                f"{after} at t = {float(run.t[k]):g} s (0 is healthy); identification needs "
                "runs of one arm throughout: give fault-free runs (or a fault from start to end)"
            )
    if robot is None:
        named = {_robot_of(r) for r in runs}
        if ("", "") in named:
            bad = next(r.name for r in runs if _robot_of(r) == ("", ""))
            raise IdentificationError(
                f"run {bad!r}: its metadata names no robot; give the robot explicitly"
            )
        if len({n for n, _ in named}) > 1:
            raise IdentificationError(
                "the runs are of different robots: "
                + ", ".join(f"{r.name!r} ({_robot_of(r)[0]})" for r in runs)
                + "; identification fits one arm, give runs of one robot"
            )
        # as the scenario built it: name or path, tool frame and locked joints
        robot = run_robot(runs[0])
    elif isinstance(robot, str):
        robot = Robot.load(robot)
    for run in runs:
        name = _robot_of(run)[0]
        if name and name != robot.name:
            raise IdentificationError(
                f"run {run.name!r} is of robot {name!r}, not {robot.name!r}; give runs of "
                f"{robot.name!r} only"
            )
        joints = run.metadata.get("joint_names")
        if isinstance(joints, list) and tuple(joints) != robot.joint_names:
            raise IdentificationError(
                f"run {run.name!r} has joints {joints}, robot {robot.name!r} has "
                f"{list(robot.joint_names)}"
            )
    return robot


#: Above this condition number of the base regressor the runs do not excite every
#: parameter well enough to trust each one (an identification's excitation aims at
#: a few hundred).
CONDITION_WARN = 1.0e4
#: Fewer usable samples per base parameter than this leave the fit to the noise.
SAMPLES_PER_PARAM = 50


def _warn_if_undetermined(condition: float, samples: int, n_params: int) -> None:
    """One warning when the runs cannot determine the parameters."""
    why = []
    if not condition <= CONDITION_WARN:
        why.append(f"the regressor's condition number is {condition:.3g} (> {CONDITION_WARN:g})")
    if samples < SAMPLES_PER_PARAM * n_params:
        why.append(
            f"{samples} samples for {n_params} parameters (< {SAMPLES_PER_PARAM} a parameter)"
        )
    if why:
        warnings.warn(
            "the runs cannot determine every parameter: "
            + " and ".join(why)
            + "; identify on longer runs of motions that excite every joint",
            RuntimeWarning,
            stacklevel=3,
        )


def _link_names(robot: Robot) -> tuple[str, ...]:
    """The first link (BODY) frame on each moving joint, else the joint's name."""
    out = []
    for i in range(1, robot.model.njoints):
        body = next(
            (
                f.name
                for f in robot.model.frames
                if f.parentJoint == i and f.type == pin.FrameType.BODY
            ),
            robot.model.names[i],
        )
        out.append(str(body))
    return tuple(out)


def _relative_error(errors: HoldoutErrors) -> float:
    """``sum_j (e_identified_j / e_nominal_j)^2``: the held-out error, each joint alike."""
    ident, nom = np.asarray(errors.identified), np.asarray(errors.nominal)
    return float(np.sum(np.square(ident / np.maximum(nom, 1e-12))))


def _fitted(
    arm: Robot,
    samples: Samples,
    v_s: float,
    ridge: float,
    v_st: float | None,
    cutoff_hz: float,
    trajectory: str,
) -> IdentifiedModel:
    """The model :func:`fdi.identify.fit.fit` gives the samples, with its report."""
    result = fit(arm, samples, v_s, ridge, v_st)
    _warn_if_undetermined(result.base.condition_number, samples.n, result.base.n_params)
    report = FitReport(
        rms_before=tuple(float(x) for x in result.rms_before),
        rms_after=tuple(float(x) for x in result.rms_after),
        rank=result.base.rank,
        n_params=result.base.n_params,
        condition_number=result.base.condition_number,
        samples=samples.n,
        runs=samples.run_names,
        torque_sources=samples.torque_sources,
        cutoff_hz=float(cutoff_hz),
        ridge=float(ridge),
        friction_at_bound=result.at_bound,
        trajectory=trajectory,
    )
    return IdentifiedModel(
        robot=arm.name,
        joint_names=arm.joint_names,
        links=_link_names(arm),
        inertial=tuple(tuple(float(x) for x in row) for row in result.inertial),
        viscous=tuple(float(x) for x in result.viscous),
        coulomb=tuple(float(x) for x in result.coulomb),
        v_s=float(v_s),
        report=report,
        stribeck=tuple(float(x) for x in result.stribeck),
        offset=tuple(float(x) for x in result.offset),
        stribeck_velocity=DEFAULT_STRIBECK_VELOCITY if v_st is None else v_st,
    )


def identify(
    runs: Sequence[Run | str | os.PathLike[str]],
    robot: Robot | str | None = None,
    *,
    cutoff_hz: float = DEFAULT_CUTOFF_HZ,
    v_s: float | None = DEFAULT_V_S,
    ridge: float = DEFAULT_RIDGE,
    holdout: Sequence[Run | str | os.PathLike[str]] = (),
    trajectory: str = "",
    stribeck: bool = False,
    stribeck_velocity: float | None = None,
) -> IdentifiedModel:
    """Fit an arm's link inertias and joint friction to fault-free runs.

    See :mod:`fdi.identify.samples` (filtering, lost samples),
    :mod:`fdi.identify.regressor` (the model, base parameters) and
    :mod:`fdi.identify.fit` (the regularised, physically consistent fit).

    Args:
        runs: :class:`~fdi.records.Run` objects (``fdi.simulate`` results) or
            run-log paths (read with ``fdi.load_run``), all of one arm, fault-free.
        robot: The arm whose URDF inertias are the prior: a :class:`~fdi.robot.Robot`,
            a name or URDF path; default the robot the runs' metadata names.
        cutoff_hz: Cut-off of the zero-phase low-pass on q, v and torque, Hz.
        v_s: Velocity scale of the smooth Coulomb term ``tanh(v / v_s)``, rad/s; ``None``
            fits it to the runs (:func:`fdi.identify.fit.friction_velocities`).
        ridge: Weight of the pull toward the nominal parameters (see :mod:`fdi.identify.fit`).
        holdout: Fault-free runs of the same arm not fitted on (other motions): the
            model's torque-prediction error on them is compared with the URDF's
            per joint (:mod:`fdi.identify.holdout`) and stored in its report. With
            ``stribeck``, the model without the Stribeck term and offset is fitted
            too and its held-out error stored beside; when it predicts the held-out
            torque as well or better (``sum_j (e_j / e_URDF,j)^2``), it is the one
            returned, with a warning.
        trajectory: What the runs followed, stored in the report (free text).
        stribeck: Fit a Stribeck excess and an offset per joint beside the viscous and
            Coulomb terms (:mod:`fdi.identify.regressor`). Off by default: on runs of one
            task that holds a joint in a narrow range its offset is confounded with the
            gravity terms (on the arm2dof ellipse the fit then misplaces a 2 kg payload's
            gravity torque); fit it on an excitation and with held-out runs, as
            ``[diagnosis.identification]`` does.
        stribeck_velocity: Its velocity ``v_st``, rad/s; ``None`` chooses it from
            :data:`fdi.identify.fit.STRIBECK_VELOCITIES` by the fit's residual.

    Returns:
        The identified model with its fit report.

    Raises:
        IdentificationError: Runs of different or other robots, a run that did
            not complete, a run with too few usable samples or none, no excitation;
            a model that predicts some joint's held-out torque worse than the URDF
            (the message names the joints and both errors).
        LogFormatError: A run-log path that cannot be read.
    """
    loaded = [_load(r) for r in runs]
    if not loaded:
        raise IdentificationError("no runs given; identification needs at least one run")
    if v_s is not None and not (v_s > 0):
        raise IdentificationError(f"v_s must be > 0 rad/s, got {v_s}")
    if stribeck_velocity is not None and not (stribeck_velocity > 0):
        raise IdentificationError(f"stribeck_velocity must be > 0 rad/s, got {stribeck_velocity}")
    if not (ridge > 0):
        raise IdentificationError(f"ridge must be > 0, got {ridge}")
    arm = _check_runs(loaded, robot)
    samples = prepare_samples(loaded, arm.nv, cutoff_hz)
    v_st: float | None = None
    v_s_given = v_s
    if stribeck:
        grid = STRIBECK_VELOCITIES if stribeck_velocity is None else (stribeck_velocity,)
        v_s, v_st = friction_velocities(
            arm, samples, V_S_BOUNDS if v_s is None else (v_s, v_s), grid
        )
    elif v_s is None:
        v_s = coulomb_velocity(arm, samples)
    model = _fitted(arm, samples, v_s, ridge, v_st, cutoff_hz, trajectory)
    if not holdout:
        return model
    held = [_load(r) for r in holdout]
    _check_runs(held, arm)
    errors = holdout_errors(model, held, arm, cutoff_hz=cutoff_hz)
    coulomb_only: tuple[float, ...] = ()
    if v_st is not None:  # the family without the Stribeck term, on the same held-out runs
        v_s_plain = coulomb_velocity(arm, samples) if v_s_given is None else v_s_given
        plain = _fitted(arm, samples, v_s_plain, ridge, None, cutoff_hz, trajectory)
        plain_errors = holdout_errors(plain, held, arm, cutoff_hz=cutoff_hz)
        coulomb_only = plain_errors.identified
        if _relative_error(plain_errors) <= _relative_error(errors):
            warnings.warn(
                "the Stribeck term and offset do not predict the held-out runs' torque better "
                f"(relative squared error {_relative_error(errors):.4g} against "
                f"{_relative_error(plain_errors):.4g} without them): the model is fitted "
                "with viscous and Coulomb friction only",
                RuntimeWarning,
                stacklevel=2,
            )
            model, errors = plain, plain_errors
    checked = dataclasses.replace(
        model.report,
        holdout_runs=errors.runs,
        holdout_rms_nominal=errors.nominal,
        holdout_rms_identified=errors.identified,
        holdout_rms_coulomb=coulomb_only,
    )
    require_better(errors, arm.joint_names)
    return dataclasses.replace(model, report=checked)
