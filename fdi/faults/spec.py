"""Fault specifications, and the registry of the fault kinds they name.

A :class:`FaultSpec` is one fault as a user declares it, in a scenario's
``[[fault]]`` table or on the command line (``actuator_bias:joint=2,t=1.0,size=5``).
It carries no robot: :func:`fdi.faults.validate_faults` resolves joint names and
links against a :class:`~fdi.robot.Robot` and checks the onset against the run.

Common keys: ``type``; ``t`` (onset, s, required); ``duration`` (s, absent =
permanent); ``joint`` (index from 1 or joint name); ``size`` (the natural unit of
the fault). Which keys a type takes, its size range and its label code are in its
:class:`~fdi.faults.kinds.FaultKind` entry (the shipped ones, with their
equations and units, in :mod:`fdi.faults.table`; ``fdi faults`` lists them).

A new fault type is one module (its family, see :mod:`fdi.faults.family`) and
one entry, registered with :data:`FAULTS` (also ``fdi.FAULTS``; the API of every
plugin family, :class:`fdi.plugins.Registry`)::

    from fdi.faults import FAULTS, FaultClass, FaultKind
    FAULTS.register(FaultKind("torque_doubling", FaultClass.ACTUATOR, code=100,
                              family=DoublingFaults, keys=(...), ...))

after which it parses, validates, sizes, plans, runs, labels and lists like a
shipped one (``with FAULTS.registered(kind):`` for a block).
"""

from __future__ import annotations

import dataclasses
import enum
import math
import re
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

from fdi._fields import validated
from fdi.errors import ConfigError, PluginError
from fdi.faults.kinds import HEALTHY, MAX_CODE, FaultClass, FaultKind, FaultType, Stage
from fdi.plugins import Registry

__all__ = [
    "FAULTS",
    "FRICTION_EPSILON",
    "HEALTHY",
    "FaultClass",
    "FaultSpec",
    "FaultType",
    "SensorChannel",
    "fault_keys",
    "fault_kind",
    "fault_kinds",
    "fault_type_of_code",
    "fault_types",
]

#: Default velocity scale ε of the smoothed Coulomb term coulomb·tanh(v / ε), rad/s.
FRICTION_EPSILON = 1e-2


class SensorChannel(enum.Enum):
    """Which measured signal a sensor fault corrupts."""

    POSITION = "position"
    VELOCITY = "velocity"
    BOTH = "both"


def fault_keys(fault_type: str) -> tuple[tuple[str, ...], tuple[str, ...]]:
    """Keys a fault type takes: ``(required, optional)``, common keys included.

    ``type`` and ``t`` are always required and ``duration`` is optional unless the
    type's entry requires it (``external_impulse`` does).
    """
    kind = fault_kind(fault_type)
    return kind.keys_of(required=True), kind.keys_of(required=False)


@validated
@dataclass(frozen=True)
class FaultSpec:
    """One fault of a scenario (see the module docstring for every type's keys and units).

    Attributes:
        type: The fault type: the name of a registered kind (e.g. ``"actuator_bias"``).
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

    type: str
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
        # Types, enums, 3-vectors and finiteness are checked by @validated around this.
        required, optional = fault_keys(self.type)
        given = {f.name for f in dataclasses.fields(self) if getattr(self, f.name) is not None}
        for name in [n for n in required if n not in given] + sorted(
            given - set(required) - set(optional)
        ):
            does = "needs" if name in required else "does not take"
            raise ConfigError(
                f"{self.type} {does} {name}; its keys: {_key_list(self.type)}", key=name
            )
        if self.t < 0:
            raise ConfigError(f"onset must be >= 0 s, got {self.t}", key="t")
        if self.duration is not None and not self.duration > 0:
            raise ConfigError(
                f"must be > 0 s (or absent for a permanent fault), got {self.duration}",
                key="duration",
            )
        rule = self.kind.size
        if self.size is not None and rule is not None and rule.valid is not None:
            if not rule.valid(self.size):
                raise ConfigError(
                    f"{self.type} size {self.size} is outside its valid range: {rule.valid_text}",
                    key="size",
                )
        if self.probability is not None and not 0.0 < self.probability <= 1.0:
            raise ConfigError(f"must be in (0, 1], got {self.probability}", key="probability")
        if self.seed is not None and self.seed < 0:
            raise ConfigError(f"must be an integer >= 0, got {self.seed!r}", key="seed")
        for name, unit, low in (
            ("frequency", "Hz", False),
            ("epsilon", "rad/s", False),
            ("viscous", "N·m·s/rad", True),
            ("coulomb", "N·m", True),
        ):
            value = getattr(self, name)
            if value is not None and not (value >= 0 if low else value > 0):
                raise ConfigError(f"must be {'>=' if low else '>'} 0 {unit}, got {value}", key=name)
        if self.direction is not None and not any(self.direction):
            raise ConfigError(
                "must be a nonzero world-frame vector, got [0, 0, 0]", key="direction"
            )
        check = self.kind.check
        if check is not None:
            check(self)

    # -- derived values ------------------------------------------------------------------------

    @property
    def kind(self) -> FaultKind:
        """The registry entry of the fault's type."""
        return fault_kind(self.type)

    @property
    def fault_class(self) -> FaultClass:
        """The fault's class."""
        return self.kind.fault_class

    @property
    def code(self) -> int:
        """Ground-truth label code of the fault's type (pinned in its entry)."""
        return self.kind.code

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


def _key_list(fault_type: str) -> str:
    required, optional = fault_keys(fault_type)
    return ", ".join(required) + (" (optional: " + ", ".join(optional) + ")" if optional else "")


# -- the registry of fault kinds ----------------------------------------------------------------

_NAME = re.compile(r"[a-z][a-z0-9_]*")
_SPEC_KEYS = {f.name for f in dataclasses.fields(FaultSpec)} - {"type", "t"}
_TARGETS = ("joint", "link", "tool")


def _admit(kind: Any, registry: Registry[FaultKind]) -> FaultKind:
    """``kind`` checked against the registry.

    Raises:
        PluginError: On a code already taken, a code outside 1..127 (0 is
            healthy), a key that is not a field of :class:`FaultSpec`, a family
            without a :class:`~fdi.faults.family.Stage`, or a bad target (each
            naming the entry's field and what would be valid).
    """
    if not isinstance(kind, FaultKind):
        raise PluginError(f"fault kind {kind!r}: names a {type(kind).__name__}, not a FaultKind")

    def refuse(message: str, key: str) -> PluginError:
        return PluginError(message, key=key, source=f"fault kind {kind.name!r}")

    if not (isinstance(kind.name, str) and _NAME.fullmatch(kind.name)):
        raise refuse(f"expected a lower-case name ([a-z][a-z0-9_]*), got {kind.name!r}", "name")
    if isinstance(kind.code, bool) or not isinstance(kind.code, int):
        raise refuse(f"expected an integer, got {kind.code!r}", "code")
    if not 1 <= kind.code <= MAX_CODE:
        raise refuse(f"must be in 1..{MAX_CODE} (0 is healthy), got {kind.code}", "code")
    taken = {k.code: k.name for k in registry.entries() if k.name != kind.name}
    if kind.code in taken:
        free = min(c for c in range(1, MAX_CODE + 1) if c not in taken)
        raise refuse(
            f"code {kind.code} is taken by {taken[kind.code]}; codes are pinned, take a free "
            f"one (the lowest is {free})",
            "code",
        )
    if not isinstance(kind.fault_class, FaultClass):
        valid = ", ".join(c.value for c in FaultClass)
        raise refuse(
            f"expected a FaultClass, got {kind.fault_class!r}; valid: {valid}", "fault_class"
        )
    for key in kind.keys:
        if key.name not in _SPEC_KEYS:
            valid = ", ".join(sorted(_SPEC_KEYS))
            raise refuse(f"key {key.name!r} is not a fault key; valid: {valid}", "keys")
    if not isinstance(getattr(kind.family, "STAGE", None), Stage):
        valid = ", ".join(f"Stage.{s.name}" for s in Stage)
        raise refuse(f"family {kind.family!r} has no STAGE; valid: {valid}", "family")
    if kind.target not in _TARGETS:
        raise refuse(f"unknown target {kind.target!r}; valid: {', '.join(_TARGETS)}", "target")
    return kind


#: The fault kinds, by name, in registration order (the order families of one stage
#: apply; the shipped ones, :mod:`fdi.faults.table`, first).
FAULTS: Registry[FaultKind] = Registry(
    "fault kind",
    "fdi.faults",
    name_of=lambda k: k.name,
    admit=_admit,
    shipped_in="fdi.faults.table",
)


def fault_kind(fault_type: str, *, key: str = "type", source: str = "") -> FaultKind:
    """The entry of a registered fault type (loading the ``fdi.faults`` entry points on a miss).

    Raises:
        ConfigError: For a name that no registered kind has (a ``ValueError``), listing
            the valid ones; ``key`` and ``source`` say where the name was read.
    """
    table: Mapping[str, FaultKind] = FAULTS.by_name
    if isinstance(fault_type, str) and fault_type not in table:
        FAULTS.load_plugins()
    kind = table.get(fault_type) if isinstance(fault_type, str) else None
    if kind is None:
        raise ConfigError(
            f"unknown fault type {fault_type!r}; valid: {', '.join(table)}", key=key, source=source
        )
    return kind


def fault_kinds() -> tuple[FaultKind, ...]:
    """Every registered kind, in code order."""
    return tuple(sorted(FAULTS.entries(), key=lambda k: k.code))


def fault_types() -> tuple[str, ...]:
    """Every registered fault type's name, in code order."""
    return tuple(k.name for k in fault_kinds())


def fault_type_of_code(code: int) -> str:
    """The fault type of a ground-truth label code.

    Raises:
        ValueError: For 0 (healthy) or a code that names no type, listing the codes in use.
    """
    codes = sorted(k.code for k in FAULTS.entries())
    for kind in FAULTS.entries():
        if kind.code == code:
            return kind.name
    # The codes in use, runs written a..b.
    runs: list[list[int]] = []
    for c in codes:
        if runs and c == runs[-1][-1] + 1:
            runs[-1].append(c)
        else:
            runs.append([c])
    valid = ", ".join(str(r[0]) if len(r) == 1 else f"{r[0]}..{r[-1]}" for r in runs) or "none"
    raise ValueError(f"label code {code} names no fault type; valid: {valid}")
