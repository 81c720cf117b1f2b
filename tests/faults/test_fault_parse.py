"""Faults on the command line and in scenario tables: parsing, round trips, and every bad input."""

from __future__ import annotations

import sys

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from fdi.errors import ConfigError, FdiError
from fdi.faults import (
    FaultSchedule,
    FaultSpec,
    FaultType,
    SensorChannel,
    fault_from_dict,
    fault_keys,
    format_fault,
    parse_fault,
    validate_faults,
)
from fdi.faults.spec import fault_types
from fdi.robot import Robot

if sys.version_info >= (3, 11):
    import tomllib
else:  # pragma: no cover
    import tomli as tomllib

VALID_TYPES = (
    "actuator_bias, loss_of_effectiveness, actuator_stuck, actuator_saturation, sensor_bias, "
    "sensor_drift, sensor_freeze, sensor_noise, sensor_dropout, sensor_gain, external_impulse, "
    "external_step, external_sine, collision, payload, friction"
)
OK = {"type": "actuator_bias", "joint": 1, "t": 0.5, "size": 2.0}


def test_parse_the_documented_example():
    spec = parse_fault("actuator_bias:joint=2,t=1.0,size=5")
    assert spec == FaultSpec(FaultType.ACTUATOR_BIAS, t=1.0, joint=2, size=5.0)
    assert spec.duration is None and spec.end == float("inf")
    assert format_fault(spec) == "actuator_bias:joint=2,t=1.0,size=5.0"


def test_parse_names_vectors_enums_and_quotes():
    spec = parse_fault(
        " collision : link=forearm, t=2, duration=0.05, size=40, direction=[0, 0,-1],"
        "point=[0.15,0,0] "
    )
    assert spec.link == "forearm" and spec.direction == (0.0, 0.0, -1.0)
    assert spec.point == (0.15, 0.0, 0.0) and spec.t == 2.0 and spec.size == 40.0
    noise = parse_fault("sensor_noise:joint=elbow,t=0.5,size=0.01,channel=velocity,seed=7")
    assert noise.joint == "elbow" and noise.channel is SensorChannel.VELOCITY and noise.seed == 7
    assert parse_fault('sensor_bias:joint="2",t=0,size=1').joint == "2"  # a joint named 2
    assert parse_fault('sensor_bias:joint="a,b",t=0,size=1').joint == "a,b"


def test_scenario_tables_from_toml(arm2dof):
    text = """
    [[fault]]
    type = "sensor_drift"
    joint = "shoulder"
    t = 1.0
    duration = 0.5
    size = -0.02
    channel = "position"

    [[fault]]
    type = "collision"
    t = 2.0
    size = 30.0
    direction = [1, 0, 0]
    """
    faults = validate_faults(tomllib.loads(text)["fault"], arm2dof, duration=4.0)
    assert [f.spec.type for f in faults] == [FaultType.SENSOR_DRIFT, FaultType.COLLISION]
    assert faults[0].joint == 0 and (faults[0].k_start, faults[0].k_end) == (1000, 1500)
    assert faults[1].joint == 1 and faults[1].label_joints == (0, 1)  # tool0 rides on the elbow
    assert faults[1].k_end == 4000  # permanent: to the end of the run


def test_keys_per_type():
    assert fault_keys(FaultType.ACTUATOR_BIAS) == (("type", "t", "joint", "size"), ("duration",))
    assert fault_keys(FaultType.EXTERNAL_IMPULSE)[0] == ("type", "t", "joint", "size", "duration")
    assert fault_keys(FaultType.PAYLOAD) == (("type", "t", "size"), ("duration",))


# -- round trips ---------------------------------------------------------------------------------

_num = st.floats(min_value=1e-6, max_value=1e3, allow_nan=False, allow_infinity=False)
_signed = st.one_of(_num, _num.map(lambda x: -x))
_time = st.floats(min_value=0.0, max_value=100.0, allow_nan=False)
_joint = st.one_of(
    st.integers(1, 7),
    st.sampled_from(["shoulder", "elbow", "2", "wrist 1", "a,b", "x=y", "[j]", ""]),
)
_vec = st.tuples(_signed, _signed, _signed)


@st.composite
def specs(draw) -> FaultSpec:
    fault_type = draw(st.sampled_from(list(fault_types())))
    T = FaultType
    kw: dict = {"t": draw(_time)}
    if fault_type == T.EXTERNAL_IMPULSE or draw(st.booleans()):
        kw["duration"] = draw(_num)
    required, optional = fault_keys(fault_type)
    if "joint" in required:
        kw["joint"] = draw(_joint)
    if "size" in required:
        kw["size"] = {
            T.LOSS_OF_EFFECTIVENESS: draw(st.floats(0.001, 1.0)),
            T.SENSOR_GAIN: draw(st.floats(-0.999, 5.0).filter(lambda x: x != 0)),
        }.get(fault_type, draw(_signed))
        if fault_type in (T.ACTUATOR_SATURATION, T.SENSOR_NOISE, T.EXTERNAL_SINE, T.COLLISION):
            kw["size"] = abs(kw["size"])
        if fault_type == T.PAYLOAD:
            kw["size"] = abs(kw["size"])
    if "channel" in optional and draw(st.booleans()):
        kw["channel"] = draw(st.sampled_from(list(SensorChannel)))
    if "seed" in optional and draw(st.booleans()):
        kw["seed"] = draw(st.integers(0, 2**40))
    if "probability" in optional and draw(st.booleans()):
        kw["probability"] = draw(st.floats(0.01, 1.0))
    if fault_type == T.EXTERNAL_SINE:
        kw["frequency"] = draw(_num)
        if draw(st.booleans()):
            kw["phase"] = draw(_signed)
    if fault_type == T.COLLISION:
        kw["direction"] = draw(_vec)
        if draw(st.booleans()):
            kw["point"] = draw(_vec)
        if draw(st.booleans()):
            kw[draw(st.sampled_from(["link", "joint"]))] = draw(_joint.map(str)) or "forearm"
    if fault_type == T.FRICTION:
        kw["viscous"] = draw(_num)
        if draw(st.booleans()):
            kw["coulomb"] = draw(_num)
        if draw(st.booleans()):
            kw["epsilon"] = draw(_num)
    return FaultSpec(fault_type, **kw)


@settings(max_examples=300, deadline=None)
@given(specs())
def test_cli_round_trip(spec):
    text = format_fault(spec)
    assert parse_fault(text) == spec
    assert format_fault(parse_fault(text)) == text
    assert fault_from_dict(spec.to_dict()) == spec


@pytest.mark.parametrize("fault_type", list(fault_types()), ids=str)
def test_every_type_parses_from_its_required_keys(fault_type):
    values = {"t": "0.1", "joint": "1", "size": "0.5", "duration": "0.2", "frequency": "3"}
    values["direction"] = "[0,0,1]"
    required, _ = fault_keys(fault_type)
    items = [f"{k}={values[k]}" for k in required if k in values]
    if fault_type == FaultType.FRICTION:
        items.append("viscous=1")
    spec = parse_fault(f"{fault_type}:" + ",".join(items))
    assert spec.type == fault_type
    assert parse_fault(format_fault(spec)) == spec


# -- bad input -----------------------------------------------------------------------------------


def _error(arm, fault, duration: float = 4.0) -> ConfigError:
    with pytest.raises(ConfigError) as info:
        validate_faults([OK, OK, fault], arm, duration=duration, source="s.toml")
    assert isinstance(info.value, FdiError)
    return info.value


@pytest.mark.parametrize(
    ("change", "key", "message"),
    [
        (
            {"type": "actuator_bais"},
            "type",
            f"unknown fault type 'actuator_bais'; valid: {VALID_TYPES}",
        ),
        (
            {"joint": 3},
            "joint",
            "joint 3 does not exist on 'arm2dof'; valid: 1..2 or a joint name (shoulder, elbow)",
        ),
        (
            {"joint": 0},
            "joint",
            "joint 0 does not exist on 'arm2dof'; valid: 1..2 or a joint name (shoulder, elbow)",
        ),
        (
            {"joint": "wrist"},
            "joint",
            "joint 'wrist' does not exist on 'arm2dof'; valid: 1..2 "
            "or a joint name (shoulder, elbow)",
        ),
        ({"joint": 1.5}, "joint", "expected a joint index from 1 or a joint name, got 1.5"),
        ({"t": 4.0}, "t", "onset 4.0 s is outside the run; valid: [0, 4) s"),
        ({"t": 7.5}, "t", "onset 7.5 s is outside the run; valid: [0, 4) s"),
        ({"t": -1.0}, "t", "onset must be >= 0 s, got -1.0"),
        (
            {"t": 3.9995},
            "t",
            "onset 3.9995 s is after the last control step of the run; valid: [0, 3.999] s",
        ),
        (
            {"duration": -0.5},
            "duration",
            "must be > 0 s (or absent for a permanent fault), got -0.5",
        ),
        ({"duration": 0.0}, "duration", "must be > 0 s (or absent for a permanent fault), got 0.0"),
        (
            {"t": 0.5001, "duration": 0.0005},
            "duration",
            "the window [0.5001, 0.5006) s holds no "
            "control step of dt = 0.001 s; valid: duration > 0.0009 s",
        ),
        (
            {"type": "loss_of_effectiveness", "size": 1.5},
            "size",
            "loss_of_effectiveness size 1.5 is outside its valid range: (0, 1], the fraction of "
            "torque lost",
        ),
        (
            {"type": "loss_of_effectiveness", "size": 0.0},
            "size",
            "loss_of_effectiveness size 0.0 is outside its valid range: (0, 1], the fraction of "
            "torque lost",
        ),
        (
            {"type": "loss_of_effectiveness", "size": -0.2},
            "size",
            "loss_of_effectiveness size -0.2 is outside its valid range: (0, 1], the fraction of "
            "torque lost",
        ),
        (
            {"size": 0.0},
            "size",
            "actuator_bias size 0.0 is outside its valid range: any nonzero torque, N·m",
        ),
        (
            {"type": "actuator_saturation", "joint": 2, "size": -5.0},
            "size",
            "actuator_saturation size -5.0 is outside its valid range: > 0 N·m, the reduced "
            "torque limit",
        ),
        (
            {"type": "actuator_saturation", "joint": 2, "size": 95.0},
            "size",
            "reduced limit 95.0 N·m is not below the effort limit of joint 2 (elbow); "
            "valid: (0, 90.59) N·m",
        ),
        (
            {"type": "sensor_noise", "size": -0.1},
            "size",
            "sensor_noise size -0.1 is outside its valid range: > 0, a standard deviation in rad "
            "(rad/s on velocity)",
        ),
        (
            {"type": "sensor_gain", "size": -1.0},
            "size",
            "sensor_gain size -1.0 is outside its valid range: (-1, 0) or (0, inf), the relative "
            "gain error: y = (1 + size) y",
        ),
        (
            {"type": "external_sine", "size": -4.0, "frequency": 2.0},
            "size",
            "external_sine size -4.0 is outside its valid range: > 0 N·m, the amplitude",
        ),
        (
            {"type": "external_sine", "size": 4.0, "frequency": 600.0},
            "frequency",
            "600.0 Hz is not below the Nyquist frequency of dt = 0.001 s; valid: (0, 500) Hz",
        ),
        (
            {"type": "payload", "joint": None, "size": -2.0},
            "size",
            "payload size -2.0 is outside its valid range: > 0 kg",
        ),
        (
            {"type": "collision", "joint": None, "size": -10.0, "direction": [0, 0, 1]},
            "size",
            "collision size -10.0 is outside its valid range: > 0 N, the force magnitude (the "
            "sign is in direction)",
        ),
        (
            {"type": "collision", "joint": None, "link": "hand", "direction": [0, 0, 1]},
            "link",
            "link 'hand' does not exist or does not move on 'arm2dof'; valid: upper_arm, "
            "forearm, tool0",
        ),
        (
            {"type": "collision", "joint": None, "link": "base_link", "direction": [0, 0, 1]},
            "link",
            "link 'base_link' does not exist or does not move on 'arm2dof'; valid: upper_arm, "
            "forearm, tool0",
        ),
        (
            {"type": "collision", "joint": None, "direction": [0, 0, 0]},
            "direction",
            "must be a nonzero world-frame vector, got [0, 0, 0]",
        ),
        (
            {"type": "friction", "size": None, "coulomb": -1.0},
            "coulomb",
            "must be >= 0 N·m, got -1.0",
        ),
        (
            {"type": "friction", "size": None},
            "viscous",
            "friction needs viscous > 0 N·m·s/rad or coulomb > 0 N·m",
        ),
        (
            {"type": "sensor_dropout", "size": None, "probability": 1.5},
            "probability",
            "must be in (0, 1], got 1.5",
        ),
        (
            {"type": "external_impulse"},
            "duration",
            "external_impulse needs duration; its keys: type, t, joint, size, duration",
        ),
        (
            {"type": "payload"},
            "joint",
            "unknown key 'joint' for payload; valid keys: type, t, size (optional: duration)",
        ),
        (
            {"frequency": 3.0},
            "frequency",
            "unknown key 'frequency' for actuator_bias; valid keys: type, t, joint, size "
            "(optional: duration)",
        ),
        (
            {"type": "actuator_stuck"},
            "size",
            "unknown key 'size' for actuator_stuck; valid keys: type, t, joint (optional: "
            "duration)",
        ),
        (
            {"size": None},
            "size",
            "actuator_bias needs size; its keys: type, t, joint, size (optional: duration)",
        ),
        ({"size": "big"}, "size", "expected a number, got str 'big'"),
        (
            {"channel": "position"},
            "channel",
            "unknown key 'channel' for actuator_bias; valid "
            "keys: type, t, joint, size (optional: duration)",
        ),
        (
            {"type": "sensor_bias", "channel": "temperature"},
            "channel",
            "unknown value 'temperature'; valid: 'position', 'velocity', 'both'",
        ),
    ],
    ids=lambda x: x if isinstance(x, str) and len(x) < 12 else None,
)
def test_bad_fault_names_its_key_and_the_valid_range(arm2dof, change, key, message):
    fault = {k: v for k, v in {**OK, **change}.items() if v is not None}
    e = _error(arm2dof, fault)
    assert e.key == f"faults[2].{key}"
    assert e.detail == message
    assert str(e) == f"s.toml: faults[2].{key}: {message}"


def test_bad_command_line_items():
    cases = {
        "": (
            "",
            "empty fault; expected TYPE:KEY=VALUE,..., e.g. actuator_bias:joint=2,t=1.0,size=5",
        ),
        "actuator_bias:joint=1,t=0,size": (
            "",
            "expected KEY=VALUE, got 'size'; e.g. actuator_bias:joint=2,t=1.0,size=5",
        ),
        "actuator_bias:joint=1,t=0,size=1,t=2": ("t", "given twice"),
        "actuator_bias:type=x,joint=1,t=0,size=1": (
            "type",
            "the type goes before ':', not in a key",
        ),
        "bias:joint=1,t=0,size=1": ("type", f"unknown fault type 'bias'; valid: {VALID_TYPES}"),
        "actuator_bias:jiont=1,t=0,size=1": (
            "jiont",
            "unknown key 'jiont' for actuator_bias; valid keys: type, t, joint, size (optional: "
            "duration)",
        ),
        "actuator_bias:joint=1,size=1": ("t", "required key is missing"),
    }
    for text, (key, message) in cases.items():
        with pytest.raises(ConfigError) as info:
            parse_fault(text)
        assert (info.value.key, info.value.detail) == (key, message), text
        assert info.value.source == f"fault {text!r}"
    with pytest.raises(ConfigError) as info:
        validate_faults(
            ["actuator_bias:joint=1,t=0,size=1", "x:t=0"], Robot.load("arm2dof"), duration=1.0
        )
    assert info.value.key == "faults[1].type"


def test_schedule_names_the_row_of_a_bad_fault(arm2dof):
    with pytest.raises(ConfigError) as info:
        FaultSchedule(
            arm2dof,
            [[OK], [OK, {**OK, "joint": 5}]],
            dt=1e-3,
            n_steps=4000,
            sources=["a.toml", "b.toml"],
        )
    assert str(info.value).startswith("b.toml: faults[1].joint: joint 5 does not exist")
    with pytest.raises(ConfigError, match="expected 2 seeds, got 1"):
        FaultSchedule(arm2dof, [[OK], []], dt=1e-3, n_steps=4000, seeds=[1])


def test_unknown_type_in_python_lists_the_valid_ones():
    with pytest.raises(ConfigError) as info:
        FaultSpec("gremlin", t=0.0)  # type: ignore[arg-type]
    assert info.value.key == "type"
    assert info.value.detail == f"unknown fault type 'gremlin'; valid: {VALID_TYPES}"
    assert FaultSpec("payload", t=0.0, size=1.0).type == FaultType.PAYLOAD  # type: ignore[arg-type]
