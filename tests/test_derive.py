"""Scenario.for_robot: a derived scenario keeps the URDF's limits and runs unsaturated."""

from __future__ import annotations

import dataclasses
import json
import re
import sys
from pathlib import Path

import numpy as np
import pytest

from fdi.campaign.plan import make_plan
from fdi.campaign.spec import load_campaign
from fdi.cli import main
from fdi.derive import (
    EFFORT_FRACTION,
    INERTIA_MARGIN,
    MIN_PID_SHARE,
    POSITION_CLEARANCE,
    VELOCITY_FRACTION,
    derive_scenario,
)
from fdi.derive_collision import collision_check
from fdi.derive_mismatch import (
    FRICTION_STEP,
    PANDA_COULOMB,
    PANDA_VISCOUS,
    derived_mismatch,
    smallest_joint_inertia,
)
from fdi.derive_toml import derived_toml
from fdi.errors import ConfigError
from fdi.robot import Robot
from fdi.scenario import Scenario
from fdi.sim.plan import plan_reference
from fdi.sim.simulate import simulate

#: A 3-joint arm: continuous yaw, revolute shoulder, prismatic slide (stroke 0-0.3 m).
RPP_URDF = """<?xml version="1.0"?>
<robot name="rpp">
  <link name="base_link"/>
  <joint name="yaw" type="continuous">
    <parent link="base_link"/><child link="turret"/>
    <origin xyz="0 0 0.3"/><axis xyz="0 0 1"/>
    <limit velocity="0.8" effort="120"/>
  </joint>
  <link name="turret">
    <inertial><origin xyz="0 0 0.05"/><mass value="3.0"/>
      <inertia ixx="0.01" ixy="0" ixz="0" iyy="0.01" iyz="0" izz="0.008"/></inertial>
  </link>
  <joint name="shoulder" type="revolute">
    <parent link="turret"/><child link="boom"/>
    <origin xyz="0 0 0.1"/><axis xyz="0 -1 0"/>
    <limit lower="-0.5" upper="1.4" velocity="0.8" effort="250"/>
  </joint>
  <link name="boom">
    <inertial><origin xyz="0.2 0 0"/><mass value="4.0"/>
      <inertia ixx="0.004" ixy="0" ixz="0" iyy="0.06" iyz="0" izz="0.06"/></inertial>
  </link>
  <joint name="slide" type="prismatic">
    <parent link="boom"/><child link="shaft"/>
    <origin xyz="0.4 0 0"/><axis xyz="1 0 0"/>
    <limit lower="0.0" upper="0.3" velocity="0.2" effort="400"/>
  </joint>
  <link name="shaft">
    <inertial><origin xyz="0.15 0 0"/><mass value="1.5"/>
      <inertia ixx="0.0005" ixy="0" ixz="0" iyy="0.012" iyz="0" izz="0.012"/></inertial>
  </link>
  <joint name="tool_joint" type="fixed">
    <parent link="shaft"/><child link="tool0"/><origin xyz="0.3 0 0"/>
  </joint>
  <link name="tool0"/>
</robot>
"""

FAST = ["arm2dof", "ur5", "panda"]
SLOW = ["ur3", "ur10", "xarm7", "z1", "so101", "kinova"]


@pytest.fixture(scope="module")
def rpp(tmp_path_factory: pytest.TempPathFactory) -> Path:
    path = tmp_path_factory.mktemp("rpp") / "rpp.urdf"
    path.write_text(RPP_URDF)
    return path


def _check_limits(scenario: Scenario) -> None:
    """The planned reference against the URDF's numbers, read from the file by Pinocchio."""
    robot = Robot.load(scenario.robot)
    ref = plan_reference(scenario, robot)
    lo, hi = robot.q_min, robot.q_max
    finite = np.isfinite(lo) & np.isfinite(hi)
    span = np.where(finite, hi - lo, 0.0)
    # the search plans every 10 ms, the run every 1 ms: allow 1 % of the range and limit
    assert np.all((ref.q >= lo + (POSITION_CLEARANCE - 0.01) * span) | ~finite)
    assert np.all((ref.q <= hi - (POSITION_CLEARANCE - 0.01) * span) | ~finite)
    assert np.all(np.abs(ref.qd) <= (VELOCITY_FRACTION + 0.01) * robot.v_max)
    fv = scenario.plant.mismatch.per_joint("viscous", robot.nv)
    fc = scenario.plant.mismatch.per_joint("coulomb", robot.nv)
    tau = np.abs(robot.inverse_dynamics(ref.q, ref.qd, ref.qdd))
    need = (1 + INERTIA_MARGIN) * tau + fv * np.abs(ref.qd) + fc
    assert np.all(need <= (EFFORT_FRACTION - MIN_PID_SHARE + 0.01) * robot.effort_max)


def _check_unsaturated(scenario: Scenario) -> np.ndarray:
    """A 1 s fault-free run on the true arm; returns peak |τ_cmd| / effort per joint.

    The loop alone: the diagnosis (and its fitting chain) does not act on the command.
    """
    quiet = dataclasses.replace(scenario.diagnosis, enabled=False)
    run = simulate(scenario.replace(duration=1.0, diagnosis=quiet), cache=False)
    assert run.status == "ok"
    robot = Robot.load(scenario.robot)
    ratio = np.abs(run.tau_cmd).max(axis=0) / robot.effort_max
    assert np.all(ratio < EFFORT_FRACTION), ratio
    return ratio


@pytest.mark.parametrize("name", FAST)
def test_derived_scenario_keeps_the_urdf_limits_and_runs_unsaturated(name: str) -> None:
    scenario = Scenario.for_robot(name, duration=2.0)
    assert scenario.robot == name
    assert len(scenario.controller.kp or ()) == Robot.load(name).nv
    _check_limits(scenario)
    _check_unsaturated(scenario)


@pytest.mark.slow
@pytest.mark.parametrize("name", SLOW)
def test_every_listed_arm_derives_within_limits_and_runs_unsaturated(name: str) -> None:
    scenario = Scenario.for_robot(name, duration=2.0)
    _check_limits(scenario)
    _check_unsaturated(scenario)


def test_prismatic_and_continuous_joints(rpp: Path) -> None:
    derivation = derive_scenario(rpp, duration=2.0)
    scenario = Scenario.from_dict(derivation.table)
    assert scenario.robot == str(rpp)
    assert derivation.q_min[0] == -np.inf and derivation.q_max[2] == 0.3
    # the slide moves within its 0-0.3 m stroke, 5 % clear of both ends
    assert 0.015 - 0.003 <= derivation.q_low[2] <= derivation.q_high[2] <= 0.285 + 0.003
    assert "fewer than two collision bodies" in derivation.collision
    _check_limits(scenario)
    _check_unsaturated(scenario)


def test_self_collision_flags_the_folded_elbow_of_the_ur5() -> None:
    check = collision_check(Robot.load("ur5"))
    assert check.description.startswith("checked with hpp-fcl: ")
    upright = np.array([[0.0, -np.pi / 2, 0.0, -np.pi / 2, 0.0, 0.0]])
    assert not check.collides(np.zeros((1, 6))) and not check.collides(upright)
    # the elbow folded to 3 rad puts the forearm through the base and the wrists into the upper arm
    assert check.collides(np.array([[0.0, 0.0, 3.0, 0.0, 0.0, 0.0]]))


def test_an_arm_too_weak_for_its_own_weight_is_refused(tmp_path: Path) -> None:
    weak = tmp_path / "weak.urdf"
    # the shoulder holds 4 kg at 0.2 m and 1.5 kg beyond: 7.8 N·m of gravity at least
    weak.write_text(RPP_URDF.replace('velocity="0.8" effort="250"', 'velocity="0.8" effort="2"'))
    with pytest.raises(
        ConfigError, match=r"no ellipse around 3 drawn configurations keeps '.*weak"
    ):
        derive_scenario(weak, duration=1.0, candidates=2)


def test_friction_scales_with_effort_and_the_panda_takes_gaz() -> None:
    ur5 = Scenario.for_robot("ur5", duration=1.0).plant.mismatch
    effort = Robot.load("ur5").effort_max
    np.testing.assert_allclose(ur5.viscous, 0.057 * effort, rtol=5e-3)
    np.testing.assert_allclose(ur5.coulomb, 0.04 * effort, rtol=5e-3)
    assert ur5.actuator_delay == 4
    panda = Scenario.for_robot("panda", duration=1.0).plant.mismatch
    assert panda.viscous == PANDA_VISCOUS and panda.coulomb == PANDA_COULOMB
    assert len(panda.viscous) == 7 and panda.actuator_delay == 1


def test_friction_is_capped_where_the_urdf_inertia_is_too_small() -> None:
    """UR3's wrist 3 moves 0.0008 kg·m²: 0.057 s/rad x 54 N·m would make F_v dt / m_eff 3.8."""
    robot = Robot.load("ur3")
    mismatch = derived_mismatch(robot)
    m_eff = smallest_joint_inertia(robot)
    step = np.asarray(mismatch.viscous) * 1e-3 / m_eff
    assert np.all(step <= FRICTION_STEP * 1.01)
    assert step[-1] == pytest.approx(FRICTION_STEP, rel=0.01)  # capped
    np.testing.assert_allclose(mismatch.viscous[0], 0.057 * robot.effort_max[0], rtol=5e-3)


def test_panda_gains_respect_the_derivative_step() -> None:
    """Joints 1 and 3 of the Panda move little inertia alone: their Kd must stay small."""
    from fdi.derive import LAG_PHASE

    derivation = derive_scenario("panda", duration=1.0)
    robot = Robot.load("panda")
    ref = plan_reference(Scenario.from_dict(derivation.table), robot)
    m_eff = 1.0 / np.diagonal(np.linalg.inv(robot.mass_matrix(ref.q[::20])), axis1=1, axis2=2)
    kd = np.asarray(Scenario.from_dict(derivation.table).controller.kd)
    delay = Scenario.from_dict(derivation.table).plant.mismatch.actuator_delay
    # crossover k Kd / m_eff times the lag (delay + 1) dt, rad
    phase = (
        derivation.gain_factor
        * kd
        * (delay + 1)
        * Scenario.from_dict(derivation.table).dt
        / m_eff.min(axis=0)
    )
    assert np.all(phase <= LAG_PHASE * 1.02), phase


def test_the_written_toml_loads_back_equal(tmp_path: Path) -> None:
    derivation = derive_scenario("arm2dof", duration=2.0)
    text = derived_toml(derivation)
    assert Scenario.from_toml(text) == Scenario.from_dict(derivation.table)
    assert "Mamedov & Mikhel" in text and "# URDF effort limit, N·m|N:   286.2, 90.59" in text


def test_fdi_scenario_new_writes_a_file_that_loads(tmp_path: Path, capsys) -> None:
    out = tmp_path / "arm.toml"
    assert (
        main(["scenario", "new", "--robot", "arm2dof", "--out", str(out), "--duration", "2"]) == 0
    )
    assert Scenario.load(out) == Scenario.for_robot("arm2dof", duration=2.0)
    assert str(out) in capsys.readouterr().out


def test_derived_sensing_scales_with_effort_and_turns_the_diagnosis_on() -> None:
    from fdi.sensors import TorqueKind
    from fdi.sim.prepare import diagnosis_enabled

    robot = Robot.load("ur5")
    s = Scenario.for_robot(robot, duration=1.0)
    assert (s.sensors.position_noise_std, s.sensors.velocity_noise_std) == (2e-5, 1e-3)
    assert s.sensors.torque.kind is TorqueKind.MOTOR_CURRENT
    # 0.3 % and 0.1 % of the effort limits (150 N·m shoulder and elbow, 28 N·m wrists)
    np.testing.assert_allclose(s.sensors.torque.noise_std, 0.003 * robot.effort_max, rtol=1e-3)
    np.testing.assert_allclose(s.sensors.torque.ripple, 0.001 * robot.effort_max, rtol=1e-3)
    assert s.sensors.torque.noise_std[0] == 0.45 and s.sensors.torque.noise_std[5] == 0.084
    assert diagnosis_enabled(s)


@pytest.mark.slow
def test_fdi_run_robot_runs_without_a_scenario_file(tmp_path: Path, capsys) -> None:
    # 2 s with the bias at 1.5 s: the derived adaptation's detectors watch after 1 s
    args = ["run", "--robot", "arm2dof", "--duration", "2", "--no-figures", "--no-compare"]
    fault = ["--fault", "actuator_bias:joint=2,t=1.5,size=3"]
    assert main([*args, *fault, "--out", str(tmp_path), "--json"]) == 0
    result = json.loads(capsys.readouterr().out)
    ((name, run),) = result["runs"].items()
    assert name == "arm2dof-derived-fuzzy_pid" and run["status"] == "ok"
    # the derived scenario is diagnosed: its detectors find the 3 N·m bias
    detections = [e for e in result["events"][name] if e["kind"] == "detection"]
    assert detections and 1.5 <= detections[0]["time"] <= 1.7
    assert main(["run", "arm2dof-nominal", "--robot", "arm2dof"]) == 2
    assert "not both or neither" in capsys.readouterr().err


def test_overrides_and_bad_input() -> None:
    scenario = Scenario.for_robot("arm2dof", duration=1.0, seed=3, name="mine")
    assert (scenario.name, scenario.seed, scenario.duration) == ("mine", 3, 1.0)
    with pytest.raises(ConfigError, match="unknown scenario field 'speed'; valid: .*duration"):
        Scenario.for_robot("arm2dof", speed=2.0)
    with pytest.raises(ConfigError, match="expected a robot name, a URDF path or a Robot"):
        Scenario.for_robot(3)  # type: ignore[arg-type]


def test_a_loaded_robot_keeps_its_tool_frame() -> None:
    robot = Robot.load("ur5", ee_frame="wrist_3_link")
    scenario = Scenario.for_robot(robot, duration=1.0)
    assert scenario.robot == "ur5" and scenario.robot_options.tool_frame == "wrist_3_link"
    assert Scenario.for_robot(Robot.load("arm2dof"), duration=1.0).robot_options.tool_frame is None
    with pytest.raises(ConfigError, match="carries a payload of 2.0 kg"):
        Scenario.for_robot(Robot.load("arm2dof", payload_kg=2.0))
    with pytest.raises(ConfigError, match="lock joints in its \\[robot\\] table"):
        Scenario.for_robot(Robot.load("arm2dof", locked={"elbow": 0.0}))


def test_a_scalar_friction_means_every_joint() -> None:
    text = Scenario.load("ur5-nominal").to_toml()
    text = re.sub(r"viscous = \[[^\]]*\]", "viscous = 3.0", text)
    scenario = Scenario.from_toml(text)
    np.testing.assert_array_equal(scenario.plant.mismatch.per_joint("viscous", 6), [3.0] * 6)
    assert Scenario.from_toml(scenario.to_toml()) == scenario


def test_a_campaign_with_a_robot_alone_plans(tmp_path: Path) -> None:
    path = tmp_path / "c.toml"
    path.write_text(
        'name = "ur5-derived"\nrobot = "ur5"\nduration = 2.0\n'
        '[faults]\ntypes = ["actuator_bias"]\nsizes = [0.03]\nonset = [1.0, 1.0]\n'
        "[nominal]\nruns = 2\n"
        "[plant.mismatch]\ncoulomb = 1.5\n"
    )
    plan = make_plan(load_campaign(path))
    assert plan.base.robot == "ur5" and plan.base.duration == 2.0
    np.testing.assert_array_equal(plan.base.plant.mismatch.per_joint("coulomb", 6), [1.5] * 6)
    # the rest of the derived arm is kept under the override
    assert plan.base.plant.mismatch.viscous == Scenario.for_robot("ur5").plant.mismatch.viscous
    assert len(plan.runs) == 6 + 2


def test_a_campaign_names_a_scenario_or_a_robot(tmp_path: Path) -> None:
    path = tmp_path / "c.toml"
    path.write_text('name = "none"\n[nominal]\nruns = 1\n')
    with pytest.raises(ConfigError, match="name a base scenario, or a robot"):
        load_campaign(path)


def test_derived_thresholds_are_calibrated_below_the_arm_target(tmp_path: Path) -> None:
    from fdi.campaign.plan import budget_text
    from fdi.derive import CALIBRATION_MARGIN

    derivation = derive_scenario("arm2dof", duration=2.0)
    diagnosis = Scenario.from_dict(derivation.table).diagnosis
    assert CALIBRATION_MARGIN == 10.0 and diagnosis.calibration_margin == 10.0
    # the target stays the user's 1/h; the thresholds are fitted for 1 / 10 of it
    assert diagnosis.false_alarms_per_hour == 1.0 and diagnosis.calibration_rate == 0.1
    text = derived_toml(derivation)
    assert "calibration_margin = 10.0\n" in text and "thresholds calibrated for 1/10 of" in text
    path = tmp_path / "c.toml"
    campaign = 'name = "d"\nrobot = "arm2dof"\nduration = 2.0\n[nominal]\nruns = 2\n'
    path.write_text(campaign)
    plan = make_plan(load_campaign(path))
    assert plan.base.diagnosis.calibration_rate == 0.1
    # the warning holds 2 x 2 s against the target of 1/h, not the 0.1/h calibrated for:
    # one alarm in 4 s reads as 900/h, none bounds the rate below -ln(0.025) x 900 = 3.32e3/h,
    # showing <= 1/h takes -ln(0.025) = 3.69 h = 6640 runs of 2 s
    assert budget_text(plan) == (
        "campaign d: its healthy runs (2 x 2 s = 4 s of fault-free time) cannot support the "
        "target of 1 false alarm(s)/h: one alarm there reads as 900/h and none bounds the rate "
        "only below 3.32e+03/h (95 %); showing <= 1/h needs 3.69 h ([nominal] runs >= 6640 of "
        "2 s), measuring it within a factor 2 about 12 h (21600 runs)"
    )
    # a campaign's [diagnosis] sets its own target; the derived margin stays
    path.write_text(campaign + "[diagnosis]\nfalse_alarms_per_hour = 0.5\n")
    diagnosis = make_plan(load_campaign(path)).base.diagnosis
    assert diagnosis.false_alarms_per_hour == 0.5 and diagnosis.calibration_rate == 0.05


def test_a_derived_campaign_with_enough_fault_free_hours_does_not_warn(tmp_path: Path) -> None:
    from fdi.campaign.plan import budget_text

    path = tmp_path / "c.toml"
    campaign = 'name = "d"\nrobot = "arm2dof"\nduration = 60.0\n[nominal]\nruns = {}\n'
    # 222 x 60 s = 3.7 h >= 3.69 h: no alarm there would show <= 1/h
    path.write_text(campaign.format(222))
    assert budget_text(make_plan(load_campaign(path))) is None
    path.write_text(campaign.format(221))  # 3.68 h: one run short
    text = budget_text(make_plan(load_campaign(path)))
    assert text is not None
    assert "showing <= 1/h needs 3.69 h ([nominal] runs >= 222 of 60 s)" in text


def test_a_calibration_margin_below_one_is_refused() -> None:
    from fdi.monitor.spec import DiagnosisSpec

    with pytest.raises(ConfigError, match=r"calibration_margin.*finite factor >= 1.*got 0.5"):
        DiagnosisSpec(calibration_margin=0.5)


if __name__ == "__main__":
    sys.exit(pytest.main([__file__]))
