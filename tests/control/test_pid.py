"""Independent-joint PID and pole-placement tuning."""

from __future__ import annotations

import numpy as np
import pytest

from fdi.control import (
    PID,
    AntiWindup,
    DerivativeMode,
    PIDConfig,
    PIDGains,
    load_gain_preset,
    pole_placement_gains,
    tune_pid,
)
from fdi.control.gains import gain_preset_names
from fdi.control.tuning import bandwidth, joint_inertia
from fdi.errors import ConfigError
from fdi.robot import Robot

DT = 1e-3
GAINS = PIDGains.from_values(kp=[1000.0, 300.0], ki=[4000.0, 1500.0], kd=[50.0, 9.0])
NO_COMP = PIDConfig(gravity_compensation=False)


def _pid(robot: Robot, **opts: object) -> PID:
    return PID(
        robot=robot,
        gains=GAINS,
        dt=DT,
        config=PIDConfig(**{"gravity_compensation": False, **opts}),
    )


def test_single_step_closed_form(arm2dof: Robot) -> None:
    e = np.array([[0.01, -0.02], [0.003, 0.0]])
    ec = np.array([[0.1, 0.05], [-0.2, 0.3]])
    q_meas = np.array([[0.2, -0.1], [1.0, 0.5]])
    v_meas = np.array([[0.3, -0.4], [0.0, 0.1]])
    q_ref, v_ref, a_ref = q_meas + e, v_meas + ec, np.zeros((2, 2))
    kp, ki, kd = GAINS.kp, GAINS.ki, GAINS.kd
    # tau = Kp e + Ki e dt + Kd (v_ref - v_meas)
    c = _pid(arm2dof)
    c.reset(2)
    np.testing.assert_allclose(
        c.step(q_ref, v_ref, a_ref, q_meas, v_meas), kp * e + ki * e * DT + kd * ec, rtol=1e-12
    )
    # Second step: the integral has accumulated one more Ki e dt.
    np.testing.assert_allclose(
        c.step(q_ref, v_ref, a_ref, q_meas, v_meas), kp * e + 2 * ki * e * DT + kd * ec, rtol=1e-12
    )
    np.testing.assert_allclose(c.integral, 2 * ki * e * DT, rtol=1e-12)
    # Derivative on the measurement only: tau = Kp e + Ki e dt - Kd v_meas
    c = _pid(arm2dof, derivative=DerivativeMode.MEASUREMENT)
    c.reset(2)
    np.testing.assert_allclose(
        c.step(q_ref, v_ref, a_ref, q_meas, v_meas), kp * e + ki * e * DT - kd * v_meas, rtol=1e-12
    )
    np.testing.assert_array_equal(c.gains, np.broadcast_to(GAINS.as_array(), (2, 2, 3)))


@pytest.mark.parametrize("mode", list(DerivativeMode))
def test_no_derivative_kick_on_a_reference_step(arm2dof: Robot, mode: DerivativeMode) -> None:
    c = _pid(arm2dof, derivative=mode)
    z = np.zeros((1, 2))
    q, v = np.array([[0.1, -0.2]]), np.array([[0.05, 0.02]])
    before = c.step(q, z, z, q, v)
    step = np.array([[0.02, -0.01]])  # q_ref jumps, v_ref stays 0 (a reference disturbance)
    after = c.step(q + step, z, z, q, v)
    # The output moves by Kp dq + Ki dq dt only: nothing from the derivative term.
    np.testing.assert_allclose(after - before, GAINS.kp * step + GAINS.ki * step * DT, rtol=1e-12)


def test_saturation_at_effort_limits(arm2dof: Robot) -> None:
    c = _pid(arm2dof)
    c.reset(3)
    z = np.zeros((3, 2))
    e = np.array([[10.0, -10.0], [-5.0, 5.0], [1e-4, 0.0]])
    tau = c.step(e, z, z, z, z)
    lim = arm2dof.effort_max
    np.testing.assert_array_equal(tau[:2], np.sign(e[:2]) * lim)
    np.testing.assert_allclose(tau[2], GAINS.kp * e[2] + GAINS.ki * e[2] * DT)


def test_anti_windup_stops_integral_growth_when_saturated(arm2dof: Robot) -> None:
    z = np.zeros((1, 2))
    e_big = np.array([[1.0, -1.0]])  # Kp e alone exceeds the limits
    clamped, wound = _pid(arm2dof), _pid(arm2dof, anti_windup=AntiWindup.NONE)
    for _ in range(200):
        t1 = clamped.step(e_big, z, z, z, z)
        t2 = wound.step(e_big, z, z, z, z)
    np.testing.assert_array_equal(t1, t2)  # both saturated
    np.testing.assert_array_equal(clamped.integral, 0.0)
    np.testing.assert_allclose(wound.integral, 200 * GAINS.ki * e_big * DT)
    # When the error reverses the clamped loop leaves saturation at once.
    e_small = np.array([[-0.01, 0.01]])
    np.testing.assert_allclose(
        clamped.step(e_small, z, z, z, z), GAINS.kp * e_small + GAINS.ki * e_small * DT
    )
    np.testing.assert_array_equal(
        wound.step(e_small, z, z, z, z), np.sign(e_big) * arm2dof.effort_max
    )


def test_anti_windup_integrates_when_error_pulls_back(arm2dof: Robot) -> None:
    # Saturated by the compensation, but the error opposes it: the integral keeps integrating.
    c = _pid(arm2dof)
    z = np.zeros((1, 2))
    e = np.array([[-0.001, 0.001]])
    big = np.array([[5.0, -5.0]])  # reference velocity error that saturates through Kd
    c.step(e, big * 1000, z, z, z)
    np.testing.assert_allclose(c.integral, GAINS.ki * e * DT)


def test_gravity_compensation_and_feedforward(arm2dof: Robot) -> None:
    rng = np.random.default_rng(2)
    q = rng.uniform(-1, 1, (4, 2))
    v = rng.uniform(-0.5, 0.5, (4, 2))
    a = rng.uniform(-1, 1, (4, 2))
    c = PID(robot=arm2dof, gains=GAINS, dt=DT)  # gravity compensation by default
    c.reset(4)
    # Zero error: tau = g(q_meas)
    np.testing.assert_allclose(c.step(q, v, a, q, v), arm2dof.gravity(q), rtol=1e-12)
    c = PID(robot=arm2dof, gains=GAINS, dt=DT, config=PIDConfig(feedforward=True))
    c.reset(4)
    # Zero error with feedforward: tau = M(q) a + C(q, v) v + g(q) = RNEA(q, v, a)
    np.testing.assert_allclose(c.step(q, v, a, q, v), arm2dof.inverse_dynamics(q, v, a), rtol=1e-10)


def test_pid_rejects_bad_construction(arm2dof: Robot) -> None:
    with pytest.raises(ValueError, match="gains have 3 joints, the robot has 2"):
        PID(robot=arm2dof, gains=PIDGains.from_values([1, 2, 3], [1, 2, 3], [1, 2, 3]), dt=DT)
    with pytest.raises(ValueError, match="dt must be > 0 s"):
        PID(robot=arm2dof, gains=GAINS, dt=0.0)
    with pytest.raises(ValueError, match="kp must be finite and >= 0"):
        PIDGains.from_values([-1.0, 1.0], [1.0, 1.0], [1.0, 1.0])
    with pytest.raises(ValueError, match="batch must be a positive integer"):
        _pid(arm2dof).reset(0)


def test_gains_are_copied_and_read_only(arm2dof: Robot) -> None:
    kp = np.array([1.0, 2.0])
    g = PIDGains(kp=kp, ki=np.ones(2), kd=np.ones(2))
    kp[0] = 99.0
    assert g.kp[0] == 1.0
    with pytest.raises(ValueError):
        g.kp[0] = 5.0
    c = _pid(arm2dof)
    with pytest.raises(ValueError):
        c.gains[0, 0, 0] = 1.0


# --- pole placement -----------------------------------------------------------------------


@pytest.mark.parametrize("m, w", [(1.7, 23.6), (0.054, 50.0), (14.5, 8.1)])
def test_pole_placement_gives_a_triple_pole(m: float, w: float) -> None:
    g = pole_placement_gains([m], [w])
    # Closed loop of m q'' = u with the PID: m s^3 + Kd s^2 + Kp s + Ki
    roots = np.roots([m, g.kd[0], g.kp[0], g.ki[0]])
    np.testing.assert_allclose(roots, -w, rtol=1e-4)  # a triple root is ill-conditioned
    assert np.allclose([g.kp[0], g.ki[0], g.kd[0]], [3 * m * w**2, m * w**3, 3 * m * w])


def test_pole_placement_in_the_sampled_loop() -> None:
    # A set-point step through the sampled loop (this PID law, semi-implicit Euler plant
    # m q'' = u at dt = 1 ms) follows the continuous design (Kp s + Ki) / (s + w)^3 m.
    from scipy import signal

    m, w, r = 1.7, 23.6, 0.01
    g = pole_placement_gains([m], [w])
    kp, ki, kd = g.kp[0], g.ki[0], g.kd[0]
    times = [0.05, 0.1, 0.2, 0.4]
    t = np.arange(0, 4001) * 1e-4
    _, y = signal.step(signal.lti([kp, ki], [m, kd, kp, ki]), T=t)
    y = np.interp(times, t, y)
    q, v, integral, got = 0.0, 0.0, 0.0, []
    for k in range(1, int(round(times[-1] / DT)) + 1):
        e = r - q
        integral += ki * e * DT
        u = kp * e + integral - kd * v
        v += DT * u / m
        q += DT * v
        if any(abs(k * DT - t) < 1e-9 for t in times):
            got.append(q)
    np.testing.assert_allclose(got, r * y, atol=0.02 * r)  # within 2 % at w dt = 0.024


def test_tuning_arm2dof(arm2dof: Robot) -> None:
    t = tune_pid(arm2dof, dt=DT)
    # Largest diagonal inertia: the shoulder with the arm stretched (q2 = 0), the elbow constant.
    m_straight = arm2dof.mass_matrix(np.zeros(2))
    np.testing.assert_allclose(t.inertia, np.diag(m_straight), rtol=1e-12)
    assert t.omega_sampling == pytest.approx(50.0)
    # Shoulder limited by effort: Kp e_exp = f tau_max; elbow by sampling: w = 50 rad/s.
    assert t.gains.kp[0] * 0.05 == pytest.approx(0.5 * arm2dof.effort_max[0])
    assert t.omega[1] == pytest.approx(50.0)
    np.testing.assert_allclose(t.omega, np.minimum(50.0, t.omega_effort))
    heavy = tune_pid(Robot.load("arm2dof", payload_kg=20.0), dt=DT)
    assert np.all(heavy.inertia > t.inertia)
    # With 20 kg at 0.8 m the shoulder inertia grows by 20 * 0.8^2 = 12.8 kg m^2.
    assert heavy.inertia[0] - t.inertia[0] == pytest.approx(12.8, rel=1e-9)
    assert np.all(heavy.gains.kp * 0.05 <= 0.5 * arm2dof.effort_max * (1 + 1e-12))


def test_joint_inertia_and_bandwidth_rules(arm2dof: Robot) -> None:
    qs = np.array([[0.0, 1.0], [0.5, 0.2]])
    m = joint_inertia(arm2dof, qs)
    ms = arm2dof.mass_matrix(qs)
    np.testing.assert_allclose(m, np.diagonal(ms, axis1=1, axis2=2).max(axis=0))
    w, w_s, w_e = bandwidth([2.0], [300.0], dt=1e-3, expected_error=0.1, effort_fraction=0.6)
    assert w_s == pytest.approx(50.0)
    assert w_e[0] == pytest.approx(np.sqrt(0.6 * 300 / (3 * 2.0 * 0.1)))
    assert w[0] == pytest.approx(min(50.0, w_e[0]))
    with pytest.raises(ValueError, match="0 < effort_fraction <= 1"):
        bandwidth([2.0], [300.0], dt=1e-3, effort_fraction=1.5)


# --- gain presets ---------------------------------------------------------------------------


def test_gain_presets(tmp_path, arm2dof: Robot) -> None:
    assert "arm2dof" in gain_preset_names()
    g = load_gain_preset("arm2dof", nv=2)
    assert g.nv == 2 and np.all(g.kp > 0)
    with pytest.raises(
        ConfigError, match=r"unknown gain preset 'nope'; shipped gain presets: .*arm2dof"
    ):
        load_gain_preset("nope")
    path = tmp_path / "p.toml"
    path.write_text("kp = [1.0]\nki = [1.0]\nkd = [1.0]\n")
    with pytest.raises(ConfigError, match=r"p\.toml: kp: needs 2 values \(one per joint\), got 1"):
        load_gain_preset(path, nv=2)
    path.write_text("kp = [1.0]\nki = [1.0]\nkd = [1.0]\nkq = 2\n")
    with pytest.raises(ConfigError, match=r"kq: unknown key 'kq'"):
        load_gain_preset(path)
