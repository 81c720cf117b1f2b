"""docs/scenarios.md, the TOML reference, against the spec classes it documents."""

from __future__ import annotations

import dataclasses
import re
import sys
import types
import typing
from pathlib import Path
from typing import Any

import pytest

from fdi._config import to_dict
from fdi.campaign import load_campaign
from fdi.campaign.spec import CampaignSpec
from fdi.detect import DETECTORS
from fdi.scenario import Scenario

if sys.version_info >= (3, 11):
    import tomllib
else:  # pragma: no cover - Python 3.10
    import tomli as tomllib

ROOT = Path(__file__).resolve().parents[2]
sys.path.insert(0, str(ROOT / "tools"))
import toml_reference  # noqa: E402

PAGE = (ROOT / "docs" / "scenarios.md").read_text(encoding="utf-8")


def _documented() -> dict[str, dict[str, str]]:
    """Class (module.qualname) -> key -> default cell, read from the page's tables."""
    out: dict[str, dict[str, str]] = {}
    current = None
    for line in PAGE.splitlines():
        m = re.match(r"<!-- class: (\S+) -->", line)
        if m:
            current = out.setdefault(m.group(1), {})
            continue
        m = re.match(r"\| `(\w+)`[^|]*\|(?:[^|\\]|\\.)*\|((?:[^|\\]|\\.)*)\|", line)
        if m and current is not None:
            current[m.group(1)] = m.group(2).strip()
    return out


def _spec_classes() -> set[type]:
    """Every dataclass reachable from Scenario and CampaignSpec, and the detector configs."""
    seen: set[type] = set()
    todo: list[Any] = [Scenario, CampaignSpec, *(e.config for e in DETECTORS.entries())]
    while todo:
        tp = todo.pop()
        origin = typing.get_origin(tp)
        if origin in (typing.Union, types.UnionType) or origin is tuple:
            todo += [a for a in typing.get_args(tp) if a is not Ellipsis]
        elif dataclasses.is_dataclass(tp) and isinstance(tp, type) and tp not in seen:
            seen.add(tp)
            todo += list(typing.get_type_hints(tp).values())
    return seen


def test_the_page_is_what_the_generator_writes() -> None:
    assert PAGE == toml_reference.page(), "run: python tools/toml_reference.py"


def test_every_field_of_every_spec_class_has_a_row() -> None:
    documented = _documented()
    classes = _spec_classes()
    assert len(classes) >= 17  # scenario 11 tables, campaign 5, 4 detectors
    missing = []
    for cls in classes:
        name = f"{cls.__module__}.{cls.__qualname__}"
        keys = documented.get(name, {})
        missing += [
            f"{name}.{f.name}" for f in dataclasses.fields(cls) if f.init and f.name not in keys
        ]
    assert not missing, f"fields without a row in docs/scenarios.md: {missing}"


def test_every_row_has_a_meaning() -> None:
    for cls in _spec_classes():
        for row in toml_reference.rows(cls):
            assert len(row.meaning) > 3, (cls, row)


def test_an_undocumented_field_is_refused() -> None:
    @dataclasses.dataclass(frozen=True)
    class Half:
        """Two keys, one documented.

        Attributes:
            a: The first key, m.
        """

        a: float = 1.0
        b: int = 2

    with pytest.raises(ValueError, match="Half.b has no description"):
        toml_reference.rows(Half)
    assert toml_reference.attribute_docs(Half) == {"a": "The first key, m."}


def test_literal_defaults_read_back_as_the_dataclass_defaults() -> None:
    documented = _documented()
    checked = 0
    for cls in _spec_classes():
        cells = documented[f"{cls.__module__}.{cls.__qualname__}"]
        for f in dataclasses.fields(cls):
            cell = cells.get(f.name, "")
            if f.default is dataclasses.MISSING or f.default is None:
                continue
            if cls.__name__ == "RobotOptions" or not re.fullmatch(r"`[^`]*`", cell):
                continue
            if f.name in ("dof", "window", "shift", "debounce"):  # a diagnosis's own defaults
                continue
            value = tomllib.loads("x = " + cell.strip("`").replace("\\|", "|"))["x"]
            expected = to_dict(f.default)
            if isinstance(expected, list | tuple):
                expected = [list(v) if isinstance(v, tuple) else v for v in expected]
            assert value == expected, (cls.__name__, f.name, cell)
            checked += 1
    assert checked >= 60


def test_the_detector_tables_show_a_diagnosis_defaults() -> None:
    cells = _documented()
    assert cells["fdi.detect.cusum.Cusum"]["shift"] == "`4.0`"
    assert cells["fdi.detect.glr.Glr"]["window"] == "`30`"
    assert cells["fdi.detect.threshold.Threshold"]["debounce"] == "`3`"


def test_the_page_examples_load(tmp_path: Path) -> None:
    scenario = Scenario.from_toml(toml_reference.SCENARIO_EXAMPLE)
    assert scenario.faults[0].size == 5.0
    assert scenario.diagnosis.detector_options("cusum") == {"shift": 3.0}
    spec = tmp_path / "c.toml"
    spec.write_text(toml_reference.CAMPAIGN_EXAMPLE, encoding="utf-8")
    campaign = load_campaign(spec)
    assert campaign.faults is not None
    assert campaign.faults.sizes == pytest.approx(
        (0.01, 0.01 * 10 ** (1 / 3), 0.01 * 10 ** (2 / 3), 0.1)
    )
    assert toml_reference.SCENARIO_EXAMPLE in PAGE and toml_reference.CAMPAIGN_EXAMPLE in PAGE
