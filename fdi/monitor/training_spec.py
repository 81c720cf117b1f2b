"""The fault-free training motions of a fit: ``[diagnosis.training]``.

::

    [diagnosis]
    calibration_motions = "auto"     # thresholds on "task", "training" or "auto" (see below)

    [diagnosis.training]
    motions = ["task", "speed", "rest_to_rest", "excitation"]
    runs = 4                         # fault-free runs per motion
    speed = 1.2                      # rate factor of the "speed" motion
    seed = 0                         # which draw of the runs' noise (0: the fit's own)

A motion normalisation whose coefficients are not given
(``[diagnosis.normalisation] kind = "motion"`` without ``velocity`` and
``acceleration``) is fitted on fault-free runs of these motions, and with
``calibration_motions = "training"`` the detector thresholds are calibrated on
the same runs (:mod:`fdi.sim.training`); ``"auto"`` (the default) is
``"training"`` when the fit runs the training motions anyway (a normalisation
left to it) and ``"task"`` otherwise. Each motion is derived from the
scenario, for any arm:

- ``task``: the scenario's own trajectory;
- ``speed``: the task at ``speed`` times its rate (``omega`` for native timing;
  ``v_max``, ``a_max``, ``j_max`` scaled as a time scaling for a profile);
- ``rest_to_rest``: the task's path traced once from rest to rest with S-curve
  timing at the task's mean path speed, reaching it in 0.25 s (``a_max = v / 0.25 s``,
  ``j_max = a_max / 0.1 s``), then at rest;
- ``excitation``: the Fourier excitation the identification designs
  (``[diagnosis.identification]``, :mod:`fdi.trajectory.excitation`).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from fdi._fields import validated
from fdi.errors import ConfigError

__all__ = ["CALIBRATION_MOTIONS", "TRAINING_MOTIONS", "TrainingSpec"]

#: The training motions a scenario derives, by name (see the module docstring).
TRAINING_MOTIONS = ("task", "speed", "rest_to_rest", "excitation")
#: Values of ``diagnosis.calibration_motions``: ``"auto"``, the task's copies, or the training
#: motions' (``"auto"``: the training motions when the fit runs them for a normalisation).
CALIBRATION_MOTIONS = ("auto", "task", "training")


@validated
@dataclass(frozen=True)
class TrainingSpec:
    """``[diagnosis.training]``: the fault-free motions a fit trains on.

    Attributes:
        motions: Names from :data:`TRAINING_MOTIONS`, each once, at least one.
        runs: Fault-free runs of each motion, of the scenario's duration, >= 1.
        speed: Rate factor of the ``speed`` motion, > 0 and != 1.
        seed: Which draw of the runs' noise seeds, >= 0: the seeds follow the fit's
            record (:func:`fdi.sim.training.training_seeds`) and this number, so that
            another value draws other runs of the same motions (to measure how much the
            fitted coefficients and thresholds depend on the draw).
    """

    motions: tuple[str, ...] = TRAINING_MOTIONS
    runs: int = 4
    speed: float = 1.2
    seed: int = 0

    def __post_init__(self) -> None:
        if isinstance(self.motions, str) or not self.motions:
            raise ConfigError(
                f"needs an array of at least one motion; valid: {', '.join(TRAINING_MOTIONS)}",
                key="motions",
            )
        for i, name in enumerate(self.motions):
            if name not in TRAINING_MOTIONS:
                raise ConfigError(
                    f"unknown training motion {name!r}; valid: {', '.join(TRAINING_MOTIONS)}",
                    key=f"motions[{i}]",
                )
        if len(set(self.motions)) != len(self.motions):
            raise ConfigError(f"lists a motion twice: {list(self.motions)}", key="motions")
        if self.runs < 1:
            raise ConfigError(
                f"must be an integer >= 1 (fault-free runs per motion), got {self.runs}",
                key="runs",
            )
        if isinstance(self.seed, bool) or not isinstance(self.seed, int) or self.seed < 0:
            raise ConfigError(f"must be an integer >= 0, got {self.seed!r}", key="seed")
        if not (math.isfinite(self.speed) and self.speed > 0 and self.speed != 1.0):
            raise ConfigError(
                f"must be a finite rate factor > 0 other than 1, got {self.speed}",
                key="speed",
            )
