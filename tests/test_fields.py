"""Spec dataclasses check and coerce their fields on construction and replace (fdi._fields)."""

from __future__ import annotations

import dataclasses
import enum
import math
import types
import typing
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from fdi._config import from_dict
from fdi._fields import ALLOW_INF, SPECS, validated
from fdi.campaign.spec import CampaignSpec, available_campaigns, load_campaign
from fdi.control import ControllerSpec
from fdi.control.pid_config import PIDConfig, SignalSource
from fdi.detect.cusum import Cusum
from fdi.detect.registry import DETECTORS, DetectorContext
from fdi.errors import ConfigError, ConfigTypeError, FdiError
from fdi.faults.spec import FaultSpec
from fdi.isolate.isolator import IsolatorConfig
from fdi.monitor.spec import DiagnosisSpec
from fdi.observers.inverse_dynamics import InverseDynamicsConfig
from fdi.observers.momentum import MomentumObserverConfig
from fdi.scenario import DisturbanceSpec, Injection, Scenario, available_scenarios
from fdi.trajectory.excitation import ExcitationSpec


def _collect(obj: Any, into: dict[type, Any]) -> None:
    """Every dataclass instance inside ``obj`` (itself, its fields, tuples of them)."""
    if isinstance(obj, tuple):
        for item in obj:
            _collect(item, into)
    elif dataclasses.is_dataclass(obj) and not isinstance(obj, type):
        into.setdefault(type(obj), obj)
        for f in dataclasses.fields(obj):
            _collect(getattr(obj, f.name), into)


def _samples() -> dict[type, Any]:
    """A valid instance of every spec class, from the shipped scenarios and campaigns."""
    out: dict[type, Any] = {}
    for name in available_scenarios():
        _collect(Scenario.load(name), out)
    for name in available_campaigns():
        _collect(load_campaign(name), out)
    for entry in DETECTORS.entries():
        _collect(entry.make_config(DetectorContext(nv=2), {}), out)
    extra = (
        DisturbanceSpec(point=Injection.ACTUATOR, t=1.0, size=0.5, duration=0.5, joint=1),
        FaultSpec(type="actuator_bias", t=1.0, size=0.5, duration=1.0, joint=1),
        InverseDynamicsConfig(),
        MomentumObserverConfig(),
        IsolatorConfig(),
        PIDConfig(),
        ExcitationSpec(),
        ControllerSpec(kp=(1.0, 2.0), ki=(0.1, 0.2), kd=(0.5, 0.5), bandwidth=20.0),
    )
    for obj in extra:
        _collect(obj, out)
    return out


SAMPLES = _samples()
#: The project's spec classes (a test module may define its own).
PROJECT_SPECS = [cls for cls in SPECS if cls.__module__.startswith("fdi.")]
CASES = [
    pytest.param(cls, f.name, id=f"{cls.__name__}.{f.name}")
    for cls in PROJECT_SPECS
    for f in dataclasses.fields(cls)
    if f.init
]


def _hint(cls: type, name: str) -> Any:
    return typing.get_type_hints(cls)[name]


def _is_union(tp: Any) -> bool:
    return typing.get_origin(tp) in (typing.Union, types.UnionType)


def _wrong(tp: Any) -> Any:
    """A value of a type annotation ``tp`` refuses (``NotImplemented`` for ``Any``)."""
    if tp is Any:
        return NotImplemented
    if _is_union(tp):
        return b"bytes"  # no member takes bytes: not a number, str, array or member
    if typing.get_origin(tp) is tuple:
        return 3 if typing.get_args(tp)[0] is not Any else "not an array"
    if tp is float or tp is int:
        return "1"
    if tp is bool:
        return "yes"
    if tp is str:
        return 1.5
    if isinstance(tp, type) and dataclasses.is_dataclass(tp):
        return 3
    return "no-such-value"  # an enum, or a from_config key


def _equivalent(value: Any) -> Any:
    """Another spelling of ``value`` a field coerces back to it (NumPy scalars, lists, values)."""
    if isinstance(value, tuple):
        return [_equivalent(v) for v in value]
    if isinstance(value, bool):
        return np.bool_(value)
    if isinstance(value, int):
        return np.int64(value)
    if isinstance(value, float):
        return np.float64(value)
    if isinstance(value, enum.Enum):
        return value.value
    return value


def test_every_spec_class_has_a_sample():
    assert len(PROJECT_SPECS) >= 33
    missing = [cls.__qualname__ for cls in PROJECT_SPECS if cls not in SAMPLES]
    assert not missing


def test_every_dataclass_a_scenario_or_campaign_holds_is_validated():
    """New spec classes reachable from the scenario or campaign are checked too."""
    seen: set[type] = set()

    def walk(tp: Any) -> None:
        for arg in typing.get_args(tp):
            walk(arg)
        if isinstance(tp, type) and dataclasses.is_dataclass(tp) and tp not in seen:
            seen.add(tp)
            for hint in typing.get_type_hints(tp).values():
                walk(hint)

    walk(Scenario)
    walk(CampaignSpec)
    for entry in DETECTORS.entries():
        walk(entry.config)
    assert len(seen) >= 25
    assert sorted(c.__qualname__ for c in seen - set(SPECS)) == []


@pytest.mark.parametrize(("cls", "name"), CASES)
def test_a_wrong_type_is_refused_naming_the_field(cls, name):
    wrong = _wrong(_hint(cls, name))
    if wrong is NotImplemented:
        pytest.skip("an Any field takes any value")
    with pytest.raises(FdiError) as info:
        dataclasses.replace(SAMPLES[cls], **{name: wrong})
    error = info.value
    assert isinstance(error, ConfigError)
    assert error.key == name or error.key.startswith(f"{name}[")
    assert str(error).startswith(f"{name}")


@pytest.mark.parametrize(("cls", "name"), CASES)
def test_another_spelling_of_a_valid_value_gives_an_equal_spec(cls, name):
    sample = SAMPLES[cls]
    value = getattr(sample, name)
    copy = dataclasses.replace(sample, **{name: _equivalent(value)})
    assert copy == sample
    assert type(getattr(copy, name)) is type(value)


def _float_fields() -> list[Any]:
    out = []
    for cls in PROJECT_SPECS:
        hints = typing.get_type_hints(cls)
        for f in dataclasses.fields(cls):
            tp = hints[f.name]
            if f.init and (tp is float or (_is_union(tp) and float in typing.get_args(tp))):
                out.append(pytest.param(cls, f.name, id=f"{cls.__name__}.{f.name}"))
    return out


@pytest.mark.parametrize(("cls", "name"), _float_fields())
def test_nan_is_refused_in_every_float_field(cls, name):
    with pytest.raises(ConfigError) as info:
        dataclasses.replace(SAMPLES[cls], **{name: math.nan})
    key = info.value.key
    assert key == name or key.startswith(f"{name}[")


def test_a_nested_table_names_its_key_path_once():
    table = Scenario.load("arm2dof-ideal").to_dict()
    table["diagnosis"]["identification"]["period"] = -1.0
    with pytest.raises(ConfigError) as info:
        Scenario.from_dict(table, source="x.toml")
    assert info.value.key == "diagnosis.identification.period"


def test_error_rate_given_as_a_string_is_the_enum_member():
    controller = Scenario.load("arm2dof-ideal").controller
    observed = dataclasses.replace(controller, error_rate="observer")
    assert observed.error_rate is SignalSource.OBSERVER
    assert observed == dataclasses.replace(controller, error_rate=SignalSource.OBSERVER)
    with pytest.raises(
        ConfigError,
        match=r"^error_rate: unknown value 'measure'; valid: "
        r"'measured', 'observer'$",
    ):
        dataclasses.replace(controller, error_rate="measure")


def test_the_toml_reader_and_the_constructor_give_the_same_message():
    with pytest.raises(ConfigError) as python:
        ControllerSpec(error_rate="measure")
    with pytest.raises(ConfigError) as toml:
        Scenario.from_toml(
            Scenario.load("arm2dof-ideal")
            .to_toml()
            .replace('error_rate = "measured"', 'error_rate = "measure"'),
            source="x.toml",
        )
    assert toml.value.detail == python.value.detail
    assert str(toml.value) == f"x.toml: controller.error_rate: {python.value.detail}"


def test_a_wrong_type_is_also_a_type_error():
    with pytest.raises(TypeError, match=r"^duration: expected a number, got str '3'$"):
        Scenario.load("arm2dof-ideal").replace(duration="3")
    with pytest.raises(ConfigTypeError, match=r"^plant: expected a PlantSpec, got dict \{\}$"):
        Scenario.load("arm2dof-ideal").replace(plant={})


def test_arrays_and_paths_are_coerced():
    c = ControllerSpec(kp=np.array([1, 2]), ki=[0.0, 0.5], kd=(1, 1))
    assert c.kp == (1.0, 2.0) and type(c.kp[0]) is float
    assert c.ki == (0.0, 0.5) and c.kd == (1.0, 1.0)
    s = Scenario.load("arm2dof-ideal")
    assert s.replace(description=Path("a/b")).description == str(Path("a/b"))


def test_gains_need_one_value_per_joint_each():
    with pytest.raises(ConfigError, match=r"^kd: kp, ki, kd need the same length, got 2, 2, 1$"):
        ControllerSpec(kp=(1.0, 2.0), ki=(1.0, 2.0), kd=(1.0,))


def test_a_threshold_may_be_infinite_but_not_nan():
    assert Cusum(threshold=math.inf).threshold == math.inf
    assert Cusum(threshold=(1.0, math.inf)).threshold == (1.0, math.inf)
    with pytest.raises(ConfigError, match=r"threshold"):
        Cusum(threshold=(1.0, math.nan))
    with pytest.raises(ConfigError, match=r"^momentum_gain: must be a finite number"):
        DiagnosisSpec(momentum_gain=math.inf)


class _Mode(enum.Enum):
    A = "a"
    B = "b"


@validated
@dataclass(frozen=True)
class _NewSpec:
    """A spec with no checks of its own: its fields are checked from their types alone."""

    mode: _Mode = _Mode.A
    gains: tuple[float, ...] = ()
    limit: float | None = None
    level: float = field(default=1.0, metadata=ALLOW_INF)


def test_a_new_spec_is_checked_from_its_annotations():
    spec = _NewSpec(mode="b", gains=[1, 2], limit=3)
    assert spec == _NewSpec(mode=_Mode.B, gains=(1.0, 2.0), limit=3.0)
    assert _NewSpec(level=math.inf).level == math.inf
    with pytest.raises(ConfigError, match=r"^mode: unknown value 'c'; valid: 'a', 'b'$"):
        _NewSpec(mode="c")
    with pytest.raises(ConfigError, match=r"^gains\[1\]: expected a number, got str 'x'$"):
        _NewSpec(gains=(1.0, "x"))
    with pytest.raises(ConfigError, match=r"^limit: must be a finite number, got inf$"):
        _NewSpec(limit=math.inf)
    with pytest.raises(ConfigError, match=r"^gains: expected an array, got float 1.0$"):
        dataclasses.replace(spec, gains=1.0)
    assert from_dict(_NewSpec, {"mode": "b", "gains": [1]}) == _NewSpec(mode=_Mode.B, gains=(1.0,))
