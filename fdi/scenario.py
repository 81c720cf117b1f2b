"""Scenarios: one closed-loop experiment, loaded from TOML into frozen dataclasses.

A scenario names the robot, the planned trajectory, the controller, the sensor
model, the plant's integrator and true-model changes, and the disturbances to
inject. Shipped scenarios live in ``datasets/`` and load by name::

    scenario = Scenario.load("paper")
"""

from __future__ import annotations

import dataclasses
import enum
import json
import math
import os
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any

from fdi import _toml
from fdi._config import drop_none, from_dict, read_toml, to_dict
from fdi._data import data_dir, list_names, resolve_file
from fdi._fields import validated
from fdi._output import check_name
from fdi.control import ControllerSpec
from fdi.drive import DriveSpec
from fdi.errors import ConfigError
from fdi.faults.parse import fault_from_dict
from fdi.faults.spec import FaultSpec
from fdi.mismatch import IDEAL, FrictionDriftSpec, MismatchSpec
from fdi.monitor.spec import DiagnosisSpec
from fdi.sensors import SensorSpec, TorqueSensingSpec

if TYPE_CHECKING:
    from fdi.robot import Robot

__all__ = [
    "DisturbanceSpec",
    "DriveSpec",
    "FrictionDriftSpec",
    "Injection",
    "Integrator",
    "MismatchSpec",
    "PathKind",
    "PlantSpec",
    "RobotOptions",
    "Scenario",
    "SensorSpec",
    "TimingKind",
    "TrajectorySpec",
    "available_scenarios",
]

_AXES = ("x", "y", "z")

#: Longest run, in control steps (2.8 h at 1 kHz); a longer study is a campaign of runs.
MAX_STEPS = 10_000_000
#: Shortest control period, s (1 MHz).
MIN_DT = 1e-6
#: Bytes of the loop's own series per joint and step (position, velocity, their samples,
#: commanded and applied torque, three gains: nine float64), before the diagnosis's.
SERIES_BYTES_PER_JOINT_STEP = 72


class PathKind(enum.Enum):
    """Shape of the Cartesian path."""

    ELLIPSE = "ellipse"
    CIRCLE = "circle"
    LINE = "line"
    POLYLINE = "polyline"


class TimingKind(enum.Enum):
    """How the path is traversed in time.

    ``native`` runs an ellipse or circle at a constant angular rate ``omega``
    (the seed's eq. 20); ``trapezoid`` and ``scurve`` run the arc length with a
    velocity profile.
    """

    NATIVE = "native"
    TRAPEZOID = "trapezoid"
    SCURVE = "scurve"


class Injection(enum.Enum):
    """Where a disturbance enters the loop (the seed's three injection points)."""

    REFERENCE = "reference"
    ACTUATOR = "actuator"
    SENSOR = "sensor"


class Integrator(enum.Enum):
    """Plant integrator.

    ``semi_implicit_euler`` (the default) needs one forward-dynamics call per
    step, ``v += a dt`` then ``q += v dt``; it is symplectic, so a 1 ms step keeps
    the energy of the arm bounded. ``rk4`` costs four calls per step with the
    torque held over the step.
    """

    SEMI_IMPLICIT_EULER = "semi_implicit_euler"
    RK4 = "rk4"


@validated
@dataclass(frozen=True)
class TrajectorySpec:
    """The planned end-effector path and its timing.

    Attributes:
        path: Shape of the path.
        center: Centre of an ellipse or circle, world frame, m.
        semi_axes: Ellipse semi-axes along ``axes[0]`` and ``axes[1]``, m.
        radius: Circle radius, m.
        axes: The two world axes spanning the path's plane; the seed's ``(x, y)``
            plane is the arm's world ``("x", "z")``.
        phase_deg: Start angle on an ellipse or circle, degrees.
        points: Vertices of a line (two) or polyline (two or more), world, m.
        timing: How the path is traversed in time.
        omega: Angular rate for ``native`` timing, rad/s (the seed: π/4).
        v_max: Path speed limit for a profile, m/s.
        a_max: Path acceleration limit for a profile, m/s².
        j_max: Path jerk limit for the S-curve, m/s³.
        elbow: Elbow branch of the planar inverse kinematics, ``"up"`` or ``"down"``.
    """

    path: PathKind = PathKind.ELLIPSE
    center: tuple[float, float, float] = (0.0, 0.0, 0.0)
    semi_axes: tuple[float, float] | None = None
    radius: float | None = None
    axes: tuple[str, str] = ("x", "z")
    phase_deg: float = 0.0
    points: tuple[tuple[float, float, float], ...] = ()
    timing: TimingKind = TimingKind.NATIVE
    omega: float | None = None
    v_max: float | None = None
    a_max: float | None = None
    j_max: float | None = None
    elbow: str = "up"

    def __post_init__(self) -> None:
        for i, ax in enumerate(self.axes):
            if ax not in _AXES:
                raise ConfigError(f"unknown axis {ax!r}; valid: x, y, z", key=f"axes[{i}]")
        if self.axes[0] == self.axes[1]:
            raise ConfigError(f"the two axes must differ, got {self.axes}", key="axes")
        if self.elbow not in ("up", "down"):
            raise ConfigError(f"unknown branch {self.elbow!r}; valid: up, down", key="elbow")
        if self.path is PathKind.ELLIPSE and self.semi_axes is None:
            raise ConfigError("an ellipse needs semi_axes = [a, b] in m", key="semi_axes")
        if self.path is PathKind.CIRCLE and self.radius is None:
            raise ConfigError("a circle needs radius in m", key="radius")
        if self.path is PathKind.LINE and len(self.points) != 2:
            raise ConfigError("a line needs exactly two points", key="points")
        if self.path is PathKind.POLYLINE and len(self.points) < 2:
            raise ConfigError("a polyline needs at least two points", key="points")
        _positive(self, ("semi_axes", "radius", "omega", "v_max", "a_max", "j_max"))
        if self.timing is TimingKind.NATIVE:
            if self.path not in (PathKind.ELLIPSE, PathKind.CIRCLE):
                raise ConfigError(
                    f"native timing needs an ellipse or circle, got {self.path.value!r}; "
                    "use timing = 'trapezoid' or 'scurve'",
                    key="timing",
                )
            if self.omega is None:
                raise ConfigError("native timing needs omega in rad/s", key="omega")
        else:
            for name in ("v_max", "a_max") + (
                ("j_max",) if self.timing is TimingKind.SCURVE else ()
            ):
                if getattr(self, name) is None:
                    raise ConfigError(f"{self.timing.value} timing needs {name}", key=name)


@validated
@dataclass(frozen=True)
class RobotOptions:
    """How a scenario's robot is built beyond its name (the ``[robot]`` table).

    Attributes:
        tool_frame: The end-effector (tool) frame the Cartesian reference, the
            tracking error and tip faults refer to; default the robot's own
            (:meth:`fdi.robot.Robot.load`).
        locked: Joints held fixed at a position (rad or m), by name, sorted:
            they leave the model (a gripper's fingers, a humanoid's other limbs).
    """

    tool_frame: str | None = None
    locked: tuple[tuple[str, float], ...] = ()

    def __post_init__(self) -> None:
        if self.tool_frame is not None and not self.tool_frame:
            raise ConfigError("must name a frame, got ''", key="robot.tool_frame")
        for joint, value in self.locked:
            if not math.isfinite(value):
                raise ConfigError(
                    f"must be a finite position, got {value}", key=f"robot.locked.{joint}"
                )

    @property
    def locked_map(self) -> dict[str, float]:
        """The locked joints as a mapping."""
        return dict(self.locked)


@validated
@dataclass(frozen=True)
class PlantSpec:
    """The simulated plant: the true model and its integrator.

    Attributes:
        payload_kg: Mass carried at the end-effector by the true model only, kg.
            The controller's nominal model does not know it.
        integrator: Numerical integrator of the forward dynamics.
        mismatch: How the true arm differs from the model (default: the ideal
            arm; ``mismatch = "ideal"`` in TOML says so explicitly).
        drive: The drives' command low-pass and torque-rate limit (default: none).
        friction_drift: The friction's warm-up over the run (default: none).
    """

    payload_kg: float = 0.0
    integrator: Integrator = Integrator.SEMI_IMPLICIT_EULER
    mismatch: MismatchSpec = IDEAL
    drive: DriveSpec = field(default_factory=DriveSpec)
    friction_drift: FrictionDriftSpec = field(default_factory=FrictionDriftSpec)

    def __post_init__(self) -> None:
        if self.payload_kg < 0:
            raise ConfigError(f"must be >= 0 kg, got {self.payload_kg}", key="payload_kg")


@validated
@dataclass(frozen=True)
class DisturbanceSpec:
    """A step disturbance at one of the seed's injection points.

    Attributes:
        point: Where it enters: the Cartesian reference, the controller output
            (actuator) or the measured joint position (sensor).
        t: Onset, s from the start of the run.
        size: Signed step size: m along ``axis`` for ``reference``, N·m for
            ``actuator``, rad for ``sensor``.
        duration: How long it lasts, s; absent means until the end of the run.
        joint: Joint index from 1 for ``actuator`` and ``sensor``; absent means
            every joint.
        axis: World axis of a ``reference`` step.
    """

    point: Injection
    t: float
    size: float
    duration: float | None = None
    joint: int | None = None
    axis: str = "x"

    def __post_init__(self) -> None:
        for name in ("t", "size", "duration"):
            value = getattr(self, name)
            if value is not None and not math.isfinite(value):
                raise ConfigError(f"must be a finite number, got {value}", key=name)
        if self.t < 0:
            raise ConfigError(f"onset must be >= 0 s, got {self.t}", key="t")
        if self.duration is not None and self.duration <= 0:
            raise ConfigError(f"must be > 0 s, got {self.duration}", key="duration")
        if self.axis not in _AXES:
            raise ConfigError(f"unknown axis {self.axis!r}; valid: x, y, z", key="axis")
        if self.joint is not None and self.point is Injection.REFERENCE:
            raise ConfigError("a reference disturbance takes an axis, not a joint", key="joint")

    @property
    def end(self) -> float:
        """End time, s (infinity when permanent)."""
        return math.inf if self.duration is None else self.t + self.duration


@validated
@dataclass(frozen=True)
class Scenario:
    """One closed-loop experiment.

    Attributes:
        name: Short name, used for log file names.
        robot: Shipped robot name or URDF path.
        robot_options: Its tool frame and locked joints; in TOML the robot is then
            a table, ``[robot] name = ..., tool_frame = ..., locked = {joint = 0.0}``.
        duration: Length of the run, s.
        dt: Control and integration period, s.
        seed: Seed of every random draw of the run.
        trajectory: The planned path and timing.
        controller: The controller and its options.
        sensors: The sensor model.
        plant: The true model's changes and the integrator.
        disturbances: Disturbances to inject at the seed's three points.
        faults: Faults to inject (:mod:`fdi.faults`), checked against the robot
            and the run before any simulation starts.
        diagnosis: Observers, detectors, isolation and fault tolerance.
        relax_limits: Run even when the reference leaves the joint position or
            velocity limits (the violations are recorded in the run's metadata
            and events); otherwise such a reference is an error.
        description: Free text.
    """

    name: str
    robot: str
    duration: float
    trajectory: TrajectorySpec
    robot_options: RobotOptions = field(default_factory=RobotOptions)
    dt: float = 1e-3
    seed: int = 0
    controller: ControllerSpec = field(default_factory=ControllerSpec)
    sensors: SensorSpec = field(default_factory=SensorSpec)
    plant: PlantSpec = field(default_factory=PlantSpec)
    disturbances: tuple[DisturbanceSpec, ...] = ()
    faults: tuple[FaultSpec, ...] = ()
    diagnosis: DiagnosisSpec = field(default_factory=DiagnosisSpec)
    relax_limits: bool = False
    description: str = ""

    def __post_init__(self) -> None:
        if self.name:  # it names the run's log file (an empty name is checked where one is)
            check_name(self.name, what="scenario name")
        if not (math.isfinite(self.duration) and self.duration > 0):
            raise ConfigError(f"must be a finite number > 0 s, got {self.duration}", key="duration")
        if not (math.isfinite(self.dt) and MIN_DT <= self.dt <= 0.1):
            raise ConfigError(f"must be in [{MIN_DT:g}, 0.1] s, got {self.dt}", key="dt")
        n = self.duration / self.dt
        if n > MAX_STEPS:
            raise ConfigError(
                f"{self.duration:g} s at dt = {self.dt:g} s is {n:.3g} steps; a run has at most "
                f"{MAX_STEPS:,} ({MAX_STEPS * self.dt:g} s at this dt), whose series alone "
                f"take about {SERIES_BYTES_PER_JOINT_STEP * MAX_STEPS / 1e9:.1f} GB per joint",
                key="duration",
            )
        if abs(n - round(n)) > 1e-6:
            raise ConfigError(
                f"duration {self.duration} s is not a whole number of steps of dt = {self.dt} s",
                key="duration",
            )
        for i, d in enumerate(self.disturbances):
            if d.t >= self.duration:
                raise ConfigError(
                    f"onset {d.t} s is outside the run [0, {self.duration}) s",
                    key=f"disturbances[{i}].t",
                )
        for i, f in enumerate(self.faults):
            if not 0 <= f.t < self.duration:
                raise ConfigError(
                    f"onset {f.t} s is outside the run [0, {self.duration}) s",
                    key=f"faults[{i}].t",
                )

    @property
    def n_steps(self) -> int:
        """Number of control steps, ``duration / dt``."""
        return int(round(self.duration / self.dt))

    @classmethod
    def load(cls, name_or_path: str | Path) -> Scenario:
        """Load a shipped scenario by name, or a scenario file by path.

        Args:
            name_or_path: A name from :func:`available_scenarios` or a path to a
                ``.toml`` file.

        Raises:
            ConfigError: Unknown name (listing the shipped ones), unreadable
                TOML, or an unknown, missing or mistyped key (naming its path).
        """
        path = resolve_file(data_dir("datasets"), name_or_path, "scenario")
        return cls.from_dict(read_toml(path), source=str(path))

    @classmethod
    def for_robot(cls, robot: str | os.PathLike[str] | Robot, **overrides: Any) -> Scenario:
        """A fault-free scenario for any arm, derived from its URDF (:mod:`fdi.derive`).

        Args:
            robot: A name :func:`fdi.robot.available_robots` lists, a URDF path or a
                loaded :class:`~fdi.robot.Robot`.
            **overrides: Scenario fields to set; ``duration``, ``dt`` and ``seed``
                are used by the derivation, whose checks cover the run.

        Raises:
            ConfigError: An unknown field, or no trajectory within the limits.
            RobotLoadError: The robot does not load.
        """
        from fdi.derive import derive_scenario

        fields = {f.name for f in dataclasses.fields(cls)}
        unknown = sorted(set(overrides) - fields)
        if unknown:
            raise ConfigError(
                f"unknown scenario field {unknown[0]!r}; valid: {', '.join(sorted(fields))}",
                key=unknown[0],
            )
        keys = ("duration", "dt", "seed")
        derivation = derive_scenario(robot, **{k: overrides[k] for k in keys if k in overrides})
        scenario = cls.from_dict(
            derivation.table, source=f"derived from {derivation.table['robot']}"
        )
        return scenario.replace(**{k: v for k, v in overrides.items() if k not in keys})

    @classmethod
    def from_dict(cls, data: dict[str, Any], *, source: str = "<dict>") -> Scenario:
        """Build a scenario from a parsed table (see :meth:`load` for errors).

        The TOML arrays of tables ``[[disturbance]]`` and ``[[fault]]`` map to
        ``disturbances`` and ``faults``; ``plant.mismatch = "ideal"`` is the ideal arm.
        """
        data = dict(data)
        if isinstance(data.get("robot"), dict):
            if "robot_options" in data:
                raise ConfigError(
                    "give the robot's options in its table or as robot_options, not both",
                    key="robot",
                    source=source,
                )
            data["robot"], data["robot_options"] = _robot_table(data["robot"], source)
        plant = data.get("plant")
        if isinstance(plant, dict) and isinstance(plant.get("mismatch"), str):
            if plant["mismatch"] != "ideal":
                raise ConfigError(
                    f"expected a table or 'ideal', got {plant['mismatch']!r}",
                    key="plant.mismatch",
                    source=source,
                )
            data["plant"] = {**plant, "mismatch": IDEAL}
        for one, many in (("disturbance", "disturbances"), ("fault", "faults")):
            if one in data:
                if many in data:
                    raise ConfigError(
                        f"give either [[{one}]] tables or {many}, not both",
                        key=one,
                        source=source,
                    )
                data[many] = data.pop(one)
        if "faults" in data:
            faults = data["faults"]
            if not isinstance(faults, list | tuple):
                raise ConfigError(
                    f"expected an array of tables, got {type(faults).__name__}",
                    key="faults",
                    source=source,
                )
            data["faults"] = tuple(
                f
                if isinstance(f, FaultSpec)
                else fault_from_dict(f, key=f"faults[{i}]", source=source)
                for i, f in enumerate(faults)
            )
        return from_dict(cls, data, source=source)

    def to_dict(self) -> dict[str, Any]:
        """The scenario as plain JSON/TOML-compatible values (round-trips :meth:`from_dict`)."""
        out: dict[str, Any] = to_dict(self)
        options = out.pop("robot_options")
        if self.robot_options != RobotOptions():
            table = {"name": self.robot, "tool_frame": options["tool_frame"]}
            if self.robot_options.locked:
                table["locked"] = self.robot_options.locked_map
            out["robot"] = table
        return drop_none(out)

    def to_toml(self) -> str:
        """The scenario as TOML text; :meth:`from_toml` of it gives an equal scenario."""
        return _toml.dumps(self.to_dict())

    def to_json(self) -> str:
        """The scenario as JSON text; ``from_dict(json.loads(text))`` gives it back."""
        return json.dumps(self.to_dict(), ensure_ascii=False)

    @classmethod
    def from_toml(cls, text: str, *, source: str = "<toml>") -> Scenario:
        """Build a scenario from TOML text, e.g. a run log's ``scenario`` record.

        Raises:
            ConfigError: On invalid TOML or any error of :meth:`from_dict`.
        """
        return cls.from_dict(_toml.loads(text, source=source), source=source)

    def replace(self, **changes: Any) -> Scenario:
        """A copy with some fields changed (``dataclasses.replace``)."""
        return dataclasses.replace(self, **changes)

    def ideal(self) -> Scenario:
        """A copy whose simulated arm is exactly the model, for validation.

        ``plant.mismatch`` is ideal, the drive passes the command through, the
        friction does not drift, the observers read the command exactly
        (``sensors.torque.kind = "command"``) and run on the nominal model
        (``diagnosis.model = "nominal"``): there is nothing to identify. The rest of
        the diagnosis stays, its robust residual evaluation included
        (``diagnosis.plain()`` turns that off).
        """
        return self.replace(
            plant=dataclasses.replace(
                self.plant,
                mismatch=IDEAL,
                drive=DriveSpec(),
                friction_drift=FrictionDriftSpec(),
            ),
            sensors=dataclasses.replace(self.sensors, torque=TorqueSensingSpec()),
            diagnosis=dataclasses.replace(self.diagnosis, model="nominal"),
        )

    def within_model_family(self) -> Scenario:
        """A copy whose true arm stays inside the identified model's family, for comparison.

        The drawn inertias, viscous and Coulomb friction, tool and delay stay; the
        Stribeck, offset and load terms, the friction drift and the drive's
        low-pass and rate limit go, and the observers read the command
        (``sensors.torque.kind = "command"``).
        """
        mismatch = dataclasses.replace(self.plant.mismatch, stribeck=(), offset=(), load=())
        plant = dataclasses.replace(
            self.plant, mismatch=mismatch, drive=DriveSpec(), friction_drift=FrictionDriftSpec()
        )
        sensors = dataclasses.replace(self.sensors, torque=TorqueSensingSpec())
        return self.replace(plant=plant, sensors=sensors)

    def pin_arm(self) -> Scenario:
        """A copy whose arm seed is resolved, so that copies with other seeds keep this arm.

        The ideal arm, or one with an explicit ``plant.mismatch.seed``, is returned as is.
        """
        spec = self.plant.mismatch
        if spec.ideal or spec.seed is not None:
            return self
        mismatch = spec.pinned(self.seed)
        return self.replace(plant=dataclasses.replace(self.plant, mismatch=mismatch))


def available_scenarios() -> list[str]:
    """Names of the scenarios shipped in ``datasets/``."""
    return list_names("datasets", ".toml")


def _robot_table(table: dict[str, Any], source: str) -> tuple[Any, RobotOptions]:
    """``(name, options)`` of a ``[robot]`` table: ``name``, ``tool_frame``, ``locked``."""
    unknown = sorted(set(table) - {"name", "tool_frame", "locked"})
    if unknown:
        raise ConfigError(
            f"unknown key {unknown[0]!r}; valid: name, tool_frame, locked",
            key=f"robot.{unknown[0]}",
            source=source,
        )
    if "name" not in table:
        raise ConfigError("the [robot] table needs a name", key="robot.name", source=source)
    tool = table.get("tool_frame")
    if tool is not None and not isinstance(tool, str):
        raise ConfigError(
            f"expected a frame name, got {tool!r}", key="robot.tool_frame", source=source
        )
    locked = table.get("locked", {})
    if not isinstance(locked, dict):
        raise ConfigError(
            f"expected a table of joint = position, got {locked!r}",
            key="robot.locked",
            source=source,
        )
    pairs = []
    for joint, value in sorted(locked.items()):
        if isinstance(value, bool) or not isinstance(value, int | float):
            raise ConfigError(
                f"expected a position in rad or m, got {value!r}",
                key=f"robot.locked.{joint}",
                source=source,
            )
        pairs.append((str(joint), float(value)))
    try:
        options = RobotOptions(tool_frame=tool, locked=tuple(pairs))
    except ConfigError as e:
        raise ConfigError(e.detail, key=e.key, source=source) from e
    return table["name"], options


def _positive(obj: object, names: tuple[str, ...]) -> None:
    for name in names:
        value = getattr(obj, name)
        values = value if isinstance(value, tuple) else (value,)
        for v in values:
            if v is not None and not v > 0:
                raise ConfigError(f"must be > 0, got {value}", key=name)
