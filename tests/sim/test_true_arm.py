"""The true arm: seeded draws around the model, physically valid; the plant's friction and delay."""

from __future__ import annotations

import math

import numpy as np
import pinocchio as pin
import pytest

from fdi.errors import ConfigError
from fdi.mismatch import MismatchSpec
from fdi.robot import Robot
from fdi.scenario import Integrator
from fdi.sim.plant import BatchPlant
from fdi.sim.true_arm import Friction, draw_arm, true_arm

TOLERANCES = MismatchSpec(mass=0.05, com=0.005, inertia=0.10)


def _one_joint(inertia_zz: float = 0.5) -> Robot:
    """A single revolute joint about the vertical (no gravity torque): ``I a = tau``."""
    model = pin.Model()
    j = model.addJoint(0, pin.JointModelRZ(), pin.SE3.Identity(), "spin")
    model.appendBodyToJoint(
        j, pin.Inertia(2.0, np.zeros(3), np.diag([0.1, 0.1, inertia_zz])), pin.SE3.Identity()
    )
    model.addFrame(pin.Frame("tool0", j, 0, pin.SE3.Identity(), pin.FrameType.OP_FRAME))
    model.lowerPositionLimit = np.array([-10.0])
    model.upperPositionLimit = np.array([10.0])
    model.effortLimit = np.array([50.0])
    model.velocityLimit = np.array([5.0])
    return Robot(model, ee_frame="tool0", name="spin")


def test_same_seed_same_arm_other_seed_other_arm(arm2dof: Robot) -> None:
    a, b, c = (draw_arm(arm2dof, TOLERANCES, s) for s in (3, 3, 4))
    assert a == b
    assert a.to_dict() == b.to_dict()
    for x, y in zip(a.bodies, c.bodies, strict=True):
        assert x.mass != y.mass and x.com != y.com and x.inertia != y.inertia
    # and the robots built from equal draws integrate alike
    q, v, tau = np.array([0.3, -0.5]), np.array([0.1, 0.2]), np.array([20.0, 5.0])
    ra, rb = a.robot(arm2dof), b.robot(arm2dof)
    assert np.array_equal(ra.forward_dynamics(q, v, tau), rb.forward_dynamics(q, v, tau))
    assert not np.allclose(ra.forward_dynamics(q, v, tau), arm2dof.forward_dynamics(q, v, tau))


def test_each_tolerance_draws_its_own_numbers(arm2dof: Robot) -> None:
    # a body's normals are drawn in a fixed order whatever the σ: the mass draw of a
    # mass-only arm is the mass draw of the full one, and the other parameters stay nominal
    full = draw_arm(arm2dof, TOLERANCES, 5)
    mass_only = draw_arm(arm2dof, MismatchSpec(mass=0.05), 5)
    for f, m in zip(full.bodies, mass_only.bodies, strict=True):
        assert m.mass == f.mass != m.nominal_mass
        assert m.com == m.nominal_com
        np.testing.assert_allclose(m.inertia, m.nominal_inertia, rtol=1e-12, atol=1e-15)


@pytest.mark.parametrize("robot_name", ["arm2dof", "ur5"])
def test_draws_are_physically_valid_over_many_seeds(robot_name: str, request) -> None:  # noqa: ANN001
    nominal: Robot = request.getfixturevalue(robot_name)
    # σ far above the defaults, so the triangle projection is exercised on every body
    wide = MismatchSpec(mass=0.3, com=0.01, inertia=0.5)
    projected = 0
    for seed in range(300):
        draw = draw_arm(nominal, wide, seed)
        for b in draw.bodies:
            assert b.mass > 0
            inertia = np.array(b.inertia)
            assert np.array_equal(inertia, inertia.T)
            lam = np.linalg.eigvalsh(inertia)
            tol = 1e-12 * lam.sum()
            assert lam[0] >= -tol
            # λ_i + λ_j >= λ_k for every k
            assert (lam.sum() - 2 * lam >= -tol).all(), (seed, b.joint, lam)
            projected += bool(np.isclose(lam[0] + lam[1], lam[2], rtol=1e-9))
        if seed % 50 == 0:  # the model builds (its mass matrix is checked positive definite)
            draw.robot(nominal)
    assert projected > 0  # some draws needed the projection


def test_relative_sigma_of_the_draws(arm2dof: Robot) -> None:
    # log-normal: log(m'/m) ~ N(0, σ²); 400 draws x 2 bodies estimate σ within about 5 %
    log_ratio = [
        math.log(b.mass / b.nominal_mass)
        for s in range(400)
        for b in draw_arm(arm2dof, TOLERANCES, s).bodies
    ]
    assert np.std(log_ratio) == pytest.approx(0.05, rel=0.1)
    assert abs(np.mean(log_ratio)) < 0.01
    offsets = [
        np.subtract(b.com, b.nominal_com)
        for s in range(400)
        for b in draw_arm(arm2dof, TOLERANCES, s).bodies
    ]
    assert np.std(offsets) == pytest.approx(0.005, rel=0.1)


def test_tool_mass_and_a_payload_ride_on_the_drawn_arm(arm2dof: Robot) -> None:
    spec = MismatchSpec(mass=0.05, tool_mass=0.25)
    robot, draw = true_arm(arm2dof, spec, 2)
    assert robot.payload_kg == 0.25
    carrying = draw.robot(arm2dof, 1.5)
    assert carrying.payload_kg == pytest.approx(1.75)
    # the tool frame sits on the last body: its mass is the drawn one plus the point masses
    assert carrying.model.inertias[2].mass == pytest.approx(draw.bodies[1].mass + 1.75)
    assert robot.model.inertias[1].mass == pytest.approx(draw.bodies[0].mass)


def test_per_joint_friction_lengths(arm2dof: Robot) -> None:
    one = draw_arm(arm2dof, MismatchSpec(viscous=(2.0,), coulomb=(1.0, 0.5)), 0)
    assert one.viscous == (2.0, 2.0) and one.coulomb == (1.0, 0.5)
    with pytest.raises(ConfigError, match="the robot has 2 joints, got 3 values") as e:
        draw_arm(arm2dof, MismatchSpec(coulomb=(1.0, 2.0, 3.0)), 0)
    assert e.value.key == "plant.mismatch.coulomb"


@pytest.mark.parametrize("integrator", list(Integrator))
def test_friction_against_the_closed_form_on_one_joint(integrator: Integrator) -> None:
    robot, inertia, dt = _one_joint(0.5), 0.5, 1e-3
    fv, fc, vs = 0.8, 1.5, 0.2
    friction = Friction(np.full((2, 1), fv), np.full((2, 1), fc), np.full((2, 1), vs))
    plant = BatchPlant([robot, robot], dt=dt, integrator=integrator, friction=friction)
    q = np.zeros((2, 1))
    v = np.array([[0.3], [-0.05]])
    tau = np.array([[0.0], [2.0]])
    q_next, v_next = np.empty_like(q), np.empty_like(v)
    plant.step(q, v, tau, q_next, v_next)
    # I a = tau - F_v v - F_c tanh(v / v_s)
    acc = (tau - fv * v - fc * np.tanh(v / vs)) / inertia
    if integrator is Integrator.SEMI_IMPLICIT_EULER:
        np.testing.assert_allclose(v_next, v + acc * dt, rtol=1e-12)
        np.testing.assert_allclose(q_next, v_next * dt, rtol=1e-12)
    else:  # the classical RK4 of the scalar v' = f(v), by hand

        def f(x: np.ndarray) -> np.ndarray:
            return (tau - fv * x - fc * np.tanh(x / vs)) / inertia

        k1 = f(v)
        k2 = f(v + 0.5 * dt * k1)
        k3 = f(v + 0.5 * dt * k2)
        k4 = f(v + dt * k3)
        np.testing.assert_allclose(v_next, v + dt / 6 * (k1 + 2 * k2 + 2 * k3 + k4), rtol=1e-12)
    # friction opposes the motion: the moving row slows; the one pushed against its motion
    # feels torque + F_v |v| + F_c tanh(|v| / v_s)
    assert v_next[0, 0] < v[0, 0]
    assert acc[1, 0] * inertia == pytest.approx(2.0 + 0.8 * 0.05 + 1.5 * math.tanh(0.25))


def test_delay_shifts_the_applied_torque_by_whole_periods() -> None:
    robot, inertia, dt = _one_joint(0.5), 0.5, 1e-3
    delays = np.array([3, 0, 1])
    plant = BatchPlant([robot] * 3, dt=dt, delay=delays)
    rng = np.random.default_rng(1)
    commands = rng.uniform(-5, 5, (40, 3, 1))
    q, v = np.zeros((3, 1)), np.zeros((3, 1))
    applied = np.empty_like(commands)
    for k in range(40):
        q_next, v_next = np.empty_like(q), np.empty_like(v)
        plant.step(q, v, commands[k], q_next, v_next)
        applied[k] = (v_next - v) / dt * inertia  # I a = tau
        q, v = q_next, v_next
    for b, d in enumerate(delays):
        expected = np.concatenate([np.repeat(commands[:1, b], d, axis=0), commands[: 40 - d, b]])
        np.testing.assert_allclose(applied[:, b], expected, rtol=1e-9, atol=1e-12)


def test_a_uniform_delay_matches_the_shifted_commands_exactly() -> None:
    robot, dt = _one_joint(), 1e-3
    commands = np.random.default_rng(2).uniform(-5, 5, (30, 2, 1))
    delayed = BatchPlant([robot] * 2, dt=dt, delay=np.array([2, 2]))
    plain = BatchPlant([robot] * 2, dt=dt)
    shifted = np.concatenate([commands[:1], commands[:1], commands[:-2]])
    state = [np.zeros((2, 1)) for _ in range(4)]
    for k in range(30):
        a_q, a_v = np.empty((2, 1)), np.empty((2, 1))
        b_q, b_v = np.empty((2, 1)), np.empty((2, 1))
        delayed.step(state[0], state[1], commands[k], a_q, a_v)
        plain.step(state[2], state[3], shifted[k], b_q, b_v)
        state = [a_q, a_v, b_q, b_v]
    assert np.array_equal(state[0], state[2]) and np.array_equal(state[1], state[3])
