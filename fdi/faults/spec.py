"""Fault specifications: the taxonomy, the keys each fault takes, and their units.

A :class:`FaultSpec` is one fault as a user declares it, in a scenario's
``[[fault]]`` table or on the command line (``actuator_bias:joint=2,t=1.0,size=5``).
It carries no robot: :func:`fdi.faults.validate_faults` resolves joint names and
links against a :class:`~fdi.robot.Robot` and checks the onset against the run.

Common keys: ``type``; ``t`` (onset, s, required); ``duration`` (s, absent =
permanent); ``joint`` (index from 1 or joint name); ``size`` (the natural unit of
the fault). Per type: its effect in the window, then ``size`` with its valid
range, then its other keys (``t`` and ``duration`` always apply)::

    actuator        (tau: torque delivered for the command tau_cmd)
    actuator_bias          tau = tau_cmd + size          N·m, nonzero        joint
    loss_of_effectiveness  tau = (1 - size) tau_cmd      lost fraction (0, 1]  joint
    actuator_stuck         tau = tau(k0), held           no size             joint
    actuator_saturation    tau = clip(tau, -size, size)  N·m, (0, effort)    joint
    sensor          (y: measured position, or velocity with channel = velocity)
    sensor_bias            y = y + size                  rad, nonzero        joint, channel
    sensor_drift           y = y + size (t - t0)         rad/s, nonzero      joint, channel
    sensor_freeze          y = y(k0), held               no size             joint, channel
    sensor_noise           y = y + size n, n ~ N(0, 1)   rad, > 0            joint, channel, seed
    sensor_dropout         y = NaN w.p. probability      no size             joint, channel,
                                                                             probability, seed
    sensor_gain            y = (1 + size) y              (-1, inf), nonzero  joint, channel
    external        (tau_ext: torque on the plant)
    external_impulse       half-sine, peak size          N·m, nonzero        joint, duration*
    external_step          tau_ext = size                N·m, nonzero        joint
    external_sine          size sin(2 pi f (t - t0) + phase)  N·m, > 0       joint, frequency, phase
    collision              J_p(q)^T size d / |d|         N, > 0              direction, point,
                                                                             link or joint
    model_change    (the true plant differs from the nominal model)
    payload                size kg at the end-effector   kg, > 0             (none)
    friction               -(viscous v + coulomb tanh(v / epsilon))          joint, viscous,
                                                                             coulomb, epsilon

(* required.) The impulse is ``size sin(pi (i + 1/2) / N)`` at the ``i``-th of
the window's ``N`` steps; the collision force ``size d / |d|`` acts at ``point``
of the link, ``J_p`` being that point's Jacobian.

Units of the per-type keys: ``channel`` is ``position`` (default), ``velocity``
or ``both``; ``probability`` in (0, 1] (default 1: every sample lost);
``seed`` an integer (default: the scenario's seed); ``frequency`` Hz;
``phase`` rad (default 0); ``direction`` a world-frame vector (normalised);
``point`` m in the link's frame (default its origin); ``link`` a link or frame
name (default the end-effector frame; ``joint`` instead names the joint's child
link); ``viscous`` N·m·s/rad ≥ 0; ``coulomb`` N·m ≥ 0 (at least one > 0);
``epsilon`` rad/s > 0 (default :data:`FRICTION_EPSILON`). On the velocity
channel read rad/s for rad and rad/s² for rad/s; on a prismatic joint N for N·m
and m for rad.

Ground-truth label codes (per step and joint, see :class:`FaultType.code`): 0 is
healthy, otherwise 1 + the type's position in :class:`FaultType`:

====  =========================  ====  =========================
code  type                       code  type
====  =========================  ====  =========================
1     actuator_bias              9     sensor_dropout
2     loss_of_effectiveness      10    sensor_gain
3     actuator_stuck             11    external_impulse
4     actuator_saturation        12    external_step
5     sensor_bias                13    external_sine
6     sensor_drift               14    collision
7     sensor_freeze              15    payload
8     sensor_noise               16    friction
====  =========================  ====  =========================
"""

from __future__ import annotations

import dataclasses
import enum
import math
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

from fdi.errors import ConfigError

__all__ = [
    "FRICTION_EPSILON",
    "HEALTHY",
    "FaultClass",
    "FaultSpec",
    "FaultType",
    "SensorChannel",
    "fault_keys",
]

#: Label code of a healthy joint.
HEALTHY = 0

#: Default velocity scale ε of the smoothed Coulomb term coulomb·tanh(v / ε), rad/s.
FRICTION_EPSILON = 1e-2


class FaultClass(enum.Enum):
    """Where a fault enters the loop (the classes isolation tells apart)."""

    ACTUATOR = "actuator"
    SENSOR = "sensor"
    EXTERNAL = "external"
    MODEL_CHANGE = "model_change"


class FaultType(enum.Enum):
    """The fault taxonomy; the value is the name used in scenario files and on the CLI."""

    ACTUATOR_BIAS = "actuator_bias"
    LOSS_OF_EFFECTIVENESS = "loss_of_effectiveness"
    ACTUATOR_STUCK = "actuator_stuck"
    ACTUATOR_SATURATION = "actuator_saturation"
    SENSOR_BIAS = "sensor_bias"
    SENSOR_DRIFT = "sensor_drift"
    SENSOR_FREEZE = "sensor_freeze"
    SENSOR_NOISE = "sensor_noise"
    SENSOR_DROPOUT = "sensor_dropout"
    SENSOR_GAIN = "sensor_gain"
    EXTERNAL_IMPULSE = "external_impulse"
    EXTERNAL_STEP = "external_step"
    EXTERNAL_SINE = "external_sine"
    COLLISION = "collision"
    PAYLOAD = "payload"
    FRICTION = "friction"

    @property
    def code(self) -> int:
        """Ground-truth label code: 1 + the position in this Enum (0 is healthy)."""
        return _CODES[self]

    @classmethod
    def from_code(cls, code: int) -> FaultType:
        """The type of a label code (1..16).

        Raises:
            ValueError: For 0 (healthy) or a code that names no type.
        """
        for member, c in _CODES.items():
            if c == code:
                return member
        raise ValueError(f"label code {code} names no fault type; valid: 1..{len(_CODES)}")

    @property
    def fault_class(self) -> FaultClass:
        """The class of the fault (actuator, sensor, external, model change)."""
        if self.value.startswith("actuator_") or self is FaultType.LOSS_OF_EFFECTIVENESS:
            return FaultClass.ACTUATOR
        if self.value.startswith("sensor_"):
            return FaultClass.SENSOR
        if self.value.startswith("external_") or self is FaultType.COLLISION:
            return FaultClass.EXTERNAL
        return FaultClass.MODEL_CHANGE


_CODES = {member: i + 1 for i, member in enumerate(FaultType)}


class SensorChannel(enum.Enum):
    """Which measured signal a sensor fault corrupts."""

    POSITION = "position"
    VELOCITY = "velocity"
    BOTH = "both"


_T = FaultType
_SENSOR = ("joint", "channel")
# Keys beyond type, t and duration: (required, optional).
_KEYS: dict[FaultType, tuple[tuple[str, ...], tuple[str, ...]]] = {
    _T.ACTUATOR_BIAS: (("joint", "size"), ()),
    _T.LOSS_OF_EFFECTIVENESS: (("joint", "size"), ()),
    _T.ACTUATOR_STUCK: (("joint",), ()),
    _T.ACTUATOR_SATURATION: (("joint", "size"), ()),
    _T.SENSOR_BIAS: (("joint", "size"), ("channel",)),
    _T.SENSOR_DRIFT: (("joint", "size"), ("channel",)),
    _T.SENSOR_FREEZE: (("joint",), ("channel",)),
    _T.SENSOR_NOISE: (("joint", "size"), ("channel", "seed")),
    _T.SENSOR_DROPOUT: (("joint",), ("channel", "probability", "seed")),
    _T.SENSOR_GAIN: (("joint", "size"), ("channel",)),
    _T.EXTERNAL_IMPULSE: (("joint", "size", "duration"), ()),
    _T.EXTERNAL_STEP: (("joint", "size"), ()),
    _T.EXTERNAL_SINE: (("joint", "size", "frequency"), ("phase",)),
    _T.COLLISION: (("size", "direction"), ("link", "joint", "point")),
    _T.PAYLOAD: (("size",), ()),
    _T.FRICTION: (("joint",), ("viscous", "coulomb", "epsilon")),
}


def _nonzero(x: float) -> bool:
    return x != 0.0


def _positive(x: float) -> bool:
    return x > 0.0


# Valid range of size per type: (test, description with the unit).
_SIZE_RANGE: dict[FaultType, tuple[Callable[[float], bool], str]] = {
    _T.ACTUATOR_BIAS: (_nonzero, "any nonzero torque, N·m"),
    _T.LOSS_OF_EFFECTIVENESS: (lambda x: 0.0 < x <= 1.0, "(0, 1], the fraction of torque lost"),
    _T.ACTUATOR_SATURATION: (_positive, "> 0 N·m, the reduced torque limit"),
    _T.SENSOR_BIAS: (_nonzero, "any nonzero offset, rad (rad/s on the velocity channel)"),
    _T.SENSOR_DRIFT: (_nonzero, "any nonzero rate, rad/s (rad/s² on the velocity channel)"),
    _T.SENSOR_NOISE: (_positive, "> 0, a standard deviation in rad (rad/s on velocity)"),
    _T.SENSOR_GAIN: (
        lambda x: x > -1.0 and x != 0.0,
        "(-1, 0) or (0, inf), the relative gain error: y = (1 + size) y",
    ),
    _T.EXTERNAL_IMPULSE: (_nonzero, "any nonzero peak torque, N·m"),
    _T.EXTERNAL_STEP: (_nonzero, "any nonzero torque, N·m"),
    _T.EXTERNAL_SINE: (_positive, "> 0 N·m, the amplitude"),
    _T.COLLISION: (_positive, "> 0 N, the force magnitude (the sign is in direction)"),
    _T.PAYLOAD: (_positive, "> 0 kg"),
}

_COMMON = ("type", "t", "duration")


def fault_keys(fault_type: FaultType) -> tuple[tuple[str, ...], tuple[str, ...]]:
    """Keys a fault type takes: ``(required, optional)``, common keys included.

    ``type`` and ``t`` are always required and ``duration`` is optional except
    for ``external_impulse``, which requires it.
    """
    required, optional = _KEYS[fault_type]
    req = ("type", "t") + required
    opt = tuple(k for k in ("duration",) + optional if k not in req)
    return req, opt


@dataclass(frozen=True)
class FaultSpec:
    """One fault of a scenario (see the module docstring for every type's keys and units).

    Attributes:
        type: The fault type (a :class:`FaultType` or its name).
        t: Onset, s from the start of the run.
        duration: Length of the fault window, s; ``None`` means until the end of the run.
        joint: Joint index from 1, or joint name.
        size: Magnitude in the fault's natural unit.
        channel: Sensor faults: the corrupted signal (default position).
        probability: ``sensor_dropout``: chance that a sample of the window is lost.
        seed: Random faults: seed of their draws (default: the scenario's seed).
        frequency: ``external_sine``: frequency, Hz.
        phase: ``external_sine``: phase at onset, rad.
        link: ``collision``: link or frame the force acts on.
        point: ``collision``: point of application in the link frame, m.
        direction: ``collision``: force direction in the world frame (normalised).
        viscous: ``friction``: added viscous coefficient, N·m·s/rad.
        coulomb: ``friction``: added Coulomb torque, N·m.
        epsilon: ``friction``: velocity scale of the smoothed Coulomb term, rad/s.

    Raises:
        ConfigError: On a key the type does not take or lacks, a negative or zero
            duration, or a value outside its valid range (the error names the
            key relative to the fault's table and the valid range).
    """

    type: FaultType
    t: float
    duration: float | None = None
    joint: int | str | None = None
    size: float | None = None
    channel: SensorChannel | None = None
    probability: float | None = None
    seed: int | None = None
    frequency: float | None = None
    phase: float | None = None
    link: str | None = None
    point: tuple[float, float, float] | None = None
    direction: tuple[float, float, float] | None = None
    viscous: float | None = None
    coulomb: float | None = None
    epsilon: float | None = None

    def __post_init__(self) -> None:
        if not isinstance(self.type, FaultType):
            try:
                object.__setattr__(self, "type", FaultType(self.type))
            except ValueError as e:
                raise ConfigError(
                    f"unknown fault type {self.type!r}; valid: "
                    + ", ".join(m.value for m in FaultType),
                    key="type",
                ) from e
        if isinstance(self.channel, str):
            try:
                object.__setattr__(self, "channel", SensorChannel(self.channel))
            except ValueError as e:
                raise ConfigError(
                    f"unknown channel {self.channel!r}; valid: "
                    + ", ".join(m.value for m in SensorChannel),
                    key="channel",
                ) from e
        for name in ("point", "direction"):
            value = getattr(self, name)
            if value is not None:
                vec = tuple(float(x) for x in value)
                if len(vec) != 3:
                    raise ConfigError(f"expected 3 numbers, got {len(vec)}", key=name)
                object.__setattr__(self, name, vec)
        self._check_keys()
        self._check_values()

    def _check_keys(self) -> None:
        required, optional = fault_keys(self.type)
        given = {f.name for f in dataclasses.fields(self) if getattr(self, f.name) is not None}
        for name in required:
            if name not in given:
                raise ConfigError(
                    f"{self.type.value} needs {name}; its keys: {_key_list(self.type)}", key=name
                )
        for name in sorted(given - set(required) - set(optional)):
            raise ConfigError(
                f"{self.type.value} does not take {name}; its keys: {_key_list(self.type)}",
                key=name,
            )
        if self.type is FaultType.COLLISION and self.link is not None and self.joint is not None:
            raise ConfigError(
                "a collision takes link or joint (its child link), not both", key="joint"
            )

    def _check_values(self) -> None:
        _finite(self.t, "t", "s")
        if self.t < 0:
            raise ConfigError(f"onset must be >= 0 s, got {self.t}", key="t")
        if self.duration is not None:
            _finite(self.duration, "duration", "s")
            if not self.duration > 0:
                raise ConfigError(
                    f"must be > 0 s (or absent for a permanent fault), got {self.duration}",
                    key="duration",
                )
        if self.joint is not None and (
            isinstance(self.joint, bool) or not isinstance(self.joint, int | str)
        ):
            raise ConfigError(
                f"expected a joint index from 1 or a joint name, got {self.joint!r}", key="joint"
            )
        if self.size is not None:
            _finite(self.size, "size", "")
            test, valid = _SIZE_RANGE[self.type]
            if not test(self.size):
                raise ConfigError(
                    f"{self.type.value} size {self.size} is outside its valid range: {valid}",
                    key="size",
                )
        if self.probability is not None and not 0.0 < self.probability <= 1.0:
            raise ConfigError(f"must be in (0, 1], got {self.probability}", key="probability")
        if self.seed is not None and (
            isinstance(self.seed, bool) or not isinstance(self.seed, int) or self.seed < 0
        ):
            raise ConfigError(f"must be an integer >= 0, got {self.seed!r}", key="seed")
        for name, unit in (("frequency", "Hz"), ("epsilon", "rad/s")):
            value = getattr(self, name)
            if value is not None and not (math.isfinite(value) and value > 0):
                raise ConfigError(f"must be > 0 {unit}, got {value}", key=name)
        if self.phase is not None:
            _finite(self.phase, "phase", "rad")
        for name, unit in (("viscous", "N·m·s/rad"), ("coulomb", "N·m")):
            value = getattr(self, name)
            if value is not None and not (math.isfinite(value) and value >= 0):
                raise ConfigError(f"must be >= 0 {unit}, got {value}", key=name)
        if self.type is FaultType.FRICTION and not (
            (self.viscous or 0.0) > 0 or (self.coulomb or 0.0) > 0
        ):
            raise ConfigError(
                "friction needs viscous > 0 N·m·s/rad or coulomb > 0 N·m", key="viscous"
            )
        for name in ("point", "direction"):
            vec = getattr(self, name)
            if vec is not None and not all(math.isfinite(x) for x in vec):
                raise ConfigError(f"must be finite, got {list(vec)}", key=name)
        if self.direction is not None and not any(self.direction):
            raise ConfigError(
                "must be a nonzero world-frame vector, got [0, 0, 0]", key="direction"
            )

    # -- derived values ------------------------------------------------------------------------

    @property
    def fault_class(self) -> FaultClass:
        """The fault's class."""
        return self.type.fault_class

    @property
    def code(self) -> int:
        """Ground-truth label code of the fault's type."""
        return self.type.code

    @property
    def end(self) -> float:
        """End of the window, s (infinity when permanent)."""
        return math.inf if self.duration is None else self.t + self.duration

    @property
    def sensor_channel(self) -> SensorChannel:
        """The corrupted signal of a sensor fault (position when not given)."""
        return self.channel or SensorChannel.POSITION

    @property
    def dropout_probability(self) -> float:
        """Chance of a lost sample in a dropout window (1 when not given)."""
        return 1.0 if self.probability is None else self.probability

    @property
    def friction_epsilon(self) -> float:
        """Velocity scale of the smoothed Coulomb term, rad/s."""
        return FRICTION_EPSILON if self.epsilon is None else self.epsilon

    def to_dict(self) -> dict[str, Any]:
        """The keys that are set, as plain TOML/JSON values (round-trips through from_dict)."""
        out: dict[str, Any] = {}
        for f in dataclasses.fields(self):
            value = getattr(self, f.name)
            if value is None:
                continue
            if isinstance(value, enum.Enum):
                value = value.value
            elif isinstance(value, tuple):
                value = list(value)
            out[f.name] = value
        return out


def _key_list(fault_type: FaultType) -> str:
    required, optional = fault_keys(fault_type)
    return ", ".join(required) + (" (optional: " + ", ".join(optional) + ")" if optional else "")


def _finite(value: float, key: str, unit: str) -> None:
    if isinstance(value, bool) or not isinstance(value, int | float) or not math.isfinite(value):
        where = f" in {unit}" if unit else ""
        raise ConfigError(f"expected a finite number{where}, got {value!r}", key=key)
