"""The training motions of a fit, derived from the scenario for any arm.

:func:`training_motions` gives the motions ``[diagnosis.training] motions`` names
(:mod:`fdi.monitor.training_spec`): the task, the task at another rate, the task's
path from rest to rest (slowed until it plans within the joint limits), and the
identification's Fourier excitation. :mod:`fdi.sim.training` runs and fits on them.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass

import numpy as np

from fdi.errors import ConfigError, LimitViolation, UnreachableTarget
from fdi.scenario import Scenario, TimingKind
from fdi.sim.identification import excitation_for, excitation_plan, excitation_spec
from fdi.sim.plan import PlannedReference, plan_reference
from fdi.sim.prepare import RobotCache

__all__ = ["REST_JERK_S", "REST_RAMP_S", "REST_SLOWDOWNS", "TrainingMotion", "training_motions"]

#: Time the rest-to-rest motion takes to reach its speed, s: ``a_max = v / REST_RAMP_S``.
REST_RAMP_S = 0.25
#: Time its acceleration takes to build up, s: ``j_max = a_max / REST_JERK_S``.
REST_JERK_S = 0.1
#: Times the rest-to-rest speed is lowered by 0.8 while its reference leaves a limit.
REST_SLOWDOWNS = 5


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
