"""Model-change faults: the true plant differs from the nominal model.

A ``payload`` fault adds a point mass at the end-effector frame of the true
model from its onset (the nominal model the controller and observers use does
not know it); the plant integrator switches, per row, to
:func:`payload_plant` at the steps :attr:`PlantChanges.payload_steps`.

A ``friction`` fault adds a joint torque to the plant's applied torque::

    tau_f = -(viscous * v + coulomb * tanh(v / epsilon))

the smoothed Coulomb term approaching ``-coulomb * sign(v)`` for ``|v| >> epsilon``
(at ``|v| = 3 epsilon`` it reaches 99.5 % of it); ``epsilon`` defaults to
:data:`~fdi.faults.spec.FRICTION_EPSILON` = 0.01 rad/s.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from fdi.robot import Robot

__all__ = ["PlantChanges", "friction_torque", "payload_plant"]


def payload_plant(robot: Robot, mass_kg: float) -> Robot:
    """The true model: ``robot`` carrying a further point mass at its end-effector frame.

    Args:
        robot: The nominal model (its own payload, if any, is kept).
        mass_kg: Mass added at the origin of ``robot.ee_frame``, kg (0 gives a copy).

    Returns:
        A new robot; its inertias satisfy ``M_true(q) = M(q) + m J_p(q)^T J_p(q)`` and
        ``g_true(q) = g(q) + m J_p(q)^T (0, 0, 9.81)`` for the frame's point Jacobian ``J_p``.
    """
    return Robot(
        robot.model,
        ee_frame=robot.ee_frame,
        name=robot.name,
        urdf_path=robot.urdf_path,
        payload_kg=float(mass_kg),
    )


def friction_torque(
    v: np.ndarray, viscous: np.ndarray, coulomb: np.ndarray, epsilon: np.ndarray
) -> np.ndarray:
    """Friction torque ``-(viscous v + coulomb tanh(v / epsilon))``, elementwise, N·m."""
    return -(viscous * v + coulomb * np.tanh(v / epsilon))


@dataclass(frozen=True)
class PlantChanges:
    """How the true model of a batch changes over the run.

    Attributes:
        payload_steps: Steps at which the payload mass of some row changes
            (sorted); between them each row's mass is constant and given by
            :meth:`FaultSchedule.payload_kg`.
        payload_masses: Every distinct added mass some row carries at some step,
            kg, sorted (0.0 included when some row carries none at some step).
        friction_rows: Rows with a friction fault; the integrator adds
            :meth:`FaultSchedule.friction` to their applied torque.
    """

    payload_steps: tuple[int, ...]
    payload_masses: tuple[float, ...]
    friction_rows: tuple[int, ...]

    def plants(self, robot: Robot) -> dict[float, Robot]:
        """The true model for every mass in :attr:`payload_masses`, nominal ``robot`` for 0."""
        return {m: robot if m == 0.0 else payload_plant(robot, m) for m in self.payload_masses}
