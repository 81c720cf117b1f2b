"""The parts of one lockstep batch, built from its scenarios: the only reader of ``Scenario``.

:func:`loop_parts` reads the batch's scenarios once and hands the closed loop
(:func:`fdi.sim.loop.run_batch`) what it runs: the controller, the sensors
(seeded noise, encoders), the fault schedule, the diagnosis, the fault
tolerance, the plant and the actuators' effort limits. The loop then reads no
scenario; tests and tools may as well assemble the parts by hand.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from fdi.control import Controller, GainScaled, SignalSource, make_controller
from fdi.errors import ConfigError
from fdi.faults.schedule import FaultSchedule
from fdi.monitor.pipeline import BatchDiagnosis
from fdi.monitor.tolerance import FaultTolerance
from fdi.observers.sensor_model import SensorNoise
from fdi.robot import Robot
from fdi.scenario import Scenario
from fdi.sim.estimate import LoopEstimate
from fdi.sim.plant import BatchPlant, PlantFactory
from fdi.sim.sensors import JointSensors
from fdi.sim.true_arm import ArmDraw, Friction

__all__ = ["LoopParts", "loop_parts"]


@dataclass(frozen=True)
class LoopParts:
    """What one lockstep batch runs, for one run (the parts keep state as they go).

    Attributes:
        dt: Control period, s.
        n_steps: Steps of the run.
        controller: The controller, reset for the batch.
        sensors: The joint sensors (noise and encoders) of every row.
        plant: The true models and their integrator.
        effort_max: Actuator limits per joint ``(nv,)``, N·m.
        faults: The batch's fault schedule, when some row has faults.
        diagnosis: The batch's observers, detectors and isolation, when diagnosed.
        tolerance: Fault-tolerant control, when some diagnosed row asks for it.
        estimate: The state estimate the controller reads, when it reads one.
    """

    dt: float
    n_steps: int
    controller: Controller
    sensors: JointSensors
    plant: BatchPlant
    effort_max: np.ndarray
    faults: FaultSchedule | None = None
    diagnosis: BatchDiagnosis | None = None
    tolerance: FaultTolerance | None = None
    estimate: LoopEstimate | None = None

    @property
    def batch(self) -> int:
        """Rows."""
        return self.plant.batch

    @property
    def nv(self) -> int:
        """Joints."""
        return self.plant.nv


def loop_parts(
    scenarios: Sequence[Scenario],
    nominal: Robot,
    plants: Sequence[Robot],
    *,
    faults: FaultSchedule | None = None,
    plant_for: PlantFactory | None = None,
    diagnosis: BatchDiagnosis | None = None,
    arms: Sequence[ArmDraw | None] | None = None,
) -> LoopParts:
    """Build the parts of a batch of scenarios sharing a robot, controller and time grid.

    Args:
        scenarios: The batch; all share ``robot``, ``dt``, ``n_steps``,
            ``controller`` and ``plant.integrator``.
        nominal: The controller's model.
        plants: Per row, the true model (payload included).
        faults: The batch's fault schedule, if any row has faults.
        plant_for: ``(row, added payload kg) -> true model`` (needed for payload faults).
        diagnosis: The batch's diagnosis (see :class:`BatchDiagnosis`), if diagnosed.
        arms: Per row, the drawn true arm (``None``: the ideal arm), for its joint
            friction and actuator delay; ``None`` for a batch of ideal arms.

    Raises:
        ConfigError: ``diagnosis.tolerance.adapt`` with a controller whose gains
            cannot be scaled (:class:`fdi.control.GainScaled`); a controller that
            reads the observer's estimate (``controller.error_rate``, ``error`` or
            ``observer_derivative``) without a diagnosis to take it from.
        ValueError: Payload faults without ``plant_for``, or rows that do not match.
    """
    first = scenarios[0]
    dt, n = first.dt, first.n_steps
    if len(plants) != len(scenarios):
        raise ValueError(f"need one plant per scenario, got {len(plants)} for {len(scenarios)}")
    if faults is not None and faults.plant_changes().payload_steps and plant_for is None:
        raise ValueError("payload faults need plant_for")
    controller = make_controller(first.controller, nominal, dt=dt)
    controller.reset(len(scenarios))
    sensors = JointSensors(
        [SensorNoise.from_spec(s.sensors) for s in scenarios],
        [s.seed for s in scenarios],
        nv=nominal.nv,
        n_steps=n,
    )
    friction, delay = _arm_effects(arms, len(scenarios), nominal.nv)
    plant = BatchPlant(
        plants,
        dt=dt,
        integrator=first.plant.integrator,
        plant_for=plant_for,
        friction=friction,
        delay=delay,
    )
    estimate = None
    if first.controller.uses_estimate:
        if diagnosis is None:
            key = next(
                f"controller.{name}"
                for name in ("error_rate", "error", "observer_derivative")
                if getattr(first.controller, name) not in (SignalSource.MEASURED, False)
            )
            raise ConfigError(
                "the observer's estimate needs the diagnosis (its Kalman observer); enable it "
                "(diagnosis.enabled, with sensors.velocity_noise_std > 0) or use 'measured'",
                key=key,
                source=first.name,
            )
        estimate = LoopEstimate.of(
            diagnosis,
            nominal,
            SensorNoise.from_spec(first.sensors),
            dt=dt,
            position=first.controller.error is SignalSource.OBSERVER,  # q_hat read
        )
    tolerance = None
    if diagnosis is not None and any(s.diagnosis.tolerance.active for s in scenarios):
        specs = [s.diagnosis.tolerance for s in scenarios]
        scaled: GainScaled | None = None
        if any(t.adapt for t in specs):
            if not isinstance(controller, GainScaled):
                raise ConfigError(
                    "adapt needs a PID or fuzzy PID controller (one whose gains scale, "
                    f"fdi.control.GainScaled), not {first.controller.kind.value!r}",
                    key="diagnosis.tolerance.adapt",
                    source=first.name,
                )
            scaled = controller
        tolerance = FaultTolerance(specs, nominal.effort_max, controller=scaled)
    return LoopParts(
        dt=dt,
        n_steps=n,
        controller=controller,
        sensors=sensors,
        plant=plant,
        effort_max=np.array(nominal.effort_max, dtype=float),
        faults=faults,
        diagnosis=diagnosis,
        tolerance=tolerance,
        estimate=estimate,
    )


def _arm_effects(
    arms: Sequence[ArmDraw | None] | None, batch: int, nv: int
) -> tuple[Friction | None, np.ndarray | None]:
    """The batch's joint friction and per-row actuator delays (``None`` where no row has any)."""
    if arms is None or all(a is None for a in arms):
        return None, None
    if len(arms) != batch:
        raise ValueError(f"need one arm per scenario, got {len(arms)} for {batch}")
    friction = None
    if any(a is not None and a.has_friction for a in arms):
        viscous, coulomb, width = np.zeros((batch, nv)), np.zeros((batch, nv)), np.ones((batch, nv))
        for b, a in enumerate(arms):
            if a is not None:
                viscous[b], coulomb[b], width[b] = a.viscous, a.coulomb, a.coulomb_velocity
        friction = Friction(viscous, coulomb, width)
    delay = np.array([0 if a is None else a.actuator_delay for a in arms], dtype=np.intp)
    return friction, delay if delay.any() else None
