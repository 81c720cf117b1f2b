"""The fuzzy-tuning study's grid, pick and held-out split (benchmarks/fuzzy_tuning.py)."""

from __future__ import annotations

import importlib.util
import sys
from pathlib import Path

import numpy as np
import pytest

import fdi
from fdi.control import load_rule_base

_PATH = Path(__file__).resolve().parents[2] / "benchmarks" / "fuzzy_tuning.py"


@pytest.fixture(scope="module")
def tuning():
    spec = importlib.util.spec_from_file_location("fuzzy_tuning_study", _PATH)
    assert spec is not None and spec.loader is not None
    module = importlib.util.module_from_spec(spec)
    sys.modules[spec.name] = module  # dataclasses look their module up
    spec.loader.exec_module(module)
    return module


def test_the_split_is_fixed_and_the_held_out_set_is_new(tuning) -> None:
    pick, held = tuning.split()
    assert (pick, held) == tuning.split()  # no draw: the same sets every call
    assert pick.seeds == (1, 2, 3) and held.seeds == tuple(range(101, 111))
    assert not set(pick.seeds) & set(held.seeds)
    for (p_point, p_t, p_size), (h_point, h_t, h_size) in zip(
        pick.disturbances, held.disturbances, strict=True
    ):
        assert p_point == h_point and p_t != h_t and abs(p_size) != abs(h_size)
    quick_pick, quick_held = tuning.split(quick=True)
    assert quick_pick.seeds == (1, 2) and quick_held.seeds == (101, 102)


def test_the_grid_order_and_the_pick_are_deterministic(tuning) -> None:
    grid = tuning.settings()
    assert len(grid) == 3 * 2 * 2 * 2 * 3 and grid == tuning.settings()
    assert len({s.label for s in grid}) == len(grid)
    assert grid[0] == tuning.Setting(0.05, 0.0, 0.05, 0.5, "measured")
    assert tuning.pick_best({"a": 2.0, "b": 1.0, "c": 1.0}) == "b"  # a tie: the first
    assert tuning.pick_best({"a": 1.0}) == "a"


def test_a_setting_becomes_a_rule_base_and_its_runs(tuning, tmp_path: Path) -> None:
    s = tuning.Setting(0.05, 0.0, 0.1, 1.0, "observer-e")
    rules = load_rule_base(tuning.rule_base_file(s, tmp_path))
    assert [r.scale for r in rules.gain_rules()] == [0.05, 0.05, 0.0]
    base = fdi.Scenario.load("paper-feasible").replace(duration=1.0)
    _, held = tuning.split()
    runs = tuning.scenarios(base, s, held, tmp_path)
    assert [r.seed for r in runs] == list(held.seeds)
    assert [(d.point.value, d.t, d.size) for d in runs[0].disturbances] == list(held.disturbances)
    c = runs[0].controller
    assert (c.e_range, c.ec_range, c.error_rate.value, c.error.value) == (
        0.1,
        1.0,
        "observer",
        "observer",
    )
    fixed = tuning.scenarios(base, None, held, tmp_path)[0].controller
    assert fixed.kind is fdi.control.ControllerKind.PID


def test_the_interval_is_the_student_t_one(tuning) -> None:
    ci = tuning.interval95(np.array([1.0, 2.0, 3.0, 4.0]))
    # mean 2.5, s = 1.291, t(0.975, 3) = 3.182: half width 2.054
    assert ci["mean"] == 2.5 and ci["n"] == 4
    np.testing.assert_allclose([ci["lo"], ci["hi"]], [0.446, 4.554], atol=1e-3)
