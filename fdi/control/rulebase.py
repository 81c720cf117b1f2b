"""Fuzzy rule bases for the self-tuning PID, loaded from TOML into frozen dataclasses.

A rule base maps the scaled joint error ``E = k_e e`` and error rate
``EC = k_ec ec`` to three normalised gain increments through three rule tables
(one per gain). The file format (see ``control/liu7x7.toml``)::

    name = "liu7x7"
    description = "..."

    [e]                         # input: joint error e, rad
    universe = [-3.0, 3.0]      # symmetric
    range = 0.05                # |e| = 0.05 rad maps to the universe edge: E = e * 3 / 0.05
    sets = [
      { name = "NB", mf = "trapmf", points = [-3.0, -3.0, -3.0, -2.0] },
      { name = "NM", mf = "trimf", points = [-3.0, -2.0, -1.0] },
      ...
    ]

    [ec]                        # input: joint error rate ec, rad/s (same keys)
    [output]                    # output sets shared by the three tables (universe, sets)

    [kp]                        # likewise [ki] and [kd]
    scale = 0.1                 # dKp = out * scale * Kp0
    min = 0.5                   # Kp is clamped to [min * Kp0, max * Kp0]
    max = 1.5
    table = [                   # one row per e set (in order), one label per ec set
      "PB PB PM PM PS ZO ZO",
      ...
    ]

Inputs are clipped to their universe before inference. Membership functions
are ``trimf``/``trapmf`` (:mod:`fdi.control.membership`).
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np
from numpy.typing import NDArray

from fdi._config import from_dict, read_toml
from fdi._data import data_dir, list_names, resolve_file
from fdi.control.membership import MembershipFunction, MFKind
from fdi.errors import ConfigError

__all__ = [
    "FuzzySet",
    "FuzzyVariable",
    "GainRules",
    "InputVariable",
    "RuleBase",
    "load_rule_base",
    "rule_base_names",
]

GAIN_NAMES = ("kp", "ki", "kd")


@dataclass(frozen=True)
class FuzzySet:
    """One labelled fuzzy set.

    Attributes:
        name: Label used in the rule tables, e.g. ``"NB"``.
        mf: Shape, ``"trimf"`` or ``"trapmf"``.
        points: Break points in universe units (3 for ``trimf``, 4 for ``trapmf``).
    """

    name: str
    mf: MFKind
    points: tuple[float, ...]

    def __post_init__(self) -> None:
        if not self.name or any(ch.isspace() for ch in self.name):
            raise ConfigError(f"set name must be a non-empty word, got {self.name!r}", key="name")
        self.function  # noqa: B018 - validates the points

    @property
    def function(self) -> MembershipFunction:
        """The membership function."""
        return MembershipFunction(self.mf, self.points)


@dataclass(frozen=True)
class FuzzyVariable:
    """A universe of discourse with its labelled sets.

    Attributes:
        universe: ``(low, high)`` in universe units.
        sets: The sets in label order (rows/columns of the rule tables follow it).
    """

    universe: tuple[float, float]
    sets: tuple[FuzzySet, ...]

    def __post_init__(self) -> None:
        lo, hi = self.universe
        if not lo < hi:
            raise ConfigError(f"needs low < high, got [{lo}, {hi}]", key="universe")
        if not self.sets:
            raise ConfigError("needs at least one set", key="sets")
        seen: set[str] = set()
        for i, s in enumerate(self.sets):
            if s.name in seen:
                raise ConfigError(f"duplicate set name {s.name!r}", key=f"sets[{i}].name")
            seen.add(s.name)
            a, b, c, d = s.function.trapezoid
            if b > hi or c < lo:
                raise ConfigError(
                    f"set {s.name!r} has its peak or plateau [{b}, {c}] outside the universe "
                    f"[{lo}, {hi}]",
                    key=f"sets[{i}].points",
                )

    @property
    def labels(self) -> tuple[str, ...]:
        """Set names in order."""
        return tuple(s.name for s in self.sets)

    @property
    def functions(self) -> tuple[MembershipFunction, ...]:
        """Membership functions in label order."""
        return tuple(s.function for s in self.sets)


@dataclass(frozen=True)
class InputVariable(FuzzyVariable):
    """An input: a symmetric universe and the physical value at its edge.

    Attributes:
        range: Physical magnitude (rad for ``e``, rad/s for ``ec``) mapped to the
            universe edge; the scaling factor is ``k = high / range``.
    """

    range: float

    def __post_init__(self) -> None:
        super().__post_init__()
        lo, hi = self.universe
        if lo != -hi:
            raise ConfigError(
                f"an input universe must be symmetric, got [{lo}, {hi}]", key="universe"
            )
        if not self.range > 0:
            raise ConfigError(f"must be > 0, got {self.range}", key="range")

    @property
    def scale(self) -> float:
        """Scaling factor ``k`` from physical value to universe units: ``E = k e``."""
        return self.universe[1] / self.range


@dataclass(frozen=True)
class GainRules:
    """The rule table and scaling of one gain increment.

    The defuzzified output ``out`` (output-universe units) gives
    ``dK = out * scale * K0`` and ``K = clip(K0 + dK, min * K0, max * K0)``.

    Attributes:
        table: One string per ``e`` set (in order), holding one output label per
            ``ec`` set, separated by spaces.
        scale: Output scaling, relative to the base gain ``K0``.
        min: Lower gain bound, relative to ``K0``.
        max: Upper gain bound, relative to ``K0``.
    """

    table: tuple[str, ...]
    scale: float
    min: float
    max: float

    def __post_init__(self) -> None:
        if not self.scale >= 0:
            raise ConfigError(f"must be >= 0, got {self.scale}", key="scale")
        if not 0 <= self.min <= 1:
            raise ConfigError(f"must be in [0, 1] (relative to K0), got {self.min}", key="min")
        if not self.max >= 1:
            raise ConfigError(f"must be >= 1 (relative to K0), got {self.max}", key="max")

    @property
    def rows(self) -> tuple[tuple[str, ...], ...]:
        """The table as labels, ``rows[i][j]`` for ``e`` set ``i`` and ``ec`` set ``j``."""
        return tuple(tuple(row.split()) for row in self.table)


@dataclass(frozen=True)
class RuleBase:
    """A complete rule base: two inputs, shared output sets, three gain tables.

    Attributes:
        name: Short name (the file stem for shipped rule bases).
        e: The error input, rad.
        ec: The error-rate input, rad/s.
        output: Output sets shared by the three tables.
        kp: Rules of the proportional gain increment.
        ki: Rules of the integral gain increment.
        kd: Rules of the derivative gain increment.
        description: Free text, including where the tables come from.
    """

    name: str
    e: InputVariable
    ec: InputVariable
    output: FuzzyVariable
    kp: GainRules
    ki: GainRules
    kd: GainRules
    description: str = ""

    def __post_init__(self) -> None:
        lo, hi = self.output.universe
        for i, s in enumerate(self.output.sets):
            a, b, c, d = s.function.trapezoid
            # The exact centroid assumes a continuous aggregated membership.
            if (a == b and lo < a < hi) or (c == d and lo < d < hi):
                raise ConfigError(
                    f"output set {s.name!r} has a vertical edge inside the universe "
                    f"[{lo}, {hi}]; only the universe edges may be vertical",
                    key=f"output.sets[{i}].points",
                )
        n_e, n_ec = len(self.e.sets), len(self.ec.sets)
        valid = set(self.output.labels)
        for g in GAIN_NAMES:
            rows = getattr(self, g).rows
            if len(rows) != n_e:
                raise ConfigError(
                    f"needs {n_e} rows (one per e set {' '.join(self.e.labels)}), got {len(rows)}",
                    key=f"{g}.table",
                )
            for i, row in enumerate(rows):
                if len(row) != n_ec:
                    raise ConfigError(
                        f"needs {n_ec} labels (one per ec set {' '.join(self.ec.labels)}), "
                        f"got {len(row)}: {' '.join(row)!r}",
                        key=f"{g}.table[{i}]",
                    )
                for label in row:
                    if label not in valid:
                        raise ConfigError(
                            f"unknown output label {label!r}; valid: "
                            f"{', '.join(self.output.labels)}",
                            key=f"{g}.table[{i}]",
                        )

    def gain_rules(self) -> tuple[GainRules, GainRules, GainRules]:
        """The rules of ``(kp, ki, kd)`` in that order."""
        return (self.kp, self.ki, self.kd)

    def table_indices(self) -> NDArray[np.int64]:
        """Output set indices, shape ``(3, n_e, n_ec)`` for ``(kp, ki, kd)``."""
        index = {label: k for k, label in enumerate(self.output.labels)}
        return np.array(
            [[[index[lab] for lab in row] for row in g.rows] for g in self.gain_rules()],
            dtype=np.int64,
        )

    @classmethod
    def from_dict(cls, data: dict, *, source: str = "<dict>") -> RuleBase:
        """Build a rule base from a parsed TOML table.

        Raises:
            ConfigError: On an unknown, missing or mistyped key, an unknown
                label or a table of the wrong shape, naming the key path.
        """
        return from_dict(cls, data, source=source)


def rule_base_names() -> list[str]:
    """Names of the shipped rule bases (files ``control/*.toml``)."""
    return list_names("control", ".toml")


def load_rule_base(name_or_path: str | Path) -> RuleBase:
    """Load a shipped rule base by name, or a rule base file by path.

    Args:
        name_or_path: A name from :func:`rule_base_names` (e.g. ``"liu7x7"``) or
            a path to a ``.toml`` file.

    Raises:
        ConfigError: Unknown name (listing the shipped ones), unreadable TOML, or
            invalid content (naming the key path and file).
    """
    path = resolve_file(data_dir("control"), name_or_path, "rule base")
    data = read_toml(path)
    data.setdefault("name", path.stem)
    return RuleBase.from_dict(data, source=str(path))
