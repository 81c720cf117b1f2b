"""How ``model = "identified"`` fits and checks its model: ``[diagnosis.identification]``.

::

    [diagnosis.identification]
    trajectory = "excitation"   # what the fault-free fitting runs follow: "excitation" or "task"
    period = 5.0                # s, fundamental period of the Fourier excitation
    periods = 2                 # periods per fitting run: each run lasts period x periods s
    harmonics = 5               # harmonics of the excitation (band: harmonics / period Hz)
    centre = "task"             # rest pose: "task" (the task's start) or "middle" (of the ranges)
    amplitude = 0.5             # rad (m for a prismatic joint: x 0.2), largest move from it
    seed = 0                    # seed of the excitation's design
    validate = true             # check the fit on held-out motions; refuse it when worse
    lag_check = false           # slow a joint's PID on the excitations where it would chatter
    friction = "coulomb"        # the friction fitted: "coulomb" or "stribeck" (with an offset)

The number of fitting runs is ``diagnosis.identification_runs``. Held-out
motions (never fitted on): the scenario's own task and a second Fourier
motion (another seed, 0.7 x the period, not optimised), one fault-free run
each of ``period x periods`` s.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

from fdi._config import OMIT_DEFAULT
from fdi._fields import validated
from fdi.errors import ConfigError

__all__ = ["CENTRES", "FRICTIONS", "TRAJECTORIES", "IdentificationSpec"]

#: Values of ``trajectory``: the designed excitation, or the scenario's own task.
TRAJECTORIES = ("excitation", "task")
#: Values of ``centre``: the task's start pose, or the middle of each joint's range.
CENTRES = ("task", "middle")
#: Values of ``friction``: the identified friction family.
FRICTIONS = ("stribeck", "coulomb")


@validated
@dataclass(frozen=True)
class IdentificationSpec:
    """The fitting runs of an identified model and its held-out check.

    Attributes:
        trajectory: ``"excitation"``: a band-limited Fourier series designed for the
            regressor's condition number (:mod:`fdi.trajectory.excitation`);
            ``"task"``: the scenario's own trajectory.
        period: Fundamental period of the excitation, s: 5 s with 5 harmonics keeps its
            band at 1 Hz, well below the identification filter's 20 Hz cut-off.
        periods: Periods per fitting run; each fitting and held-out run lasts
            ``period x periods`` s, whatever the scenario's duration.
        harmonics: Harmonics of the excitation, >= 2.
        centre: The excitation's rest pose: ``"task"``, the task's start pose (moved
            inside the position limits' margins), where the scenario's controller is
            known to track; ``"middle"``, the middle of each joint's range (0 without
            one). On ur5-nominal the middle (the arm stretched out) makes the
            controller oscillate at the effort limit on 29-49 % of the steps of joints
            2-4; around the task's start no step reaches it.
        amplitude: Largest displacement of a revolute joint from the centre, rad; a
            prismatic joint's is ``0.2 x amplitude`` m.
        seed: Seed of the excitation's design (its random starts).
        validate: Predict the torque of held-out runs with the fitted and the URDF
            model and refuse the fit when it is worse on any joint.
        lag_check: Run the excitations (fitting and held-out) with each joint's PID
            slowed where the smallest effective inertia along them leaves its
            derivative loop less than the margin of :mod:`fdi.control.lag`
            (:func:`fdi.sim.identification.lag_checked_controller`); the task
            held-out run keeps the scenario's gains. A derived scenario turns it on:
            its gains are checked on its task only (:mod:`fdi.derive`).
        friction: The friction family fitted (:mod:`fdi.identify.regressor`):
            ``"coulomb"``, viscous and Coulomb only; ``"stribeck"``, also a Stribeck
            excess and an offset per joint (kept only when it predicts the held-out runs
            better than the family without them, with ``validate``). ``ur5-nominal``
            sets ``"stribeck"``; on arm2dof-nominal it raised the fault-free alarms on
            unseen motions from 3 to 18 in 2.1 h (docs/identification.md).
    """

    trajectory: str = "excitation"
    period: float = 5.0
    periods: int = 2
    harmonics: int = 5
    centre: str = "task"
    amplitude: float = 0.5
    seed: int = 0
    validate: bool = True
    # left out of the tables while off: the fits and hashes of settings without it hold
    lag_check: bool = field(default=False, metadata={OMIT_DEFAULT: True})
    friction: str = field(default="coulomb", metadata={OMIT_DEFAULT: True})

    def __post_init__(self) -> None:
        if self.trajectory not in TRAJECTORIES:
            raise ConfigError(
                f"unknown trajectory {self.trajectory!r}; valid: {', '.join(TRAJECTORIES)}",
                key="trajectory",
            )
        if self.friction not in FRICTIONS:
            raise ConfigError(
                f"unknown friction {self.friction!r}; valid: {', '.join(FRICTIONS)}",
                key="friction",
            )
        if not (math.isfinite(self.period) and self.period > 0):
            raise ConfigError(f"must be a finite number > 0 s, got {self.period}", key="period")
        if self.centre not in CENTRES:
            raise ConfigError(
                f"unknown centre {self.centre!r}; valid: {', '.join(CENTRES)}",
                key="centre",
            )
        if not (math.isfinite(self.amplitude) and self.amplitude > 0):
            raise ConfigError(
                f"must be a finite number > 0 rad, got {self.amplitude}",
                key="amplitude",
            )
        if self.periods < 1:
            raise ConfigError(f"must be an integer >= 1, got {self.periods}", key="periods")
        if self.harmonics < 2:
            raise ConfigError(f"must be an integer >= 2, got {self.harmonics}", key="harmonics")

    @property
    def duration(self) -> float:
        """Length of each fitting and held-out run, s."""
        return self.period * self.periods
