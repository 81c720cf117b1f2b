"""Campaign size axes: units, log spacing, per-type axes, σ and the peak command."""

import math
from pathlib import Path

import numpy as np
import pytest

import fdi
from fdi.campaign import load_campaign, make_plan
from fdi.campaign.size_axis import SizeUnit, size_values
from fdi.campaign.sizes import Sizer, peak_command, residual_sigma
from fdi.errors import ConfigError
from fdi.faults import FaultType
from fdi.faults.sizing import fault_size, sigma_unit
from fdi.faults.spec import fault_types
from fdi.sim.fit import calibrate_scenario

SPEC = """
name = "sized"
scenario = "arm2dof-ideal"
duration = 1.0
seed = 3

[faults]
types = ["actuator_bias", "sensor_bias", "actuator_saturation", "sensor_gain"]
joints = [2]
unit = "sigma"
sizes = {log = [1.0, 100.0], n = 3}
onset = [0.5, 0.5]
duration = 0.2

[faults.by_type.actuator_saturation]
unit = "fraction"
sizes = [0.1, 0.5]

[faults.by_type.sensor_gain]
unit = "natural"
sizes = [0.001]

[diagnosis]
calibration_runs = 1
"""


def test_log_spaced_sizes_and_their_checks():
    assert size_values({"log": [1.0, 100.0], "n": 3}, SizeUnit.SIGMA, "sizes") == (1.0, 10.0, 100.0)
    four = size_values({"log": [0.01, 0.08], "n": 4}, SizeUnit.FRACTION, "sizes")
    assert np.allclose(four, [0.01, 0.02, 0.04, 0.08], rtol=1e-12)
    assert size_values({"log": [2.0, 2.0], "n": 1}, SizeUnit.NATURAL, "s") == (2.0,)
    assert size_values([-0.5, 3], SizeUnit.NATURAL, "s") == (-0.5, 3.0)
    bad = [
        ({"log": [0.0, 1.0], "n": 3}, SizeUnit.SIGMA, "sizes.log"),
        ({"log": [2.0, 1.0], "n": 3}, SizeUnit.SIGMA, "sizes.log"),
        ({"log": [1.0, 2.0], "n": 0}, SizeUnit.SIGMA, "sizes.n"),
        ({"log": [1.0, 2.0], "count": 3}, SizeUnit.SIGMA, "sizes"),
        ({"log": [0.5, 2.0], "n": 3}, SizeUnit.FRACTION, "sizes[2]"),  # 2 > 1
        ([0.0], SizeUnit.NATURAL, "sizes[0]"),
        ([], SizeUnit.SIGMA, "sizes"),
    ]
    for value, unit, key in bad:
        with pytest.raises(ConfigError) as e:
            size_values(value, unit, "sizes")
        assert e.value.key == key, value


def test_an_unknown_unit_or_axis_key_names_it(tmp_path):
    for old, new, key in (
        ('unit = "natural"\nsizes = [0.001]', 'unit = "volts"\nsizes = [0.001]', "unit"),
        ('unit = "natural"\nsizes = [0.001]', 'unit = "natural"\nvalues = [1]', "by_type"),
    ):
        path = tmp_path / "bad.toml"
        path.write_text(SPEC.replace(old, new))
        with pytest.raises(ConfigError) as e:
            load_campaign(path)
        assert key in e.value.key


@pytest.fixture(scope="module")
def plan(tmp_path_factory):
    path = Path(tmp_path_factory.mktemp("sized")) / "sized.toml"
    path.write_text(SPEC)
    return make_plan(load_campaign(path))


def test_sizes_in_sigma_are_multiples_of_the_calibrated_residual_scale(plan):
    robot = fdi.Robot.load("arm2dof")
    cal = calibrate_scenario(plan.base.replace(name="sized-calibration"))
    sr, sc = residual_sigma(cal, "cusum")
    assert sr.shape == sc.shape == (2,) and np.all(sr > 0) and np.all(sc > 0)
    nv = cal.nv
    assert np.array_equal(
        np.concatenate([sr, sc]), np.asarray(cal.detectors["cusum"].noise.scale)[: 2 * nv]
    )
    faults = {}
    for r in plan.runs:
        f = r.facts["fault"]
        faults[f["type"], f["size_level"]] = (f, r.run_id)
    # actuator bias: k σ_r of the elbow, N·m; sensor bias: k σ_c dt, rad
    for k in (1.0, 10.0, 100.0):
        bias, run_id = faults["actuator_bias", k]
        assert bias["size_unit"] == "sigma" and bias["size_fraction"] is None
        assert math.isclose(bias["size"], k * sr[1], rel_tol=1e-11)
        sensor, _ = faults["sensor_bias", k]
        assert math.isclose(sensor["size"], k * sc[1] * plan.base.dt, rel_tol=1e-11)
    assert faults["actuator_bias", 10.0][1].endswith("actuator_bias-j2-10sigma")
    gain, run_id = faults["sensor_gain", 0.001]
    assert gain["size"] == 0.001 and gain["size_unit"] == "natural"
    assert run_id.endswith("sensor_gain-j2-0p001")
    # the saturation clips a fraction off the peak command the trajectory needs
    peak = peak_command(plan.base, robot)
    for f in (0.1, 0.5):
        sat, run_id = faults["actuator_saturation", f]
        assert math.isclose(sat["size"], (1 - f) * peak[1], rel_tol=1e-11)
        assert sat["size_fraction"] == f and run_id.endswith(f"-{round(f * 100)}pct")
    assert peak[1] < 0.1 * robot.effort_max[1]  # far below the limit: (1 - f) τ_max never bites


def test_a_type_without_a_size_in_sigma_is_refused_naming_its_own_axis(tmp_path):
    path = tmp_path / "s.toml"
    path.write_text(SPEC.replace("[faults.by_type.sensor_gain]", "[faults.by_type.friction]"))
    with pytest.raises(ConfigError, match=r"sensor_gain has no size in σ.*by_type\.sensor_gain"):
        make_plan(load_campaign(path))


def test_sigma_units_of_each_type():
    robot = fdi.Robot.load("arm2dof")
    sr, sc, dt = [0.2, 0.02], [0.03, 0.04], 1e-3
    kw = dict(sigma_residual=sr, sigma_consistency=sc, dt=dt, peak_command=[30.0, 2.0])
    unit = {t: sigma_unit(t, robot, 2, **kw) for t in fault_types()}
    assert unit[FaultType.ACTUATOR_BIAS] == unit[FaultType.EXTERNAL_STEP] == 0.02
    assert math.isclose(unit[FaultType.COLLISION], 0.02 / 0.3, rel_tol=1e-12)  # d_2 = 0.3 m
    assert math.isclose(unit[FaultType.LOSS_OF_EFFECTIVENESS], 0.01, rel_tol=1e-12)
    assert math.isclose(unit[FaultType.SENSOR_BIAS], 0.04e-3, rel_tol=1e-12)
    assert math.isclose(unit[FaultType.SENSOR_NOISE], 0.04e-3 / math.sqrt(2), rel_tol=1e-12)
    assert unit[FaultType.SENSOR_DRIFT] == 0.04
    payload = sigma_unit(FaultType.PAYLOAD, robot, None, **kw)
    assert math.isclose(payload, 0.2 / (9.81 * 0.8), rel_tol=1e-3)  # σ_r,1 / (g d_1)
    for t in (FaultType.ACTUATOR_SATURATION, FaultType.SENSOR_GAIN, FaultType.FRICTION):
        assert unit[t] is None


def test_saturation_relative_to_the_peak_command():
    robot = fdi.Robot.load("arm2dof")
    assert fault_size("actuator_saturation", 0.25, robot, 2, peak_command=[30.0, 2.0]) == 1.5
    assert math.isclose(
        fault_size("actuator_saturation", 0.25, robot, 2), 0.75 * robot.effort_max[1]
    )
    with pytest.raises(ConfigError, match="peak command"):
        fault_size("actuator_saturation", 0.25, robot, 2, peak_command=[30.0, 0.0])


def test_a_saturation_sized_on_the_peak_command_bites():
    base = fdi.Scenario.load("arm2dof-nominal").ideal().replace(duration=2.0)
    robot = fdi.Robot.load("arm2dof")
    sizer = Sizer(base, robot)
    limit = sizer.natural(FaultType.ACTUATOR_SATURATION, SizeUnit.FRACTION, 0.3, 1)
    spec = fdi.parse_fault(f"actuator_saturation:joint=1,t=0.5,size={limit}")
    run = fdi.simulate(base.replace(faults=(spec,)))
    applied = np.abs(run.tau_applied[600:, 0])
    assert applied.max() <= limit + 1e-9
    assert np.mean(np.abs(run.tau_cmd[600:, 0]) > limit) > 0.05  # the command is clipped
