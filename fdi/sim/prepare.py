"""Everything a scenario needs before it runs, checked up front: robots, plan, faults, diagnosis.

:func:`prepare` loads each robot once, plans every reference, resolves every
fault against its robot and run, and then, for each diagnosed scenario, asks its
caller for the scenario's fit (:class:`fdi.sim.fit.Fitter`, or a given
:class:`~fdi.sim.fitted.Fitted`): the observers' model (:attr:`Prepared.model`),
the Kalman intensity and the detector calibration it holds. The scenario itself
is kept as it was given (``"identified"`` and ``"calibrated"`` stay); what was
fitted is read from :attr:`Prepared.fitted`. Without a fit, a diagnosed scenario
must name its model (``"nominal"`` or a file) and give a number for the intensity;
it then runs its observers only (as a calibration's copies do).

Any bad input raises before a single step is simulated.
"""

from __future__ import annotations

import dataclasses
import functools
import os
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any

from fdi.detect.calibration_set import CalibrationSet
from fdi.errors import ConfigError
from fdi.faults.spec import FaultSpec, FaultType
from fdi.faults.validate import ResolvedFault, validate_faults
from fdi.monitor.normalise import NormalisationSpec
from fdi.monitor.spec import MODEL_IDENTIFIED, MODEL_NOMINAL, DiagnosisSpec
from fdi.robot import Robot
from fdi.scenario import Injection, RobotOptions, Scenario
from fdi.sim.plan import PlannedReference, plan_reference
from fdi.sim.torque_sensing import scenario_sensing
from fdi.sim.true_arm import ArmDraw, draw_arm

if TYPE_CHECKING:  # fdi.identify loads scipy: only where a model is read
    from fdi.identify.model import IdentifiedModel
    from fdi.sim.fitted import Fitted

__all__ = [
    "Prepared",
    "RobotCache",
    "diagnosis_enabled",
    "disturbance_faults",
    "load_model",
    "prepare",
]


class RobotCache:
    """Robots by (name, payload kg, options), each loaded once, and the true arms of scenarios."""

    def __init__(self) -> None:
        self._robots: dict[tuple[str, float, RobotOptions], Robot] = {}
        self._draws: dict[tuple[str, RobotOptions, Any], ArmDraw] = {}
        self._arms: dict[tuple[str, RobotOptions, Any, float], Robot] = {}

    def __call__(
        self, name: str, payload: float = 0.0, options: RobotOptions | None = None
    ) -> Robot:
        """The robot ``name`` carrying ``payload`` kg at its end-effector.

        Args:
            name: Robot name or URDF path.
            payload: Point mass at the tool frame, kg.
            options: Tool frame and locked joints (a scenario's ``robot_options``).
        """
        opts = RobotOptions() if options is None else options
        key = (name, float(payload), opts)
        if key not in self._robots:
            self._robots[key] = Robot.load(
                name, payload_kg=payload, ee_frame=opts.tool_frame, locked=opts.locked_map
            )
        return self._robots[key]

    def arm(self, scenario: Scenario) -> ArmDraw | None:
        """The drawn true arm of ``scenario`` (``None`` for the ideal arm), drawn once per arm.

        Raises:
            ConfigError: A per-joint ``plant.mismatch`` key of the wrong length.
        """
        spec = scenario.plant.mismatch
        if spec.ideal:
            return None
        opts = scenario.robot_options
        key = (scenario.robot, opts, spec.pinned(scenario.seed))
        if key not in self._draws:
            nominal = self(scenario.robot, options=opts)
            try:
                self._draws[key] = draw_arm(nominal, key[2], int(key[2].seed or 0))
            except ConfigError as e:
                raise ConfigError(e.detail, key=e.key, source=scenario.name) from e
        return self._draws[key]

    def plant(self, scenario: Scenario, added: float = 0.0) -> Robot:
        """The true model of ``scenario``, carrying ``added`` kg more than its ``payload_kg``."""
        payload = scenario.plant.payload_kg + added
        opts = scenario.robot_options
        draw = self.arm(scenario)
        if draw is None:
            return self(scenario.robot, payload, opts)
        pinned = scenario.plant.mismatch.pinned(scenario.seed)
        key = (scenario.robot, opts, pinned, float(payload))
        if key not in self._arms:
            self._arms[key] = draw.robot(self(scenario.robot, options=opts), payload)
        return self._arms[key]


@dataclass
class Prepared:
    """One scenario ready to run.

    Attributes:
        scenario: The scenario.
        plan: Its reference.
        faults: Its faults, resolved against the robot and the run, followed by
            its actuator and sensor disturbances as faults (:func:`disturbance_faults`).
        diagnosed: Whether the observers and detectors run.
        calibration: The detector calibration (``None`` when not diagnosed, or
            when the run only records the observers).
        model: The identified model the observers run on (``diagnosis.model``, a
            file); ``None`` for the nominal model or when not diagnosed.
        arm: The drawn true arm (``None`` for the ideal arm, the model itself).
        fitted: The scenario's fit (its model, Kalman intensity and calibration);
            ``None`` when not diagnosed, or when the run only records the observers.
    """

    scenario: Scenario
    plan: PlannedReference
    faults: tuple[ResolvedFault, ...]
    diagnosed: bool
    calibration: CalibrationSet | None
    model: IdentifiedModel | None = None
    arm: ArmDraw | None = None
    fitted: Fitted | None = None

    @property
    def diagnosis(self) -> DiagnosisSpec:
        """The diagnosis the observers run: the scenario's, with the fitted Kalman intensity.

        And with the fitted coefficients of a motion normalisation the scenario leaves
        to the fit (:attr:`fdi.sim.fitted.Fitted.normalisation`).
        """
        spec = self.scenario.diagnosis
        fitted = self.fitted
        if fitted is None:
            return spec
        if fitted.normalisation is not None and spec.normalisation.to_fit:
            spec = _with_normalisation(spec, fitted.normalisation)
        if fitted.intensity is None or spec.kalman.disturbance_intensity == fitted.intensity:
            return spec
        return _with_intensity(spec, fitted.intensity)


@functools.lru_cache(maxsize=64)
def _with_intensity(spec: DiagnosisSpec, q_d: float | tuple[float, ...]) -> DiagnosisSpec:
    # one spec per (diagnosis, intensity): a batch's rows then share it (their group key)
    kalman = dataclasses.replace(spec.kalman, disturbance_intensity=q_d)
    return dataclasses.replace(spec, kalman=kalman)


@functools.lru_cache(maxsize=64)
def _with_normalisation(spec: DiagnosisSpec, norm: NormalisationSpec) -> DiagnosisSpec:
    return dataclasses.replace(spec, normalisation=norm)


def disturbance_faults(scenario: Scenario, nv: int) -> tuple[FaultSpec, ...]:
    """The seed's actuator and sensor step disturbances as faults of the library.

    An actuator step of ``size`` N·m is an ``actuator_bias``, a sensor step of
    ``size`` rad a ``sensor_bias`` on the measured position, on its joint or on
    every joint, with the same onset and duration; the reference step stays in
    the plan.
    """
    kinds = {Injection.ACTUATOR: FaultType.ACTUATOR_BIAS, Injection.SENSOR: FaultType.SENSOR_BIAS}
    out = []
    for d in scenario.disturbances:
        if d.point in kinds:
            joints = [d.joint] if d.joint is not None else list(range(1, nv + 1))
            out += [
                FaultSpec(type=kinds[d.point], t=d.t, duration=d.duration, joint=j, size=d.size)
                for j in joints
            ]
    return tuple(out)


def diagnosis_enabled(scenario: Scenario) -> bool:
    """Whether ``scenario``'s diagnosis runs (see :attr:`DiagnosisSpec.enabled`).

    Raises:
        ConfigError: ``diagnosis.enabled = true`` without velocity noise, which the
            Kalman observer needs as its measurement noise.
    """
    noisy = scenario.sensors.velocity_noise_std > 0
    enabled = scenario.diagnosis.enabled
    if enabled and not noisy:
        raise ConfigError(
            "the diagnosis needs sensors.velocity_noise_std > 0 (the Kalman observer's "
            "measurement noise); set it, or diagnosis.enabled = false",
            key="diagnosis.enabled",
            source=scenario.name,
        )
    return noisy if enabled is None else enabled


def load_model(path: str, robot: Robot, *, source: str = "") -> IdentifiedModel:
    """Read the model file ``path`` (``diagnosis.model``) and check it is of ``robot``.

    Raises:
        ConfigError: A file that does not read, or a model of another robot or of
            other joints or bodies (naming the file and what differs).
    """
    from fdi.identify.model import IdentifiedModel

    try:
        model = IdentifiedModel.load(path)
    except ConfigError as e:
        where = f"{e.key}: " if e.key else ""
        raise ConfigError(
            f"model file {path}: {where}{e.detail}", key="diagnosis.model", source=source
        ) from e
    differs = []
    if model.robot != robot.name:
        differs.append(f"it is of robot {model.robot!r}, the scenario's is {robot.name!r}")
    if model.joint_names != robot.joint_names:
        differs.append(
            f"its joints are {list(model.joint_names)}, the robot's {list(robot.joint_names)}"
        )
    elif len(model.inertial) != robot.model.njoints - 1:
        differs.append(f"it has {len(model.inertial)} bodies, the robot {robot.model.njoints - 1}")
    if differs:
        raise ConfigError(
            f"model file {path} does not fit the scenario's robot: {'; '.join(differs)}",
            key="diagnosis.model",
            source=source,
        )
    return model


def prepare(
    scenarios: Sequence[Scenario],
    robots: RobotCache,
    *,
    fits: Callable[[Scenario], Fitted] | None = None,
) -> list[Prepared]:
    """Check and plan every scenario (see the module docstring).

    Args:
        scenarios: The scenarios.
        robots: Robot cache to load through.
        fits: The fit of a diagnosed scenario (e.g. a :class:`fdi.sim.fit.Fitter`),
            asked once every scenario is checked; ``None`` runs the observers only,
            on the model and intensity the scenario names.

    Raises:
        FdiError: On any bad scenario, naming it and the key; ``"identified"``
            without ``fits``.
    """
    # Scenarios that differ only in what the plan does not depend on (seed, sensors,
    # controller, faults, actuator and sensor disturbances) share one plan.
    cache: dict[tuple[Any, ...], PlannedReference] = {}
    files: dict[tuple[str, int, int], IdentifiedModel] = {}
    out = []
    for s in scenarios:
        nominal = robots(s.robot, options=s.robot_options)
        faults = validate_faults(
            s.faults, nominal, duration=s.duration, dt=s.dt, key="faults", source=s.name
        ) + validate_faults(
            disturbance_faults(s, nominal.nv),
            nominal,
            duration=s.duration,
            dt=s.dt,
            key="disturbances",
            source=s.name,
        )
        _check_plant_lengths(s, nominal.nv)
        diagnosed = diagnosis_enabled(s)
        if diagnosed and s.diagnosis.model == MODEL_IDENTIFIED and fits is None:
            raise ConfigError(
                "'identified' needs the model fitted on fault-free runs first; fdi.simulate "
                "and the campaigns do it (fdi.fit), or give the file `fdi identify` wrote",
                key="diagnosis.model",
                source=s.name,
            )
        model = None
        if diagnosed and fits is None and s.diagnosis.model != MODEL_NOMINAL:
            model = _read_model(files, s.diagnosis.model, nominal, s.name)
        key = (
            s.robot,
            s.trajectory,
            tuple(d for d in s.disturbances if d.point is Injection.REFERENCE),
            s.dt,
            s.n_steps,
            s.relax_limits,
        )
        if key not in cache:
            cache[key] = plan_reference(s, nominal)
        robots.plant(s)
        out.append(Prepared(s, cache[key], faults, diagnosed, None, model, robots.arm(s)))
    if fits is not None:  # model -> Kalman intensity -> calibration, all in the fit
        for p in out:
            if p.diagnosed:
                fitted = fits(p.scenario)
                p.fitted, p.model, p.calibration = fitted, fitted.model, fitted.calibration
    return out


def _check_plant_lengths(scenario: Scenario, nv: int) -> None:
    """Refuse per-joint drive and torque-measurement keys of the wrong length, up front."""
    try:
        scenario.plant.drive.rates(nv)
    except ConfigError as e:
        raise ConfigError(e.detail, key=e.key, source=scenario.name) from e
    scenario_sensing(scenario, nv)


def _read_model(
    files: dict[tuple[str, int, int], IdentifiedModel], path: str, robot: Robot, source: str
) -> IdentifiedModel:
    """:func:`load_model`, once per file version and robot of one :func:`prepare` call."""
    try:
        stat = os.stat(path)
    except OSError:
        return load_model(path, robot, source=source)  # raises the file's error
    key = (f"{Path(path).resolve()}|{robot.name}", stat.st_mtime_ns, stat.st_size)
    if key not in files:
        files[key] = load_model(path, robot, source=source)
    return files[key]
