"""The fault kinds: one :class:`FaultKind` record per fault type, and the key of a registered one.

A fault type is declared once, as a :class:`FaultKind` entry (the shipped ones in
:mod:`fdi.faults.table`, a user's registered with
:data:`fdi.faults.FAULTS`, also ``fdi.FAULTS``): its class, its pinned label
code, its keys with their units and meaning, its size rule, the family that
injects it, the relative size its checks use, and its documentation. Parsing,
validation, sizing, the schedule, campaign planning and ``fdi faults`` read the
entry; nothing else names a type.

A fault's ``type`` is its kind's name, a plain string (``"actuator_bias"``,
also :attr:`FaultType.ACTUATOR_BIAS`); :func:`fdi.faults.fault_kind` gives the
entry of a name, :func:`fdi.faults.fault_types` every registered name in code order.

Label codes: 0 (:data:`HEALTHY`) is a healthy joint; every kind pins its own code
in 1..127 (labels are ``int8``), which never changes once a dataset holds it, so
inserting a kind never renumbers stored labels.
"""

from __future__ import annotations

import enum
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any, ClassVar, Literal, Protocol

if TYPE_CHECKING:  # pragma: no cover - annotations only
    from fdi.faults.spec import FaultSpec
    from fdi.robot import Robot

__all__ = [
    "HEALTHY",
    "MAX_CODE",
    "FaultClass",
    "FaultFamily",
    "FaultKey",
    "FaultKind",
    "FaultType",
    "SizeRule",
    "Stage",
    "Target",
]

#: Label code of a healthy joint.
HEALTHY = 0
#: Largest label code (labels are ``int8``).
MAX_CODE = 127

#: Where a fault acts: its ``joint``; a collision's link (``link`` or the child link of
#: ``joint``), labelling every joint that carries it; the tool (end-effector) frame,
#: labelling every joint that carries it.
Target = Literal["joint", "link", "tool"]


class Stage(enum.Enum):
    """Where in the step a fault family applies (see :mod:`fdi.faults.family`)."""

    ACTUATOR = "actuator"
    SENSOR = "sensor"
    EXTERNAL = "external"
    FRICTION = "friction"
    PLANT = "plant"


class FaultFamily(Protocol):
    """The class that injects the faults of some kinds (see :mod:`fdi.faults.family`)."""

    STAGE: ClassVar[Stage]

    def __init__(self, items: Any, ctx: Any) -> None: ...

    def reset(self) -> None:
        """Forget latched values before a new run."""

    def enter(self, on: Any) -> None:
        """Take the active mask ``(E,)`` of the segment being entered."""


class FaultClass(enum.Enum):
    """Where a fault enters the loop (the classes isolation tells apart)."""

    ACTUATOR = "actuator"
    SENSOR = "sensor"
    EXTERNAL = "external"
    MODEL_CHANGE = "model_change"


@dataclass(frozen=True)
class FaultKey:
    """A key a fault type takes beyond ``type`` and ``t``.

    Attributes:
        name: The key, a field of :class:`~fdi.faults.FaultSpec`.
        unit: Its unit (``""`` for a name or a count).
        meaning: What it sets, in a few words.
        required: Whether the type needs it.
    """

    name: str
    unit: str
    meaning: str
    required: bool = False


@dataclass(frozen=True)
class SizeRule:
    """How a fault type is sized: its valid range, and a relative size turned into its unit.

    Attributes:
        valid: Test of ``size`` (``None`` when the type has no ``size`` key, e.g.
            friction, sized through ``viscous``).
        valid_text: The valid range with its unit, for error messages.
        relative: ``(fraction, robot, joint) -> value`` of :attr:`key` for a
            relative size ``fraction`` in (0, 1] at joint ``joint`` (from 0), see
            :func:`fdi.faults.sizing.fault_size`.
        relative_text: The formula of :attr:`relative`, e.g. ``"f τ_j"``.
        key: The key a relative size sets (``size``, or ``viscous`` for friction).
        per_joint: Whether :attr:`relative` reads the joint (else it is called with 0
            and no joint is needed).
    """

    valid: Callable[[float], bool] | None
    valid_text: str
    relative: Callable[[float, Robot, int], float]
    relative_text: str
    key: str = "size"
    per_joint: bool = True


@dataclass(frozen=True, eq=False)
class FaultKind:
    """One fault type: the single place it is declared.

    Attributes:
        name: The type's name in scenario files and on the command line.
        fault_class: Where it enters the loop.
        code: Its ground-truth label code, pinned (1..127; 0 is healthy).
        family: The class that injects it (see :mod:`fdi.faults.family`); one
            instance per schedule applies every fault of the kinds naming it.
        keys: Its keys beyond ``type`` and ``t`` (``duration`` is optional unless
            listed as required).
        size: Its size rule, or ``None`` for a type without a size.
        default_size: Relative size in (0, 1] its examples and conformance check
            use (``None`` for a type without a size).
        target: Where it acts (``joint``, ``link`` or ``tool``, see :data:`Target`).
        grid: Keys a campaign grid fills when it gives none (e.g. a sine's frequency).
        check: Further test of a spec, raising :class:`~fdi.errors.ConfigError` with
            the key relative to the fault's table.
        check_run: Further test against the robot and the control period:
            ``(spec, robot, joint from 0 or None, dt)``, raising like ``check``.
        doc: Its effect in the window, as an equation.
    """

    name: str
    fault_class: FaultClass
    code: int
    family: type[FaultFamily]
    keys: tuple[FaultKey, ...] = ()
    size: SizeRule | None = None
    default_size: float | None = None
    target: Target = "joint"
    grid: Mapping[str, Any] = field(default_factory=dict)
    check: Callable[[FaultSpec], None] | None = None
    check_run: Callable[[FaultSpec, Robot, int | None, float], None] | None = None
    doc: str = ""

    def keys_of(self, *, required: bool) -> tuple[str, ...]:
        """Names of the required or optional keys, ``type``, ``t`` and ``duration`` included."""
        own = tuple(k.name for k in self.keys if k.required == required)
        if required:
            return ("type", "t") + own
        req = {k.name for k in self.keys if k.required}
        return tuple(k for k in dict.fromkeys(("duration",) + own) if k not in req)

    def describe(self) -> str:
        """The line ``fdi faults`` prints: class, code, keys with units, size range."""
        units = {"t": "s", "duration": "s"} | {k.name: k.unit for k in self.keys}
        required, optional = (
            [f"{n} [{units[n]}]" if units.get(n) else n for n in self.keys_of(required=r)]
            for r in (True, False)
        )
        keys = ", ".join(required) + (f" (optional: {', '.join(optional)})" if optional else "")
        size = f"; size: {self.size.valid_text}" if self.size is not None else ""
        return f"{self.fault_class.value}; code {self.code}; keys {keys}{size}"


# -- a fault type is its kind's name ---------------------------------------------------------


class FaultType:
    """The names of the shipped fault types: ``FaultType.ACTUATOR_BIAS == "actuator_bias"``.

    A fault's type is the name of a registered kind (:data:`fdi.FAULTS`), a plain
    ``str``; these are the shipped names as constants. Every registered name, a
    plugin's too, in code order: :func:`fault_types`.
    """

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
