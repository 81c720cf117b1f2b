"""Run one lockstep batch of prepared scenarios: its parts built, then the loop."""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from fdi.faults.schedule import FaultSchedule
from fdi.monitor.pipeline import BatchDiagnosis
from fdi.observers.sensor_model import SensorNoise
from fdi.robot import Robot
from fdi.scenario import Integrator
from fdi.sim.loop import BatchReference, BatchResult, run_batch
from fdi.sim.parts import loop_parts
from fdi.sim.prepare import Prepared, RobotCache

__all__ = ["group_key", "group_rows", "make_diagnosis", "run_group"]


def group_key(p: Prepared) -> tuple[object, ...]:
    """Scenarios with equal keys can run in one lockstep batch.

    They share the robot, time grid, controller, integrator, and (when
    diagnosed) the sensor model, the diagnosis settings of the batched observers
    and the model they run on.
    """
    s = p.scenario
    key: tuple[object, ...] = (
        s.robot,
        s.robot_options,
        s.dt,
        s.n_steps,
        s.controller,
        s.plant.integrator,
    )
    if p.diagnosed:
        cal = p.calibration
        key += (s.sensors, p.diagnosis, None if cal is None else cal.fingerprint)
        if p.model is not None:
            key += (p.model,)
    return (*key, p.diagnosed)


def group_rows(prepared: Sequence[Prepared]) -> list[list[int]]:
    """The rows of ``prepared`` by :func:`group_key`, in order of first appearance."""
    groups: dict[tuple[object, ...], list[int]] = {}
    for i, p in enumerate(prepared):
        groups.setdefault(group_key(p), []).append(i)
    return list(groups.values())


def make_diagnosis(rows: Sequence[Prepared], nominal: Robot) -> BatchDiagnosis | None:
    """The diagnosis of a batch of one :func:`group_key`, or ``None`` when not diagnosed.

    Its observers run on the batch's identified model (:attr:`Prepared.model`: its
    inertias, its friction off the torque they see) when it has one, else on ``nominal``,
    with the fitted Kalman intensity (:attr:`Prepared.diagnosis`).
    """
    if not rows[0].diagnosed:
        return None
    first = rows[0].scenario
    euler = first.plant.integrator is Integrator.SEMI_IMPLICIT_EULER
    model = rows[0].model
    return BatchDiagnosis(
        rows[0].diagnosis,
        nominal if model is None else model.to_robot(nominal),
        SensorNoise.from_spec(first.sensors),
        dt=first.dt,
        n_steps=first.n_steps,
        batch=len(rows),
        calibration=rows[0].calibration,
        velocity_weight=1.0 if euler else 0.5,
        friction=None if model is None else model.friction_function(),
    )


def run_group(rows: Sequence[Prepared], robots: RobotCache) -> BatchResult:
    """Simulate prepared scenarios of one :func:`group_key` in one batch."""
    first = rows[0].scenario
    nominal = robots(first.robot, options=first.robot_options)
    scenarios = [p.scenario for p in rows]
    plants = [robots.plant(s) for s in scenarios]

    faults = None
    if any(p.faults for p in rows):
        faults = FaultSchedule(
            nominal,
            [p.faults for p in rows],
            dt=first.dt,
            n_steps=first.n_steps,
            seeds=[s.seed for s in scenarios],
            sources=[s.name for s in scenarios],
        )

    def plant_for(row: int, mass: float) -> Robot:
        return robots.plant(scenarios[row], mass)

    parts = loop_parts(
        scenarios,
        nominal,
        plants,
        faults=faults,
        plant_for=plant_for,
        diagnosis=make_diagnosis(rows, nominal),
        arms=[p.arm for p in rows],
    )
    reference = BatchReference(
        q=np.stack([p.plan.q for p in rows], axis=1),
        v=np.stack([p.plan.qd for p in rows], axis=1),
        a=np.stack([p.plan.qdd for p in rows], axis=1),
    )
    return run_batch(parts, reference)
