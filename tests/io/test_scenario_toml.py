"""The scenario TOML a run log records, written a section at a time, is the TOML writer's."""

from __future__ import annotations

from pathlib import Path

import pytest

import fdi
from fdi import _toml
from fdi._config import drop_none
from fdi.io.run_metadata import _scenario_toml


@pytest.mark.parametrize("name", ["paper", "arm2dof-nominal", "ur5-nominal"])
def test_the_text_of_shipped_scenarios_equals_the_writers(name: str) -> None:
    base = fdi.Scenario.load(name)
    for k in range(3):  # the second and third reuse the first's sections
        d = base.replace(name=f"{name}-{k}", seed=base.seed + k).to_dict()
        text = _scenario_toml(d, Path("x.mcap"))
        assert text == _toml.dumps(drop_none(d))
        assert _toml.loads(text)["seed"] == base.seed + k


@pytest.mark.parametrize(
    "table",
    [
        {},
        {"a": 1},
        {"t": {"u": {}}},
        {"a": {"b": None, "c": [1, 2.5, float("inf"), float("nan")]}, "b": 1.0},
        {"x": [{"a": 1}, {"b": None}], "n": "q\n", "z": None, "e": []},
        {"s": {"v": 1}, "w": {"v": 1.0}, "v": {"v": True}},  # 1, 1.0, true: three texts
    ],
)
def test_edge_tables_equal_the_writers(table: dict) -> None:
    assert _scenario_toml(table, Path("x.mcap")) == _toml.dumps(drop_none(table))
    assert _scenario_toml(table, Path("x.mcap")) == _toml.dumps(drop_none(table))  # cached


def test_a_value_without_toml_form_names_the_file() -> None:
    with pytest.raises(fdi.errors.LogFormatError, match=r"x\.mcap: the scenario cannot be"):
        _scenario_toml({"a": {"b": object()}}, Path("x.mcap"))
