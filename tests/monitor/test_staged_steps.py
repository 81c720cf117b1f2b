"""The isolation and the re-base estimate spread over steps, and the Jacobians they read.

The isolator's stages and the re-base estimate's stages give what the whole call
gives, field for field; the Jacobian cache gives the robot's own Jacobians bit for
bit, kept or computed; the diagnosis step takes an isolation ``STAGES - 1`` steps
after its due step with the time of its window, and reads every Jacobian of its
windows from the cache on a monitored Panda run.
"""

from __future__ import annotations

import numpy as np
import pytest

import fdi
from fdi.faults import FaultClass, parse_fault
from fdi.isolate import Isolator, ResidualWindow
from fdi.isolate.isolator import STAGES, run_out
from fdi.monitor.fitted import fit_scenario
from fdi.monitor.jacobians import JacobianCache
from fdi.monitor.rebase import DECIDE_STAGES, Rebaser
from fdi.observers.sensor_model import SensorNoise
from fdi.robot import Robot

DT = 1e-3


@pytest.fixture(scope="module")
def panda_robot() -> Robot:
    return Robot.load("panda")


def _poses(robot: Robot, n: int, seed: int) -> np.ndarray:
    rng = np.random.default_rng(seed)
    return rng.uniform(robot.q_min, robot.q_max, size=(n, robot.nv))


def _window(robot: Robot, seed: int, *, torque_on: int | None = 1) -> ResidualWindow:
    """A window of 200 healthy and 60 faulty samples: noise, and 4 N·m on a joint."""
    rng = np.random.default_rng(seed)
    n, split, nv = 260, 200, robot.nv
    v = 0.2 + rng.normal(0.0, 1e-3, (n, nv))
    q = 0.3 + np.cumsum(v, axis=0) * DT  # q_k = q_{k-1} + dt v_k: consistent sensors
    tau = rng.normal(0.0, 0.5, (n, nv))
    r = rng.normal(0.0, 0.05, (n, nv))
    if torque_on is not None:
        # the momentum residual's first-order rise to a 4 N·m step, K dt = 0.1
        r[split:, torque_on] += 4.0 * (1.0 - 0.9 ** np.arange(1, n - split + 1))
    return ResidualWindow(residual=r, q=q, v=v, tau=tau, split=split, nis=rng.chisquare(nv, n))


def test_the_cache_gives_the_robots_jacobians_kept_or_computed(panda_robot: Robot) -> None:
    q = _poses(panda_robot, 6, seed=1)
    cache = JacobianCache(panda_robot, capacity=4)
    for row in q[:5]:
        cache.add(row)
    cache.add(np.full(panda_robot.nv, np.nan))  # a lost sample is not kept
    assert len(cache) == 4  # the first one evicted
    got = cache.jacobian(q)
    np.testing.assert_array_equal(got, panda_robot.jacobian(q))
    # rows 1..4 kept; row 0 (evicted) and row 5 (never added) computed
    assert (cache.hits, cache.misses) == (4, 2)
    np.testing.assert_array_equal(cache.jacobian(q[2]), panda_robot.jacobian(q[2]))


def test_the_cache_refuses_no_room(panda_robot: Robot) -> None:
    with pytest.raises(ValueError, match="capacity must be >= 1 sample, got 0"):
        JacobianCache(panda_robot, capacity=0)


@pytest.mark.parametrize("torque_on", [1, None])
def test_the_isolators_stages_give_its_isolation(panda_robot: Robot, torque_on: int | None) -> None:
    iso = Isolator(panda_robot, DT, SensorNoise(position_std=1e-4, velocity_std=1e-3))
    window = _window(panda_robot, seed=2, torque_on=torque_on)
    stages = iso.stages(window)
    parts = 0
    while True:
        parts += 1
        try:
            next(stages)
        except StopIteration as done:
            staged = done.value
            break
    assert parts == STAGES
    whole = iso.isolate(window)
    assert staged == whole
    if torque_on is not None:
        assert whole.joint == torque_on + 1
        assert whole.fault_class in (FaultClass.ACTUATOR, FaultClass.EXTERNAL)


def test_a_window_with_a_lost_sample_isolates_in_one_stage(panda_robot: Robot) -> None:
    iso = Isolator(panda_robot, DT, SensorNoise(position_std=1e-4, velocity_std=1e-3))
    w = _window(panda_robot, seed=3)
    q = w.q.copy()
    q[230, 4] = np.nan
    stages = iso.stages(ResidualWindow(w.residual, q, w.v, w.tau, split=w.split))
    with pytest.raises(StopIteration) as done:
        next(stages)
    found = done.value.value
    assert (found.fault_class, found.joint) == (FaultClass.SENSOR, 5)


@pytest.mark.parametrize("cls", [FaultClass.ACTUATOR, FaultClass.MODEL_CHANGE])
def test_the_re_base_estimates_stages_give_its_decision(panda_robot: Robot, cls) -> None:  # noqa: ANN001
    w = _window(panda_robot, seed=4)
    joint = 2 if cls is FaultClass.ACTUATOR else 0
    args = (0, cls, joint, w.q[200:], w.v[200:], w.residual[200:], w.residual[:200])
    rb = Rebaser(panda_robot, dt=DT, kdt=0.1, batch=1)
    stages = rb.decide_stages(*args)
    parts = 1
    for _ in stages:
        parts += 1
    assert parts <= DECIDE_STAGES
    staged = run_out(rb.decide_stages(*args))
    assert staged == rb.decide(*args)
    if cls is FaultClass.ACTUATOR:
        assert parts == DECIDE_STAGES
        assert staged is not None and staged[:2] == (FaultClass.ACTUATOR, 2)
        assert staged[2] == pytest.approx(4.0, abs=0.2)  # the mean of the window's second half


@pytest.mark.slow
def test_the_monitor_takes_an_isolation_its_stages_after_its_due_step() -> None:
    base = fdi.Scenario.load("panda-nominal")
    scenario = base.replace(
        duration=2.0, faults=(parse_fault("actuator_bias:joint=2,t=1.5,size=5"),)
    )
    loop = fdi.simulate(scenario)
    monitor = fdi.Monitor(fit_scenario(scenario))
    returned: dict[str, list[tuple[int, float]]] = {"isolation": [], "rebase": []}
    for k in range(len(loop.t)):
        for event in monitor.step(loop.t[k], loop.q_meas[k], loop.v_meas[k], loop.tau_cmd[k]):
            kind = event.to_event(monitor.joint_names).kind
            if kind in returned:
                returned[kind].append((k, event.time))
    assert len(returned["isolation"]) == 1 and len(returned["rebase"]) == 1
    k, t = returned["isolation"][0]
    assert k == round(t / scenario.dt) + STAGES - 1  # its time: the end of its window
    # the re-base's time is that of its last stage, at which it is returned
    k, t = returned["rebase"][0]
    assert k == round(t / scenario.dt)
    cache = monitor.diagnosis.jacobians
    assert cache.misses == 0 and cache.hits > 200  # every window's Jacobian kept beforehand
