"""The derivative loop's lag margin (fdi.control.lag) and the identification's excitations
that keep it (fdi.sim.identification.lag_checked_controller)."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

from fdi import Scenario
from fdi.control.gains import PIDGains
from fdi.control.lag import STABILITY_SHARE, critical_step, lag_checked_gains, lag_phase
from fdi.monitor.spec import MODEL_NOMINAL
from fdi.sim.identification import (
    copy_seeds,
    excitation_for,
    excitation_plan,
    fault_free_runs,
    holdout_spec,
    lag_checked_controller,
    measured_controller,
)
from fdi.sim.prepare import RobotCache


def test_the_stability_limit_has_its_closed_forms() -> None:
    # z^2 - z + a: roots on the unit circle at a = 1; z^3 - z^2 + a: at a = (√5 - 1) / 2
    assert critical_step(0) == pytest.approx(1.0, abs=1e-9)
    assert critical_step(1) == pytest.approx((math.sqrt(5.0) - 1.0) / 2.0, abs=1e-9)
    # the step v[k+1] = v[k] - a v[k-3] grows just above it and decays just below
    a = critical_step(2)
    for factor, grows in ((1.02, True), (0.98, False)):
        v = [1.0, 1.0, 1.0, 1.0]
        for _ in range(4000):
            v.append(v[-1] - factor * a * v[-4])
        assert (abs(v[-1]) > 1.0) is grows
    with pytest.raises(ValueError, match="delay"):
        critical_step(-1)


def test_only_the_joints_beyond_the_margin_are_slowed_in_their_pole_pattern() -> None:
    gains = PIDGains.from_values([300.0, 30.0], [1000.0, 50.0], [30.0, 0.9])
    m_eff = np.array([1.0, 0.001])  # joint 2: a = 1.5 x 0.9 x 1e-3 / 1e-3 = 1.35
    slowed, scale = lag_checked_gains(gains, m_eff, factor=1.5, delay=1, dt=1e-3)
    assert scale[0] == 1.0 and slowed.kp[0] == 300.0 and slowed.kd[0] == 30.0
    s = STABILITY_SHARE * critical_step(1) / 1.35
    assert scale[1] == pytest.approx(s)
    assert (slowed.kp[1], slowed.ki[1], slowed.kd[1]) == pytest.approx(
        (30.0 * s**2, 50.0 * s**3, 0.9 * s)
    )
    # the slowed joint's derivative step sits at the share of the limit: phase (d + 1) a
    phase = lag_phase(slowed.kd, m_eff, 1.5, 1, 1e-3)
    assert phase[1] == pytest.approx(2 * STABILITY_SHARE * critical_step(1))


@pytest.mark.slow
def test_the_kinovas_held_out_excitation_chatters_with_the_task_gains_and_not_when_checked() -> (
    None
):
    scenario = Scenario.for_robot("kinova")
    ident = scenario.diagnosis.identification
    assert ident.lag_check  # a derived scenario checks its excitations
    robots = RobotCache()
    robot = robots(scenario.robot, options=scenario.robot_options)
    plan = excitation_plan(
        excitation_for(scenario, robot, holdout_spec(ident), ident),
        robot,
        scenario.dt,
        ident.duration,
    )
    checked, scale = lag_checked_controller(scenario, plan, robot)
    # joint 4 alone moves far less inertia there than on the task: only it is slowed
    assert [s < 1.0 for s in scale] == [False, False, False, True, False, False]
    copies = dataclasses.replace(scenario.diagnosis, enabled=False, model=MODEL_NOMINAL)
    seed = copy_seeds(scenario, scenario.diagnosis.identification_runs + 2)[-1:]
    effort = {}
    for label, controller in (("task", measured_controller(scenario)), ("checked", checked)):
        (run,) = fault_free_runs(
            scenario, copies, seed, robots, label, duration=ident.duration, plan=plan,
            controller=controller,
        )  # fmt: skip
        effort[label] = (run.status, run.metrics["effort"])
    status, e = effort["task"]
    assert status == "chattering"  # the guard rail says so (joint 4: 5.1 sign changes/s)
    status, e = effort["checked"]
    # the guard rails' levels (fdi.analysis.effort): <= 1 % of steps at the limit, <= 5 /s
    assert status == "ok"
    assert max(e["saturation_share"]) <= 0.01 and max(e["chatter_hz"]) <= 5.0


def test_lag_check_is_left_out_of_the_tables_while_off() -> None:
    # off: the table (and the fingerprints hashed from it) of settings made without the key
    from fdi._config import from_dict, to_dict
    from fdi.monitor.identification_spec import IdentificationSpec

    off, on = IdentificationSpec(), IdentificationSpec(lag_check=True)
    assert "lag_check" not in to_dict(off) and to_dict(on)["lag_check"] is True
    assert from_dict(IdentificationSpec, to_dict(on)) == on
    assert from_dict(IdentificationSpec, to_dict(off)) == off
    derived = Scenario.for_robot("arm2dof", duration=1.0)
    assert derived.diagnosis.identification.lag_check
    assert Scenario.from_dict(derived.to_dict()) == derived
