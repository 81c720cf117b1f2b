"""Motion families of a campaign, and the scenario its model and thresholds are fitted on.

A campaign may evaluate the diagnosis on motions its fitting never saw: ``fit``
names the scenario that the model is identified on, the Kalman intensity fitted
on and the detector thresholds calibrated on (:mod:`fdi.campaign.fits`: one
:func:`fdi.fit` with each run's controller, handed to every run), and each
``[families.NAME]`` table is one set of runs on its own motion or arm, merged over
the base scenario::

    scenario = "arm2dof-nominal"         # base of every family
    fit = "arm2dof-nominal"              # fitted on this one's motion and arm

    [families.slow]                      # the base ellipse at 0.8x its rate
    description = "..."
    trajectory = { omega = 0.6283 }      # merged over the base's [trajectory]
    [families.friction-low.plant.mismatch]
    viscous = [15.485, 4.94]             # merged over the base's [plant]
    [families.payload.faults]            # this family's grid (default: the campaign's)
    types = ["payload"]
    [families.payload.nominal]           # its fault-free runs (default: the campaign's)
    runs = 0

The fitting scenario takes the campaign's ``[controller]``, ``[sensors]`` and
``[diagnosis]`` tables (the runs' diagnosis, fitted elsewhere), but keeps its
own motion, duration and arm. Every run of a family has its own noise seed,
drawn from its identity with the family's name in it (:mod:`fdi.campaign.seeds`).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

from fdi._config import from_dict, to_dict
from fdi.campaign.grid import FaultGrid, NominalSpec
from fdi.errors import ConfigError

if TYPE_CHECKING:
    from fdi.campaign.spec import CampaignSpec
    from fdi.scenario import Scenario

__all__ = [
    "MotionFamily",
    "campaign_scenario",
    "families_dict",
    "family_scenario",
    "fit_scenario",
    "merged",
    "parse_families",
    "with_tables",
]


@dataclass(frozen=True)
class MotionFamily:
    """One set of runs of a campaign on its own motion or arm.

    Attributes:
        description: Free text (the motion, in words).
        duration: Run length override, s.
        trajectory: Table merged over the base scenario's ``trajectory``.
        plant: Table merged over the base scenario's ``plant`` (e.g. the true arm's
            friction under ``mismatch``).
        faults: This family's fault grid; ``None`` takes the campaign's.
        nominal: This family's fault-free runs; ``None`` takes the campaign's.
    """

    description: str = ""
    duration: float | None = None
    trajectory: Any = None
    plant: Any = None
    faults: FaultGrid | None = None
    nominal: NominalSpec | None = None

    def __post_init__(self) -> None:
        for name in ("trajectory", "plant"):
            value = getattr(self, name)
            if value is not None and not isinstance(value, dict):
                raise ConfigError(
                    f"expected a table, got {type(value).__name__} {value!r}", key=name
                )
        if self.duration is not None and not (math.isfinite(self.duration) and self.duration > 0):
            raise ConfigError(f"must be > 0 s, got {self.duration}", key="duration")

    def overrides(self) -> dict[str, Any]:
        """The scenario keys this family sets: ``duration``, ``trajectory``, ``plant``."""
        out = {"duration": self.duration, "trajectory": self.trajectory, "plant": self.plant}
        return {k: v for k, v in out.items() if v is not None}


def parse_families(value: Any, source: str = "") -> dict[str, MotionFamily] | None:
    """The ``families`` table as ``{name: MotionFamily}`` (``None`` when absent).

    Raises:
        ConfigError: On a value that is not a table of tables, an empty table, a
            name with ``/`` or whitespace, or a bad key of a family (naming
            ``families.NAME.KEY``).
    """
    if value is None:
        return None
    if not isinstance(value, dict) or not value:
        raise ConfigError(
            "expected a non-empty table of families: [families.NAME] tables",
            key="families",
            source=source,
        )
    out: dict[str, MotionFamily] = {}
    for name, table in value.items():
        if isinstance(table, MotionFamily):
            out[name] = table
            continue
        if not name or any(c in name for c in "/ \t"):
            raise ConfigError(
                f"must be a name without '/' or spaces, got {name!r}",
                key=f"families.{name}",
                source=source,
            )
        if not isinstance(table, dict):
            raise ConfigError(
                f"expected a table, got {type(table).__name__} {table!r}",
                key=f"families.{name}",
                source=source,
            )
        out[name] = from_dict(MotionFamily, table, key=f"families.{name}", source=source)
    return out


def families_dict(families: dict[str, MotionFamily] | None) -> dict[str, Any] | None:
    """The families as plain TOML/JSON values."""
    if families is None:
        return None
    return {name: to_dict(f) for name, f in families.items()}


def family_scenario(
    base: Scenario, name: str | None, family: MotionFamily, source: str
) -> Scenario:
    """The base scenario with a family's duration, trajectory and plant merged over it."""
    from fdi.scenario import Scenario

    data = base.to_dict()
    for key, value in family.overrides().items():
        data[key] = merged(data.get(key, {}), value) if isinstance(value, dict) else value
    try:
        return Scenario.from_dict(data, source=f"{source}: families.{name}")
    except ConfigError as e:
        raise ConfigError(e.detail, key=f"families.{name}.{e.key}", source=source) from e


def fit_scenario(spec: CampaignSpec, base: Scenario, source: str) -> Scenario:
    """The scenario the fitting runs on: ``fit`` (or the base) with the campaign's tables.

    Raises:
        ConfigError: On an unknown scenario, or one of another robot or control period
            than the runs'.
    """
    from fdi.scenario import Scenario

    if not spec.fit:
        return base
    data = with_tables(
        campaign_scenario(spec, spec.fit, "fit", source).to_dict(),
        spec,
        ("controller", "sensors", "diagnosis"),
    )
    data["faults"] = []
    data["name"] = f"{spec.name}-fit"
    fit = Scenario.from_dict(data, source=source).pin_arm()
    for key in ("robot", "robot_options", "dt"):
        if getattr(fit, key) != getattr(base, key):
            raise ConfigError(
                f"the fitting scenario {spec.fit!r} has {key} {getattr(fit, key)!r}, "
                f"the runs {getattr(base, key)!r}: fit on a scenario of the runs' {key}",
                key="fit",
                source=source,
            )
    return fit


def campaign_scenario(spec: CampaignSpec, name: str, key: str, source: str) -> Scenario:
    """The scenario a campaign names under ``key``: a file beside its own, else shipped.

    Raises:
        ConfigError: Naming ``key`` when the scenario cannot be loaded.
    """
    from fdi.scenario import Scenario

    local = spec.base_dir / name
    try:
        return Scenario.load(local if local.is_file() else name)
    except ConfigError as e:
        raise ConfigError(f"{key}: {e}", key=key, source=source) from e


def with_tables(data: dict[str, Any], spec: CampaignSpec, keys: tuple[str, ...]) -> dict[str, Any]:
    """A scenario table ``data`` with the campaign's tables under ``keys`` merged over it."""
    for key in keys:
        table = getattr(spec, key)
        if table is not None:
            data[key] = merged(data.get(key, {}), table)
    return data


def merged(base: Any, over: dict[str, Any]) -> dict[str, Any]:
    """``over`` merged into the table ``base``, sub-tables merged key by key."""
    out = dict(base) if isinstance(base, dict) else {}
    for k, v in over.items():
        out[k] = merged(out.get(k), v) if isinstance(v, dict) else v
    return out
