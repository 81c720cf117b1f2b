"""A fitted diagnosis: what the diagnosis step runs on, wherever it was fitted.

:class:`FittedDiagnosis` gathers the settings, the model the observers and the
isolator run on, the sensor noise they assume and the detectors' calibration.
:func:`fit_scenario` resolves them as :func:`fdi.simulate` does for a run of the
scenario; :func:`fdi.ros2.diagnose.fit_nominal` fits them on a fault-free
recording as ``fdi diagnose`` does. :class:`fdi.Monitor` and
:func:`fdi.ros2.diagnose.diagnose` (``fit=``) run on either.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

from fdi.detect.calibration_set import CalibrationSet
from fdi.errors import ConfigError
from fdi.monitor.spec import DiagnosisSpec
from fdi.observers.sensor_model import SensorNoise
from fdi.robot import Robot

if TYPE_CHECKING:
    from fdi.identify.model import IdentifiedModel
    from fdi.scenario import Scenario
    from fdi.sim.fitted import Fitted

__all__ = ["FittedDiagnosis", "fit_scenario"]


@dataclass(frozen=True)
class FittedDiagnosis:
    """The diagnosis as fitted, ready to step.

    Attributes:
        spec: The diagnosis settings.
        robot: The arm's nominal model.
        model: The identified model the observers and the isolator run on, with its
            friction; ``None`` runs them on ``robot`` without friction.
        noise: The sensor noise the observers assume.
        calibration: The calibrated detectors.
        dt: The grid period it was fitted at, s.
        velocity_weight: ``w`` of the consistency residual (:mod:`fdi.monitor.pipeline`).
        source: What it was fitted on, in words.
    """

    spec: DiagnosisSpec
    robot: Robot
    model: IdentifiedModel | None
    noise: SensorNoise
    calibration: CalibrationSet
    dt: float
    velocity_weight: float = 0.5
    source: str = ""

    @property
    def diagnosis_model(self) -> Robot:
        """The model the observers and the isolator run on."""
        return self.robot if self.model is None else self.model.to_robot(self.robot)

    @property
    def friction(self) -> Callable[[np.ndarray], np.ndarray] | None:
        """The model's friction ``tau_f(v)``, N·m, taken off the torque (``None``: none)."""
        return None if self.model is None else self.model.friction_function()


def fit_scenario(
    scenario: Scenario | str, *, cache: bool = True, fitted: Fitted | None = None
) -> FittedDiagnosis:
    """The diagnosis of ``scenario`` fitted as :func:`fdi.simulate` fits it for a run.

    Its model (nominal, a file, or identified on fault-free copies), the Kalman
    intensity and the detectors' calibration are resolved as a run of the scenario
    resolves them (:func:`fdi.fit`; taken from, and saved to, its cache when ``cache``),
    or taken from ``fitted`` (:func:`fdi.load_fitted` of ``fdi fit``'s file).

    Raises:
        ConfigError: If the scenario runs no diagnosis, or ``fitted`` is the fit of
            another scenario (:meth:`fdi.Fitted.check`, naming both fingerprints).
        FdiError: On a bad scenario, as :func:`fdi.simulate` raises it.
    """
    from fdi.scenario import Integrator, Scenario
    from fdi.sim.fit import Fitter
    from fdi.sim.prepare import RobotCache, prepare

    s = scenario if isinstance(scenario, Scenario) else Scenario.load(str(scenario))
    robots = RobotCache()
    if fitted is not None:
        fitted.check(s)
    given = fitted
    fits = Fitter(robots, cache=cache) if given is None else (lambda _: given)
    (p,) = prepare([s], robots, fits=fits)
    if not p.diagnosed or p.calibration is None:
        raise ConfigError(
            f"scenario {s.name!r} runs no diagnosis; a fitted diagnosis needs its detectors",
            key="diagnosis",
            source=s.name,
        )
    first = p.scenario
    euler = first.plant.integrator is Integrator.SEMI_IMPLICIT_EULER
    return FittedDiagnosis(
        spec=p.diagnosis,  # with the fitted Kalman intensity
        robot=robots(first.robot, options=first.robot_options),
        model=p.model,
        noise=SensorNoise.from_spec(first.sensors),
        calibration=p.calibration,
        dt=first.dt,
        velocity_weight=1.0 if euler else 0.5,
        source=f"scenario {s.name!r}",
    )
