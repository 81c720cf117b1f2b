"""TOML text of plain tables: what tomllib reads back is the table written, bit for bit."""

from __future__ import annotations

import dataclasses
import math
import sys

import pytest
from hypothesis import given
from hypothesis import strategies as st

import fdi
from fdi import _toml
from fdi.errors import ConfigError

if sys.version_info >= (3, 11):
    import tomllib
else:  # pragma: no cover
    import tomli as tomllib

_keys = st.text(min_size=1, max_size=8)
_scalars = (
    st.booleans()
    | st.integers(-(2**63), 2**63 - 1)
    | st.floats(allow_nan=False)
    | st.text(max_size=12)
)
_values = st.recursive(
    _scalars | st.lists(_scalars, max_size=3),
    lambda inner: (
        st.dictionaries(_keys, inner, max_size=3)
        | st.lists(st.dictionaries(_keys, inner, min_size=1, max_size=3), min_size=1, max_size=2)
    ),
    max_leaves=12,
)


@given(st.dictionaries(_keys, _values, max_size=5))
def test_tomllib_reads_back_the_table_written(table):
    assert tomllib.loads(_toml.dumps(table)) == table


def test_floats_read_back_to_the_bit_and_specials_are_spelled_as_toml():
    table = {"a": 0.1 + 0.2, "b": 5e-324, "c": -0.0, "d": math.inf, "e": -math.inf}
    back = tomllib.loads(_toml.dumps(table))
    assert back == table and math.copysign(1.0, back["c"]) == -1.0
    assert math.isnan(tomllib.loads(_toml.dumps({"n": math.nan}))["n"])


def test_none_has_no_toml_form_and_the_error_names_the_key():
    with pytest.raises(TypeError, match=r"outer\.inner: NoneType None has no TOML form"):
        _toml.dumps({"outer": {"inner": None}})


def test_every_shipped_scenario_round_trips_through_its_toml():
    for name in fdi.available_scenarios():
        sc = fdi.Scenario.load(name)
        assert fdi.Scenario.from_toml(sc.to_toml()) == sc, name


def test_a_scenario_with_faults_and_a_changed_diagnosis_round_trips():
    sc = fdi.Scenario.load("arm2dof-nominal")
    sc = sc.replace(
        seed=123,
        faults=(
            fdi.parse_fault("actuator_bias:joint=2,t=4,size=5"),
            fdi.parse_fault("sensor_drift:joint=1,t=1.2,duration=0.5,size=2"),
        ),
        diagnosis=dataclasses.replace(
            sc.diagnosis, detectors=("glr",), primary="glr", false_alarms_per_hour=0.25
        ),
    )
    back = fdi.Scenario.from_toml(sc.to_toml())
    assert back == sc and back.faults == sc.faults and back.diagnosis == sc.diagnosis


def test_bad_toml_text_is_a_config_error_naming_its_source():
    with pytest.raises(ConfigError, match=r"log\.mcap.*invalid TOML"):
        fdi.Scenario.from_toml("name = ", source="log.mcap")


def test_none_entries_are_left_out_when_asked_and_specials_read_back() -> None:
    table = {
        "a": math.inf,
        "b": -math.inf,
        "c": 1e-300,
        "d": 3.0,
        "s": 'quote " back\\slash é',
        "flags": [True, False],
        "t": {"n": 3, "x": [1.5, 2.0], "u": {"deep": "yes"}},
        "skip": None,
    }
    back = tomllib.loads(_toml.dumps(table, skip_none=True))
    assert math.isnan(tomllib.loads(_toml.dumps({"x": math.nan}))["x"])
    del table["skip"]
    assert back == table
