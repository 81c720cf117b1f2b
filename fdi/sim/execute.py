"""Run one lockstep batch of prepared scenarios: faults, diagnosis and plants wired to the loop."""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from fdi.faults.schedule import FaultSchedule
from fdi.monitor.pipeline import BatchDiagnosis
from fdi.observers.sensor_model import SensorNoise
from fdi.robot import Robot
from fdi.scenario import Integrator
from fdi.sim.loop import BatchResult, run_batch
from fdi.sim.prepare import Prepared, RobotCache

__all__ = ["group_key", "run_group"]


def group_key(p: Prepared) -> tuple[object, ...]:
    """Scenarios with equal keys can run in one lockstep batch.

    They share the robot, time grid, controller, integrator, and (when
    diagnosed) the sensor model and the diagnosis settings of the batched observers.
    """
    s = p.scenario
    key: tuple[object, ...] = (s.robot, s.dt, s.n_steps, s.controller, s.plant.integrator)
    if p.diagnosed:
        cal = p.calibration
        key += (s.sensors, s.diagnosis, None if cal is None else cal.fingerprint)
    return (*key, p.diagnosed)


def run_group(rows: Sequence[Prepared], robots: RobotCache) -> BatchResult:
    """Simulate prepared scenarios of one :func:`group_key` in one batch."""
    first = rows[0].scenario
    nominal = robots(first.robot)
    scenarios = [p.scenario for p in rows]
    plants = [robots(s.robot, s.plant.payload_kg) for s in scenarios]
    q_ref = np.stack([p.plan.q for p in rows], axis=1)
    v_ref = np.stack([p.plan.qd for p in rows], axis=1)
    a_ref = np.stack([p.plan.qdd for p in rows], axis=1)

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
        s = scenarios[row]
        return robots(s.robot, s.plant.payload_kg + mass)

    factory = None
    if rows[0].diagnosed:
        noise = SensorNoise.from_spec(first.sensors)
        euler = first.plant.integrator is Integrator.SEMI_IMPLICIT_EULER

        def factory(series: dict[str, np.ndarray]) -> BatchDiagnosis:
            return BatchDiagnosis(
                first.diagnosis,
                nominal,
                noise,
                dt=first.dt,
                n_steps=first.n_steps,
                batch=len(rows),
                calibration=rows[0].calibration,
                series=series,
                velocity_weight=1.0 if euler else 0.5,
            )

    return run_batch(
        scenarios,
        nominal,
        plants,
        q_ref,
        v_ref,
        a_ref,
        faults=faults,
        plant_for=plant_for,
        diagnosis=factory,
    )
