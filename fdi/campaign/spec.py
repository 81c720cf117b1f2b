"""Campaign specifications: a grid or a random sample of fault scenarios, loaded from TOML.

A campaign starts from a base scenario and overrides parts of it, then lists the
runs to make: fault-free runs and faulty runs drawn from a fault grid::

    name = "arm2dof-faults"
    scenario = "arm2dof-nominal"         # base scenario: shipped name, or path beside this file
    # robot = "ur5"                      # alone (no scenario): the scenario derived from its
    #                                    # URDF (fdi.Scenario.for_robot); with one: an override
    duration = 10.0                      # optional overrides of the base scenario
    seed = 1                             # campaign seed: each run's noise seed derives from it
    deadline = 0.2                       # detection deadline after onset, s (report, MDF)
    controllers = ["fuzzy_pid"]          # one copy of every run per controller kind

    [trajectory]                         # tables merged over the base scenario's
    [controller]
    [sensors]
    [plant]                              # [plant.mismatch] too: the true arm
    [diagnosis]                          # observers and detectors (see fdi.monitor.spec)

    [faults]
    types = ["all"]                      # fault types, or "all" / "actuator" / "sensor" / ...
    joints = []                          # joint indices from 1; [] = every joint
    sizes = [0.02, 0.05, 0.2]            # sizes in `unit`; or log-spaced: {log = [lo, hi], n = 8}
    unit = "fraction"                    # "fraction", "natural" or "sigma" (fdi.campaign.size_axis)
    onset = [2.0, 6.0]                   # onset range, s
    onsets = 2                           # grid points over the onset range (ends included)
    duration = 2.0                       # fault window, s; absent = until the end of the run
    repeats = 1                          # runs per grid point, each its own noise draw
    sensor_unit = "noise"                # sensor bias/noise/drift of a fraction grid: in σ of
    sensor_sizes = [1, 3.16, 10, 31.6, 100]  # the measurement noise ("grid": the grid's axis)
    [faults.options.external_sine]       # extra keys of one type's faults
    frequency = 2.0
    [faults.by_type.loss_of_effectiveness]   # another size axis for one type
    unit = "natural"
    sizes = {log = [0.005, 0.5], n = 8}

    [sampling]
    mode = "random"                      # "grid" (every combination) or "random"
    count = 500                          # random: number of faulty runs
    seed = 7

    [nominal]
    runs = 20                            # fault-free runs kept in the dataset, per controller

    [diagnosis]
    calibration_runs = 4                 # fault-free runs for the detector thresholds

    [split]
    test_fraction = 0.2                  # share of runs in the test split
    seed = 0

    fit = "arm2dof-nominal"              # fit model and thresholds on this scenario instead
    [families.slow]                      # sets of runs on other motions (fdi.campaign.families)
    trajectory = {omega = 0.6283}

Every key is checked when the file is loaded; an unknown key, a wrong type or an
empty grid is a :class:`~fdi.errors.ConfigError` naming the key path.
"""

from __future__ import annotations

import hashlib
import json
import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from fdi._config import drop_none, from_dict, read_toml, to_dict
from fdi._data import data_dir, resolve_file
from fdi._fields import validated
from fdi._output import check_name
from fdi.analysis.scoring import DEADLINE_S
from fdi.campaign.grid import (
    DEFAULT_SENSOR_SIZES,
    FaultGrid,
    NominalSpec,
    SamplingMode,
    SamplingSpec,
    SplitSpec,
)
from fdi.campaign.size_axis import SizeUnit
from fdi.errors import ConfigError

__all__ = [
    "DEFAULT_SENSOR_SIZES",
    "CampaignSpec",
    "FaultGrid",
    "NominalSpec",
    "SamplingMode",
    "SamplingSpec",
    "SizeUnit",
    "SplitSpec",
    "available_campaigns",
    "load_campaign",
]


@validated
@dataclass(frozen=True)
class CampaignSpec:
    """A fault-injection campaign (see the module docstring for the TOML form).

    Attributes:
        name: Campaign name (the dataset's name).
        scenario: Base scenario: a shipped name or a path (relative to the spec file);
            empty: the scenario derived from ``robot``'s URDF (:meth:`Scenario.for_robot`).
        description: Free text for the dataset card.
        robot: Robot override; alone, the robot whose derived scenario is the base.
        duration: Run length override, s.
        dt: Control period override, s.
        seed: Campaign seed: each run's noise seed derives from it and the run's
            identity (:mod:`fdi.campaign.seeds`).
        deadline: Detection deadline after onset, s: the dataset report's detection
            probability and MDF count a fault detected within it
            (:data:`fdi.analysis.scoring.DEADLINE_S` by default).
        controllers: Controller kinds; each run is made once per kind (empty: the base's).
        trajectory: Table merged over the base scenario's ``trajectory``.
        controller: Table merged over the base scenario's ``controller``.
        sensors: Table merged over the base scenario's ``sensors``.
        plant: Table merged over the base scenario's ``plant`` (``mismatch`` included;
            ``mismatch = "ideal"`` replaces it).
        diagnosis: Table merged over the base scenario's ``diagnosis``.
        faults: The fault grid; ``None`` for a campaign of fault-free runs.
        sampling: Grid or random sampling of the faulty runs.
        nominal: Fault-free runs in the dataset.
        calibration: Not a key any more: the number of fault-free calibration runs
            is the scenario's ``diagnosis.calibration_runs`` (set it in ``[diagnosis]``);
            given, it is an error naming that key.
        split: Train/test split.
        fit: The scenario (shipped name or path) the model, the Kalman intensity and
            the thresholds are fitted on, with the campaign's controller, sensors and
            diagnosis tables; ``None``: the base scenario after the overrides.
        families: ``{name: MotionFamily}``: sets of runs on their own motion or arm
            (:mod:`fdi.campaign.families`); ``None``: one set, the base scenario's.
        source: Where the spec was loaded from (set by :func:`load_campaign`).
    """

    name: str
    scenario: str = ""
    description: str = ""
    robot: str | None = None
    duration: float | None = None
    dt: float | None = None
    seed: int = 0
    deadline: float = DEADLINE_S
    controllers: tuple[str, ...] = ()
    trajectory: Any = None
    controller: Any = None
    sensors: Any = None
    plant: Any = None
    diagnosis: Any = None
    faults: FaultGrid | None = None
    sampling: SamplingSpec = field(default_factory=SamplingSpec)
    nominal: NominalSpec = field(default_factory=NominalSpec)
    calibration: Any = None
    split: SplitSpec = field(default_factory=SplitSpec)
    fit: str | None = None
    families: Any = None
    source: str = ""

    def __post_init__(self) -> None:
        check_name(self.name, what="campaign name")
        if not self.scenario and not self.robot:
            raise ConfigError(
                'name a base scenario, or a robot to derive one from (robot = "ur5")',
                key="scenario",
            )
        for name in ("trajectory", "controller", "sensors", "plant", "diagnosis"):
            value = getattr(self, name)
            if value is not None and not isinstance(value, dict):
                raise ConfigError(
                    f"expected a table, got {type(value).__name__} {value!r}", key=name
                )
        if self.calibration is not None:
            raise ConfigError(
                "the [calibration] table is replaced by the scenario's "
                "diagnosis.calibration_runs: write [diagnosis] calibration_runs = N "
                "(N >= 1 fault-free runs; a base scenario that names diagnosis.calibration "
                "uses that file)",
                key="calibration",
            )
        if self.seed < 0:
            raise ConfigError(f"must be >= 0, got {self.seed}", key="seed")
        if not (math.isfinite(self.deadline) and self.deadline > 0):
            raise ConfigError(f"must be a finite number > 0 s, got {self.deadline}", key="deadline")
        if len(set(self.controllers)) != len(self.controllers):
            raise ConfigError(
                f"lists a controller twice: {list(self.controllers)}", key="controllers"
            )
        if self.fit is not None and not self.fit:
            raise ConfigError("must name a scenario, got ''", key="fit")
        from fdi.campaign.families import parse_families  # it builds on this module's grids

        families = parse_families(self.families, self.source)
        object.__setattr__(self, "families", families)
        if families:
            if all(
                (f.faults or self.faults) is None and (f.nominal or self.nominal).runs == 0
                for f in families.values()
            ):
                raise ConfigError(
                    "the campaign holds no run: no family has a [faults] grid or nominal runs",
                    key="families",
                )
        elif self.faults is None:
            if self.sampling.mode is SamplingMode.RANDOM:
                raise ConfigError("random sampling needs a [faults] grid", key="sampling.mode")
            if self.nominal.runs == 0:
                raise ConfigError(
                    "the campaign holds no run: give a [faults] grid or nominal.runs >= 1",
                    key="faults",
                )

    @property
    def base_dir(self) -> Path:
        """Folder that relative paths in the spec are taken from."""
        return Path(self.source).parent if self.source else Path.cwd()

    def to_dict(self) -> dict[str, Any]:
        """The spec as plain JSON/TOML values (without its source)."""
        out: dict[str, Any] = to_dict(self)
        out.pop("source", None)
        if self.families:
            from fdi.campaign.families import families_dict

            out["families"] = families_dict(self.families)
        return drop_none(out)

    def digest(self, base: dict[str, Any]) -> str:
        """Hash of the spec (but its ``deadline``) and its resolved base scenario (16 hex digits).

        Args:
            base: The base scenario as a dict (its content, not its name, counts).
        """
        spec = self.to_dict()
        spec.pop("deadline", None)  # how the runs are scored, not which runs they are
        text = json.dumps({"spec": spec, "base": base}, sort_keys=True, default=str)
        return hashlib.sha256(text.encode()).hexdigest()[:16]


def load_campaign(name_or_path: str | Path) -> CampaignSpec:
    """Load a shipped campaign (``datasets/campaigns/NAME.toml``) or a spec file by path.

    Raises:
        ConfigError: Unknown name (listing the shipped ones), unreadable TOML, an
            unknown key, a wrong type, or an empty grid, naming the key path.
    """
    path = resolve_file(data_dir("datasets") / "campaigns", name_or_path, "campaign")
    data = read_toml(path)
    if "source" in data:
        raise ConfigError("unknown key 'source'", key="source", source=str(path))
    data["source"] = str(path)
    return from_dict(CampaignSpec, data, source=str(path))


def available_campaigns() -> list[str]:
    """Names of the campaigns shipped in ``datasets/campaigns/``."""
    folder = data_dir("datasets") / "campaigns"
    return sorted(p.stem for p in folder.glob("*.toml")) if folder.is_dir() else []
