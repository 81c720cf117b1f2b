"""Which runs a campaign makes: its fault grid, sampling, fault-free runs and split.

The ``[faults]``, ``[sampling]``, ``[nominal]`` and ``[split]`` tables of a campaign
file (the whole file is :class:`fdi.campaign.spec.CampaignSpec`'s).
"""

from __future__ import annotations

import enum
import math
from dataclasses import dataclass
from typing import Any

from fdi._fields import validated
from fdi.campaign.size_axis import SizeUnit, size_axes, size_values
from fdi.errors import ConfigError
from fdi.faults.sizing import NOISE_SIZED
from fdi.faults.spec import FaultClass, fault_keys, fault_kind, fault_types

__all__ = [
    "DEFAULT_SENSOR_SIZES",
    "FaultGrid",
    "NominalSpec",
    "SamplingMode",
    "SamplingSpec",
    "SplitSpec",
]

#: Sensor fault sizes of a fraction grid, in σ of the measurement noise: 1 to 100 σ,
#: log-spaced (a 1 mrad bias is about 41 σ of a 17-bit encoder with 2e-5 rad noise).
DEFAULT_SENSOR_SIZES = (1.0, 3.16, 10.0, 31.6, 100.0)

#: Keys of a fault that the grid sets itself (not allowed in ``faults.options``).
_GRID_KEYS = ("type", "t", "joint", "size")


class SamplingMode(enum.Enum):
    """How the faulty runs are drawn from the grid."""

    GRID = "grid"
    RANDOM = "random"


@validated
@dataclass(frozen=True)
class FaultGrid:
    """The fault dimensions of a campaign.

    Attributes:
        types: Fault type names; ``"all"`` or a class name (``"actuator"``,
            ``"sensor"``, ``"external"``, ``"model_change"``) stands for its types.
        joints: Joint indices from 1; empty means every joint of the robot.
        sizes: Sizes in ``unit``: a list, or ``{log = [lo, hi], n = N}`` for ``N``
            log-spaced sizes (held as the tuple of values).
        unit: The unit of ``sizes``.
        by_type: Per fault type name, its own size axis: a table of ``unit`` and
            ``sizes`` (held as ``{name: (unit, values)}``).
        onset: Onset range ``[first, last]``, s.
        onsets: Grid points over the onset range, ends included (1: its midpoint).
        duration: Fault window, s; ``None`` keeps the fault until the end of the run.
        repeats: Runs per grid point, each with its own noise seed (:mod:`fdi.campaign.seeds`).
        sensor_unit: How a ``fraction`` grid sizes the sensor faults a fraction would size
            by the joint's range (:data:`fdi.faults.sizing.NOISE_SIZED`: bias, noise,
            drift): ``"noise"`` (default) gives them ``sensor_sizes`` in σ of the
            fault-free measurement noise; ``"grid"`` the grid's own axis. A ``by_type``
            axis, or a grid in another unit, sizes them as it says.
        sensor_sizes: Their sizes in measurement-noise σ (a list or a log table).
        options: Per fault type name, extra keys of its faults (e.g.
            ``{"external_sine": {"frequency": 2.0}}``).
    """

    types: tuple[str, ...] = ("all",)
    joints: tuple[int, ...] = ()
    sizes: Any = (0.05,)
    unit: SizeUnit = SizeUnit.FRACTION
    by_type: Any = None
    onset: tuple[float, float] = (1.0, 1.0)
    onsets: int = 1
    duration: float | None = None
    repeats: int = 1
    sensor_unit: str = "noise"
    sensor_sizes: Any = DEFAULT_SENSOR_SIZES
    options: Any = None

    def __post_init__(self) -> None:
        if not self.types:
            raise ConfigError("is empty: the fault grid would hold no run", key="types")
        self.fault_types()  # checks the names
        for i, j in enumerate(self.joints):
            if j < 1:
                raise ConfigError(f"joint indices start at 1, got {j}", key=f"joints[{i}]")
        object.__setattr__(self, "sizes", size_values(self.sizes, self.unit, "sizes"))
        object.__setattr__(self, "by_type", size_axes(self.by_type, self.unit))
        if self.sensor_unit not in ("noise", "grid"):
            raise ConfigError(
                f"must be 'noise' or 'grid', got {self.sensor_unit!r}", key="sensor_unit"
            )
        object.__setattr__(
            self, "sensor_sizes", size_values(self.sensor_sizes, SizeUnit.NOISE, "sensor_sizes")
        )
        lo, hi = self.onset
        if not (math.isfinite(lo) and math.isfinite(hi) and 0.0 <= lo <= hi):
            raise ConfigError(
                f"must be [first, last] with 0 <= first <= last s, got {list(self.onset)}",
                key="onset",
            )
        if self.onsets < 1:
            raise ConfigError(f"must be >= 1, got {self.onsets}", key="onsets")
        if self.repeats < 1:
            raise ConfigError(f"must be >= 1, got {self.repeats}", key="repeats")
        if self.duration is not None and not (math.isfinite(self.duration) and self.duration > 0):
            raise ConfigError(f"must be > 0 s, got {self.duration}", key="duration")
        self._check_options()

    def fault_types(self) -> tuple[str, ...]:
        """The fault types, groups expanded, in taxonomy order without repeats."""
        every = fault_types()
        groups = {c.value: [t for t in every if fault_kind(t).fault_class is c] for c in FaultClass}
        chosen: set[str] = set()
        for i, name in enumerate(self.types):
            if name == "all":
                chosen.update(every)
            elif name in groups:
                chosen.update(groups[name])
            else:
                try:
                    chosen.add(fault_kind(name).name)
                except ValueError as e:
                    raise ConfigError(
                        f"unknown fault type {name!r}; valid: all, "
                        + ", ".join(list(groups) + list(every)),
                        key=f"types[{i}]",
                    ) from e
        return tuple(t for t in every if t in chosen)

    def onset_times(self) -> tuple[float, ...]:
        """Grid onsets, s: ``onsets`` evenly spaced points over the range (1: the midpoint)."""
        lo, hi = self.onset
        if self.onsets == 1:
            return ((lo + hi) / 2.0,)
        step = (hi - lo) / (self.onsets - 1)
        return tuple(lo + i * step for i in range(self.onsets))

    def size_axis(self, fault_type: str) -> tuple[SizeUnit, tuple[float, ...]]:
        """The unit and sizes of one type's faults.

        Its ``by_type`` axis; else, for a sensor type of :data:`NOISE_SIZED` in a
        ``fraction`` grid with ``sensor_unit = "noise"``, ``sensor_sizes`` in
        measurement-noise σ; else the grid's.
        """
        table = (self.by_type or {}).get(fault_type)
        if table is None:
            if (
                fault_type in NOISE_SIZED
                and self.unit is SizeUnit.FRACTION
                and self.sensor_unit == "noise"
            ):
                return SizeUnit.NOISE, tuple(self.sensor_sizes)
            return self.unit, self.sizes
        return SizeUnit(table["unit"]), tuple(table["sizes"])

    def type_options(self, fault_type: str) -> dict[str, Any]:
        """Extra keys of the faults of one type."""
        return dict((self.options or {}).get(fault_type, {}))

    def _check_options(self) -> None:
        if self.options is None:
            return
        if not isinstance(self.options, dict):
            raise ConfigError("expected a table of fault type -> table of keys", key="options")
        for name, table in self.options.items():
            ft = fault_kind(name, key=f"options.{name}").name
            if not isinstance(table, dict):
                raise ConfigError("expected a table of fault keys", key=f"options.{name}")
            required, optional = fault_keys(ft)
            valid = [k for k in (*required, *optional) if k not in _GRID_KEYS]
            for k in table:
                if k not in valid:
                    raise ConfigError(
                        f"{ft} takes no key {k!r} here; valid: {', '.join(valid) or '(none)'}"
                        + (
                            " (type, t, joint and size come from the grid)"
                            if k in _GRID_KEYS
                            else ""
                        ),
                        key=f"options.{name}.{k}",
                    )


@validated
@dataclass(frozen=True)
class SamplingSpec:
    """Grid or random sampling of the faulty runs.

    Attributes:
        mode: ``grid``: every combination of type, joint, size, onset and repeat;
            ``random``: ``count`` runs, each drawing a type, joint and size from
            the grid's lists and an onset uniformly in its range.
        count: Number of faulty runs in random mode.
        seed: Seed of the random draws.
    """

    mode: SamplingMode = SamplingMode.GRID
    count: int = 0
    seed: int = 0

    def __post_init__(self) -> None:
        if self.mode is SamplingMode.RANDOM and self.count < 1:
            raise ConfigError(f"random sampling needs count >= 1, got {self.count}", key="count")
        if self.mode is SamplingMode.GRID and self.count != 0:
            raise ConfigError("count applies to mode = 'random' only", key="count")
        if self.seed < 0:
            raise ConfigError(f"must be >= 0, got {self.seed}", key="seed")


@validated
@dataclass(frozen=True)
class NominalSpec:
    """Fault-free runs kept in the dataset.

    Attributes:
        runs: Number of fault-free runs per controller, each with its own noise seed.
    """

    runs: int = 0

    def __post_init__(self) -> None:
        if self.runs < 0:
            raise ConfigError(f"must be >= 0, got {self.runs}", key="runs")


@validated
@dataclass(frozen=True)
class SplitSpec:
    """Train/test split of the runs.

    Attributes:
        test_fraction: Share of the runs in the ``test`` split, in [0, 1).
        seed: Seed of the assignment (drawn once per run of the plan).
    """

    test_fraction: float = 0.2
    seed: int = 0

    def __post_init__(self) -> None:
        if not (math.isfinite(self.test_fraction) and 0.0 <= self.test_fraction < 1.0):
            raise ConfigError(f"must be in [0, 1), got {self.test_fraction}", key="test_fraction")
        if self.seed < 0:
            raise ConfigError(f"must be >= 0, got {self.seed}", key="seed")
