"""Write ``docs/scenarios.md``: the scenario and campaign TOML reference.

Every table and key comes from the spec dataclasses themselves (their fields, type
annotations and defaults) and the ``Attributes:`` sections of their docstrings (the
meaning and unit of each key), the detector kinds from the detector table and the
fault types from the fault table. ``python tools/toml_reference.py`` rewrites the
page; ``tests/packaging/test_toml_reference.py`` fails when the page and the code
differ, so the reference cannot go stale.
"""

from __future__ import annotations

import dataclasses
import enum
import re
import sys
import types
import typing
from collections.abc import Iterator
from pathlib import Path
from typing import Any

ROOT = Path(__file__).resolve().parent.parent
PAGE = ROOT / "docs" / "scenarios.md"

#: What a field holds when its annotation is ``Any`` (a table merged over another, or a
#: value the spec's own parser reads).
_FREE_TYPES = {
    ("CampaignSpec", "trajectory"): "table",
    ("CampaignSpec", "controller"): "table",
    ("CampaignSpec", "sensors"): "table",
    ("CampaignSpec", "diagnosis"): "table",
    ("CampaignSpec", "plant"): "table",
    ("CampaignSpec", "calibration"): "(refused)",
    ("FaultGrid", "sizes"): "array of numbers, or `{log = [lo, hi], n = N}`",
    ("FaultGrid", "by_type"): "table of type name → `{unit, sizes}`",
    ("FaultGrid", "options"): "table of type name → table of fault keys",
    ("DiagnosisSpec", "detectors"): "array of kind names or detector tables",
    ("RobotOptions", "locked"): "table of joint name → number",
}

#: Defaults written as TOML shows them where the field holds another form.
_FREE_DEFAULTS = {("RobotOptions", "locked"): "`{}`"}


class Symbol(str):
    """A default that depends on the robot or another key, shown as its name."""


#: Fields that are not TOML keys of their table, and what the file says instead.
_NOT_KEYS = {
    ("Scenario", "robot_options"): "robot",
    ("Scenario", "disturbances"): "disturbance",
    ("Scenario", "faults"): "fault",
    ("CampaignSpec", "source"): None,
}


def _rst_to_md(text: str) -> str:
    """Docstring markup to Markdown: ``code`` and :role:`target` to `code`."""
    text = re.sub(r":[a-z]+:`~?([^`]+)`", r"`\1`", text)
    return text.replace("``", "`")


def _cell(text: str) -> str:
    """Text for a table cell: pipes escaped, and a code span holding one left plain.

    An escaped pipe inside a code span shows its backslash in some renderers, so such a
    span (``|d̂|``) is written as text.
    """
    parts = text.replace("\n", " ").split("`")
    for i in range(1, len(parts), 2):
        if "|" not in parts[i]:
            parts[i] = f"`{parts[i]}`"
    return "".join(p.replace("|", "\\|") if "`" not in p else p for p in parts)


def attribute_docs(cls: type) -> dict[str, str]:
    """Field name -> its description in the class docstring's ``Attributes:`` section."""
    doc = typing.cast(str, cls.__doc__ or "")
    lines = doc.expandtabs().splitlines()
    out: dict[str, str] = {}
    inside = False
    indent = None
    name = None
    for line in lines:
        stripped = line.strip()
        if stripped == "Attributes:":
            inside, indent, name = True, None, None
            continue
        if not inside:
            continue
        if not stripped:
            continue
        width = len(line) - len(line.lstrip())
        if indent is None:
            indent = width
        if width < indent or (width == indent and stripped.endswith(":") and " " not in stripped):
            inside = False
            continue
        m = re.match(r"(\w+)(?: \([^)]*\))?: ?(.*)", stripped)
        if width == indent and m:
            name = m.group(1)
            out[name] = m.group(2)
        elif name is not None:
            out[name] += " " + stripped
    return {k: _rst_to_md(" ".join(v.split())) for k, v in out.items()}


def _type_text(tp: Any) -> str:
    origin = typing.get_origin(tp)
    args = typing.get_args(tp)
    if origin in (typing.Union, types.UnionType):
        rest = [a for a in args if a is not type(None)]
        return " or ".join(_type_text(a) for a in rest)
    if origin is tuple:
        if len(args) == 2 and args[1] is Ellipsis:
            inner = args[0]
            if dataclasses.is_dataclass(inner):
                return "array of tables"
            return f"array of {_plural(_type_text(inner))}"
        return "[" + ", ".join(_type_text(a) for a in args) + "]"
    if dataclasses.is_dataclass(tp):
        return "table"
    if isinstance(tp, type) and issubclass(tp, enum.Enum):
        return " | ".join(f'`"{m.value}"`' for m in tp)
    names = {float: "number", int: "integer", bool: "true or false", str: "string"}
    if tp in names:
        return names[tp]
    return "any"


def _plural(text: str) -> str:
    return {"number": "numbers", "integer": "integers", "string": "strings"}.get(text, text)


def _value_text(value: Any) -> str:
    """A default as it would be written in TOML."""
    if isinstance(value, Symbol):
        return str(value)
    if value is None:
        return "none"
    if isinstance(value, enum.Enum) or hasattr(type(value), "from_config"):
        return f'`"{value.value}"`'
    if isinstance(value, bool):
        return f"`{str(value).lower()}`"
    if isinstance(value, str):
        return f'`"{value}"`'
    if isinstance(value, float):
        return f"`{value!r}`"
    if isinstance(value, tuple | list):
        items = [_value_text(v).strip("`") for v in value]
        return "`[" + ", ".join(items) + "]`"
    if isinstance(value, dict):
        items = [f"{k} = {_value_text(v).strip('`')}" for k, v in value.items()]
        return "`{" + ", ".join(items) + "}`"
    if dataclasses.is_dataclass(value):
        return "the table's defaults"
    return f"`{value}`"


@dataclasses.dataclass(frozen=True)
class Row:
    """One key of a table."""

    key: str
    type: str
    default: str
    meaning: str


def rows(cls: type, *, defaults: dict[str, Any] | None = None) -> list[Row]:
    """The keys of one spec dataclass, in field order.

    Raises:
        ValueError: A field without a description in the class docstring.
    """
    hints = typing.get_type_hints(cls)
    docs = attribute_docs(cls)
    out = []
    for f in dataclasses.fields(cls):
        if not f.init:
            continue
        if f.name not in docs:
            raise ValueError(f"{cls.__name__}.{f.name} has no description in its docstring")
        free = _FREE_TYPES.get((cls.__name__, f.name))
        tp = free if free is not None else _type_text(hints[f.name])
        if (cls.__name__, f.name) in _FREE_DEFAULTS:
            default = _FREE_DEFAULTS[(cls.__name__, f.name)]
        elif defaults is not None and f.name in defaults:
            default = _value_text(defaults[f.name])
        elif f.default is not dataclasses.MISSING:
            default = _value_text(f.default)
        elif f.default_factory is not dataclasses.MISSING:
            default = _value_text(f.default_factory())
        else:
            default = "required"
        key = f"`{f.name}`"
        if (cls.__name__, f.name) in _NOT_KEYS:
            instead = _NOT_KEYS[(cls.__name__, f.name)]
            key = f"`{f.name}` (not a key: {'`' + instead + '`' if instead else 'set on load'})"
        out.append(Row(key, tp, default, docs[f.name]))
    return out


def _table(rows_: list[Row]) -> str:
    lines = ["| key | type | default | meaning and unit |", "| --- | --- | --- | --- |"]
    lines += [
        f"| {r.key} | {_cell(r.type)} | {_cell(r.default)} | {_cell(r.meaning)} |" for r in rows_
    ]
    return "\n".join(lines)


def _section(title: str, cls: type, intro: str, **kw: Any) -> str:
    head = f"### {title}\n\n<!-- class: {cls.__module__}.{cls.__qualname__} -->\n\n"
    return head + (intro + "\n\n" if intro else "") + _table(rows(cls, **kw)) + "\n"


def scenario_sections() -> Iterator[str]:
    """The scenario file's tables."""
    from fdi.control import ControllerSpec
    from fdi.detect.tail import TailSpec
    from fdi.drive import DriveSpec
    from fdi.faults.spec import FaultSpec
    from fdi.mismatch import FrictionDriftSpec, MismatchSpec
    from fdi.monitor.adaptation import AdaptationSpec
    from fdi.monitor.identification_spec import IdentificationSpec
    from fdi.monitor.normalise import NormalisationSpec
    from fdi.monitor.rebase import RebaseSpec
    from fdi.monitor.spec import DiagnosisSpec, ToleranceSpec
    from fdi.monitor.training_spec import TrainingSpec
    from fdi.observers.kalman import KalmanSpec
    from fdi.scenario import (
        DisturbanceSpec,
        PlantSpec,
        RobotOptions,
        Scenario,
        SensorSpec,
        TrajectorySpec,
    )
    from fdi.sensors import TorqueSensingSpec

    yield _section("Scenario: top level", Scenario, "The keys outside any table.")
    yield _section(
        "`[robot]`",
        RobotOptions,
        '`robot = "NAME"` is the short form; as a table, `name` is the robot and these keys '
        "are its options.",
    )
    yield _section("`[trajectory]`", TrajectorySpec, "")
    yield _section("`[controller]`", ControllerSpec, "")
    yield _section("`[sensors]`", SensorSpec, "")
    yield _section("`[sensors.torque]`", TorqueSensingSpec, "What the observers read as torque.")
    yield _section("`[plant]`", PlantSpec, "")
    yield _section("`[plant.drive]`", DriveSpec, "The drive between the command and the joint.")
    yield _section(
        "`[plant.friction_drift]`", FrictionDriftSpec, "Friction changing with joint temperature."
    )
    yield _section(
        "`[plant.mismatch]`",
        MismatchSpec,
        '`mismatch = "ideal"` under `[plant]` is the ideal arm (every key zero).',
    )
    yield _section(
        "`[[disturbance]]`", DisturbanceSpec, "An array of tables: one `[[disturbance]]` each."
    )
    yield _section(
        "`[[fault]]`",
        FaultSpec,
        "An array of tables: one `[[fault]]` each. Which keys a type takes is in the "
        "[fault types](#fault-types) table below.",
    )
    yield _section("`[diagnosis]`", DiagnosisSpec, "")
    yield _section("`[diagnosis.kalman]`", KalmanSpec, "")
    yield _section(
        "`[diagnosis.identification]`",
        IdentificationSpec,
        'How `model = "identified"` fits and checks its model (see '
        "[Identification](identification.md)).",
    )
    yield _section("`[diagnosis.tolerance]`", ToleranceSpec, "")
    yield _section("`[diagnosis.adaptation]`", AdaptationSpec, "")
    yield _section("`[diagnosis.normalisation]`", NormalisationSpec, "")
    yield _section("`[diagnosis.rebase]`", RebaseSpec, "")
    yield _section(
        "`[diagnosis.training]`",
        TrainingSpec,
        "The fault-free motions a fitted normalisation and a calibration on training "
        "motions run on (see [training motions](fit.md#training-motions)).",
    )
    yield _section(
        "`[diagnosis.tail]`",
        TailSpec,
        "How a threshold is extrapolated beyond its fault-free data (see "
        "[calibration spread](calibration-spread.md)).",
    )


def detector_sections() -> Iterator[str]:
    """One table per registered detector kind, with the defaults a diagnosis gives it."""
    from fdi.detect import DETECTORS

    symbolic = types.SimpleNamespace(
        nv=Symbol("the robot's joints, `nv`"), window=Symbol("`diagnosis.chi2_window`")
    )
    for entry in DETECTORS.entries():
        defaults = dict(entry.defaults(symbolic))
        intro = (
            f'`{{kind = "{entry.kind}", ...}}` in `diagnosis.detectors`: '
            f"{entry.description or entry.kind}. It watches {', '.join(entry.watches)}; "
            f"its statistic is the {entry.statistic} ({entry.unit}). Defaults are those of "
            "a diagnosis."
        )
        yield _section(f'Detector `"{entry.kind}"`', entry.config, intro, defaults=defaults)


def fault_types_table() -> str:
    """The fault types of the fault table with their keys and units."""
    from fdi.faults import fault_kinds

    lines = [
        "| type | class | label code | keys (unit): meaning |",
        "| --- | --- | --- | --- |",
    ]
    for kind in fault_kinds():
        keys = []
        for k in kind.keys:
            unit = f" ({k.unit})" if k.unit else ""
            need = "" if k.required else ", optional"
            keys.append(f"`{k.name}`{unit}{need}: {k.meaning}")
        lines.append(
            f"| `{kind.name}` | {kind.fault_class.value} | {kind.code} | {_cell('; '.join(keys))} |"
        )
    return "\n".join(lines) + "\n"


def campaign_sections() -> Iterator[str]:
    """The campaign file's tables."""
    from fdi.campaign.spec import CampaignSpec, FaultGrid, NominalSpec, SamplingSpec, SplitSpec

    yield _section(
        "Campaign: top level",
        CampaignSpec,
        "`[trajectory]`, `[controller]`, `[sensors]`, `[plant]` and `[diagnosis]` are merged key "
        "by key over the base scenario's tables (their keys are those of the scenario above).",
    )
    yield _section("`[faults]`", FaultGrid, "")
    yield _section("`[sampling]`", SamplingSpec, "")
    yield _section("`[nominal]`", NominalSpec, "")
    yield _section("`[split]`", SplitSpec, "")


SCENARIO_EXAMPLE = """\
name = "my-arm"
robot = "arm2dof"                # a shipped robot (`fdi robots`) or a URDF path
duration = 4.0                   # s
seed = 1

[trajectory]
path = "ellipse"
center = [0.70, 0.0, 0.0]        # m
semi_axes = [0.075, 0.175]       # m
timing = "native"
omega = 0.7853981633974483       # rad/s

[sensors]
position_noise_std = 2e-5        # rad
velocity_noise_std = 1e-3        # rad/s
encoder_counts_per_rev = 131072

[[fault]]
type = "actuator_bias"
joint = 2
t = 2.0                          # s
size = 5.0                       # N·m

[diagnosis]
detectors = ["threshold", {kind = "cusum", shift = 3.0}, "glr", "chi2"]
"""

CAMPAIGN_EXAMPLE = """\
name = "my-campaign"
scenario = "arm2dof-nominal"     # the base scenario
duration = 4.0                   # s, overrides the base's

[faults]
types = ["actuator", "sensor_bias"]
sizes = {log = [0.01, 0.1], n = 4}
onset = [1.0, 2.0]               # s
onsets = 2

[nominal]
runs = 4
"""


def page() -> str:
    """The whole reference page."""
    parts = [
        "# Scenario and campaign files\n",
        "<!-- Generated by `python tools/toml_reference.py` from the spec classes: do not "
        "edit by hand. -->\n",
        "A **scenario** (`datasets/*.toml`, `fdi.Scenario.load`) is one closed-loop "
        "experiment; a **campaign** (`datasets/campaigns/*.toml`, "
        "`fdi.campaign.load_campaign`) is a grid or sample of scenarios that forms a "
        "dataset. Every key below is checked on load: an unknown key, a missing required "
        "one or a value of the wrong type is an error naming its key path. Units are SI "
        "and angles radians unless a key's name says otherwise (`phase_deg`). "
        '"none" as a default means the key is absent.\n',
        "## A scenario\n",
        "```toml\n" + SCENARIO_EXAMPLE + "```\n",
        *scenario_sections(),
        "## Fault types\n",
        "The types a `[[fault]]` table (or `fdi run --fault TYPE:key=value,...`) takes, "
        "from the fault table (`fdi faults` lists the same). Every type also takes `type`, "
        "`t` (onset, s) and `duration` (s; absent: until the end of the run).\n",
        fault_types_table(),
        "## Detector tables\n",
        "An entry of `diagnosis.detectors` is a kind's name (its defaults) or a table with "
        "its `kind` and settings. `threshold` is fitted by the calibration on fault-free "
        "runs; a value given here is the one used only without a calibration.\n",
        *detector_sections(),
        "## A campaign\n",
        "```toml\n" + CAMPAIGN_EXAMPLE + "```\n",
        *campaign_sections(),
    ]
    return "\n".join(parts)


def main() -> int:
    """Write the page, or with ``--check`` say whether it is up to date."""
    text = page()
    if "--check" in sys.argv[1:]:
        if PAGE.read_text(encoding="utf-8") != text:
            print(f"{PAGE} is stale: run python tools/toml_reference.py", file=sys.stderr)
            return 1
        return 0
    PAGE.parent.mkdir(exist_ok=True)
    PAGE.write_text(text, encoding="utf-8")
    print(f"wrote {PAGE}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
