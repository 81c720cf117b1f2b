"""Isolation on simulated faults of arm2dof, and the closed forms of the signature fits."""

from __future__ import annotations

import math
from collections.abc import Iterator

import numpy as np
import pytest

from fdi.errors import ConfigError
from fdi.faults import FaultClass, FaultSchedule
from fdi.isolate import (
    Isolation,
    Isolator,
    IsolatorConfig,
    ResidualWindow,
    force_fit,
    inconsistency,
    observer_filter,
    payload_fit,
    signatures,
)
from fdi.isolate.signatures import use_compiled_filter
from fdi.observers import (
    KalmanObserver,
    MomentumObserver,
    MomentumObserverConfig,
    ObserverBank,
    SensorNoise,
)
from fdi.robot import Robot

DT = 0.001
N = 700
ONSET = 0.3
K_ON = round(ONSET / DT)
DELAY = 10  # steps from onset to the (simulated) detection
LEAD = 100  # healthy steps kept before the detection
SENSORS = SensorNoise(position_std=2e-5, velocity_std=1e-3, resolution=2 * math.pi / 131072)

CASES = {
    "actuator_bias_1": f"actuator_bias:joint=1,t={ONSET},size=15",
    "actuator_bias_2": f"actuator_bias:joint=2,t={ONSET},size=5",
    "loe_2": f"loss_of_effectiveness:joint=2,t={ONSET},size=0.5",
    "sensor_bias_2": f"sensor_bias:joint=2,t={ONSET},size=0.01",
    "external_step_1": f"external_step:joint=1,t={ONSET},size=10",
    "external_sine_2": f"external_sine:joint=2,t={ONSET},size=5,frequency=5",
    "collision": f"collision:t={ONSET},size=30,direction=[1,0,0.5]",
    "payload": f"payload:t={ONSET},size=5",
    "sensor_bias_v1": f"sensor_bias:joint=1,t={ONSET},size=0.02,channel=velocity",
    "external_impulse_1": f"external_impulse:joint=1,t={ONSET},size=20,duration=0.05",
    "friction_1": f"friction:joint=1,t={ONSET},viscous=30",
    "stuck_2": f"actuator_stuck:joint=2,t={ONSET}",
    "external_impulse_2": f"external_impulse:joint=2,t={ONSET},size=5,duration=0.05",
}


def _simulate(arm2dof: Robot, faults: list[list[str]]) -> dict[str, np.ndarray]:
    """Gravity-compensated PD tracking on the measurements, faults from a FaultSchedule.

    Returns the series ``(n, B, nv)`` (``nis`` ``(n, B)``) of the measured q, v, the
    commanded torque, the momentum residual and the Kalman NIS.
    """
    batch, nv = len(faults), arm2dof.nv
    sched = FaultSchedule(arm2dof, faults, dt=DT, n_steps=N)
    plants = sched.plant_changes().plants(arm2dof)
    bank = ObserverBank(
        {
            "momentum": MomentumObserver(arm2dof, DT, MomentumObserverConfig(gain=100.0)),
            "kalman": KalmanObserver(arm2dof, DT, SENSORS),
        }
    )
    bank.reset(batch)
    rng = np.random.default_rng(3)
    q0 = np.array([0.3, 0.5])
    q, v = np.tile(q0, (batch, 1)), np.zeros((batch, nv))
    inertia = np.diag(arm2dof.mass_matrix(q0))
    kp, kd = inertia * 400.0, inertia * 40.0
    out = {k: np.empty((N, batch, nv)) for k in ("q", "v", "tau", "residual")}
    nis = np.empty((N, batch))
    h = SENSORS.resolution
    for k in range(N):
        t = k * DT
        # reference: slow sinusoids, 0.1 rad at 0.5 Hz (under the velocity limit)
        w = 2 * math.pi * 0.5
        q_ref = q0 + 0.1 * np.array([math.sin(w * t), math.sin(w * t + 1.0)])
        v_ref = 0.1 * w * np.array([math.cos(w * t), math.cos(w * t + 1.0)])
        qm = np.rint((q + SENSORS.position_std * rng.standard_normal(q.shape)) / h) * h
        vm = v + SENSORS.velocity_std * rng.standard_normal(v.shape)
        qm, vm = sched.sensor(qm, vm, k)
        # tau_cmd = g(q_m) + Kp (q_ref - q_m) + Kd (v_ref - v_m)
        tau_cmd = arm2dof.gravity(qm) + kp * (q_ref - qm) + kd * (v_ref - vm)
        tau_cmd = np.clip(tau_cmd, -arm2dof.effort_max, arm2dof.effort_max)
        res = bank.update(qm, vm, tau_cmd)
        out["q"][k], out["v"][k], out["tau"][k] = qm, vm, tau_cmd
        out["residual"][k] = res["momentum"]
        nis[k] = bank.observers["kalman"].nis  # type: ignore[attr-defined]
        tau = sched.actuator(tau_cmd, k)
        tau = np.clip(tau, -arm2dof.effort_max, arm2dof.effort_max) + sched.external(q, k)
        tau += sched.friction(v, k)
        mass = sched.payload_kg(k)
        a = np.stack(
            [
                plants.get(float(mass[b]), arm2dof).forward_dynamics(q[b], v[b], tau[b])
                for b in range(batch)
            ]
        )
        # semi-implicit Euler
        v = v + DT * a
        q = q + DT * v
    out["nis"] = nis
    return out


@pytest.fixture(scope="module")
def isolations(arm2dof: Robot) -> dict[str, Isolation]:
    names = list(CASES)
    series = _simulate(arm2dof, [[CASES[n]] for n in names])
    iso = Isolator(arm2dof, DT, SENSORS)
    k_det = K_ON + DELAY
    lo = k_det - LEAD
    out = {}
    for b, name in enumerate(names):
        window = ResidualWindow(
            residual=series["residual"][lo:, b],
            q=series["q"][lo:, b],
            v=series["v"][lo:, b],
            tau=series["tau"][lo:, b],
            split=LEAD,
            nis=series["nis"][lo:, b],
        )
        out[name] = iso.isolate(window)
    return out


@pytest.mark.parametrize(
    ("name", "joint", "cls"),
    [
        ("actuator_bias_1", 1, FaultClass.ACTUATOR),
        ("actuator_bias_2", 2, FaultClass.ACTUATOR),
        ("loe_2", 2, FaultClass.ACTUATOR),
        ("sensor_bias_2", 2, FaultClass.SENSOR),
        ("external_sine_2", 2, FaultClass.EXTERNAL),
        ("collision", 2, FaultClass.EXTERNAL),
        ("payload", 0, FaultClass.MODEL_CHANGE),
        ("sensor_bias_v1", 1, FaultClass.SENSOR),
        ("external_impulse_1", 1, FaultClass.EXTERNAL),
        ("friction_1", 1, FaultClass.MODEL_CHANGE),
        ("stuck_2", 2, FaultClass.ACTUATOR),
        ("external_impulse_2", 2, FaultClass.EXTERNAL),
    ],
)
def test_isolated_joint_and_class(
    isolations: dict[str, Isolation], name: str, joint: int, cls: FaultClass
) -> None:
    result = isolations[name]
    assert (result.joint, result.fault_class) == (joint, cls), result
    assert sum(result.scores.values()) == pytest.approx(1.0, abs=1e-12)
    assert 0.0 <= result.confidence <= 1.0


def test_external_step_ties_with_actuator_bias(isolations: dict[str, Isolation]) -> None:
    # A constant torque on one joint: actuator bias and external step look the same.
    result = isolations["external_step_1"]
    assert result.joint == 1
    assert result.fault_class is FaultClass.ACTUATOR  # the configured tie-break
    s = result.scores
    assert s[FaultClass.ACTUATOR] == pytest.approx(s[FaultClass.EXTERNAL], abs=0.05)
    assert s[FaultClass.ACTUATOR] + s[FaultClass.EXTERNAL] > 0.9


def test_clear_cases_are_more_confident_than_the_tie(isolations: dict[str, Isolation]) -> None:
    tie = max(isolations[n].confidence for n in ("actuator_bias_1", "external_step_1"))
    assert tie < 0.6
    for name in ("sensor_bias_2", "collision", "payload", "external_sine_2"):
        assert isolations[name].confidence > tie + 0.25, (name, isolations[name])
    # a loss of effectiveness is told from a bias by the command it follows
    assert isolations["loe_2"].confidence > tie + 0.15
    assert isolations["loe_2"].features["command_slope"] == pytest.approx(-0.5, abs=0.02)


def test_fits_on_the_simulated_residuals(isolations: dict[str, Isolation]) -> None:
    assert isolations["payload"].features["payload_kg"] == pytest.approx(5.0, rel=0.05)
    assert isolations["payload"].features["payload_fit_residual"] < 0.05
    # collision 30 N along (1, 0, 0.5) at the tool
    f = isolations["collision"].features
    fitted = np.array([f["force_x"], f["force_y"], f["force_z"]])
    np.testing.assert_allclose(fitted, 30.0 * np.array([1.0, 0.0, 0.5]) / math.sqrt(1.25), atol=0.5)
    assert f["force_fit_residual"] < 0.1
    assert isolations["collision"].features["payload_fit_residual"] > 0.5
    # viscous friction 30 N m s/rad: r_j = -30 v_j
    assert isolations["friction_1"].features["velocity_slope"] == pytest.approx(-30.0, rel=0.02)


def test_command_fit_must_reach_the_noise(isolations: dict[str, Isolation]) -> None:
    # stuck: r = tau_held - tau_cmd, a zero-lag map of the command (slope -1)
    stuck = isolations["stuck_2"].features
    assert stuck["command_slope"] == pytest.approx(-1.0, abs=0.05)
    assert stuck["command_unexplained"] < 1.0
    # the loop answers an impulse on the same joint with a lag: the command fit leaves
    # several noise sigmas per sample, so it is not taken for an actuator map
    impulse = isolations["external_impulse_2"].features
    assert impulse["command_unexplained"] > 3.0
    assert isolations["external_impulse_2"].scores[FaultClass.ACTUATOR] < 0.2


def test_constant_torque_class_switches_the_tie(arm2dof: Robot) -> None:
    series = _simulate(arm2dof, [[CASES["external_step_1"]]])
    lo = K_ON + DELAY - LEAD
    window = ResidualWindow(*(series[k][lo:, 0] for k in ("residual", "q", "v", "tau")), split=LEAD)
    cfg = IsolatorConfig(constant_torque_class=FaultClass.EXTERNAL)
    result = Isolator(arm2dof, DT, SENSORS, cfg).isolate(window)
    assert (result.joint, result.fault_class) == (1, FaultClass.EXTERNAL)


# -- closed forms ---------------------------------------------------------------------------


def test_force_fit_recovers_a_known_force(arm2dof: Robot) -> None:
    rng = np.random.default_rng(0)
    q = rng.uniform(-1.0, 1.0, (50, 2))
    jac_p = arm2dof.jacobian(q)[:, :3, :]
    force = np.array([12.0, 0.0, -7.5])  # planar arm2dof: no y component is observable
    r = np.einsum("kij,i->kj", jac_p, force)  # r = J^T F
    fitted, rho = force_fit(jac_p, r)
    np.testing.assert_allclose(fitted, force, atol=1e-10)
    assert rho < 1e-12


def test_force_fit_residual_of_a_non_force_pattern(arm2dof: Robot) -> None:
    # A torque that changes sign while J barely changes is no constant tool force.
    q = np.tile([0.3, 0.5], (40, 1))
    r = np.zeros((40, 2))
    r[:20, 1], r[20:, 1] = 3.0, -3.0
    _, rho = force_fit(arm2dof.jacobian(q)[:, :3, :], r)
    assert rho == pytest.approx(1.0, abs=1e-9)


def test_payload_fit_recovers_a_known_mass(arm2dof: Robot) -> None:
    rng = np.random.default_rng(1)
    q = rng.uniform(-1.0, 1.0, (30, 2))
    plant = Robot.load("arm2dof", payload_kg=2.5)
    r = arm2dof.gravity(q) - plant.gravity(q)  # r = g_nominal - g_true for a static arm2dof
    dm, rho = payload_fit(arm2dof.jacobian(q)[:, :3, :], np.array([0.0, 0.0, -9.81]), r)
    assert dm == pytest.approx(2.5, rel=1e-9)
    assert rho < 1e-9


def test_inconsistency_is_zero_on_the_integrator_and_steps_with_a_bias() -> None:
    rng = np.random.default_rng(2)
    v = rng.normal(0.0, 0.3, (100, 2))
    q = np.zeros((100, 2))
    for k in range(1, 100):
        q[k] = q[k - 1] + DT * v[k]  # semi-implicit Euler
    c, std = inconsistency(q, v, DT, np.array([1e-10, 1e-10]), np.array([1e-6, 1e-6]))
    np.testing.assert_allclose(c, 0.0, atol=1e-14)
    np.testing.assert_allclose(std[10], np.sqrt(2e-10 + 10 * DT**2 * 1e-6))
    q[50:, 1] += 0.01
    c, _ = inconsistency(q, v, DT, np.zeros(2), np.zeros(2))
    np.testing.assert_allclose(c[50:, 1], 0.01, atol=1e-14)


def test_dropout_is_a_sensor_fault(arm2dof: Robot) -> None:
    n = 50
    q = np.tile([0.3, 0.5], (n, 1))
    q[30:, 2 - 1] = np.nan
    z = np.zeros((n, 2))
    result = Isolator(arm2dof, DT, SENSORS).isolate(ResidualWindow(z, q, z, z, split=20))
    assert (result.joint, result.fault_class, result.confidence) == (2, FaultClass.SENSOR, 1.0)


def test_quiet_window_finds_nothing(arm2dof: Robot) -> None:
    n = 200
    rng = np.random.default_rng(4)
    q = np.tile([0.3, 0.5], (n, 1))
    r = rng.normal(0.0, 0.01, (n, 2))
    z = np.zeros((n, 2))
    result = Isolator(arm2dof, DT, SENSORS).isolate(ResidualWindow(r, q, z, z, split=100))
    assert (result.joint, result.fault_class) == (0, None)


def test_bad_inputs(arm2dof: Robot) -> None:
    with pytest.raises(ConfigError, match="z_sensor"):
        IsolatorConfig(z_sensor=0.0)
    with pytest.raises(ConfigError, match="must be actuator or external"):
        IsolatorConfig(constant_torque_class=FaultClass.SENSOR)
    z = np.zeros((10, 2))
    with pytest.raises(ValueError, match=r"q must be \(n, nv\)"):
        ResidualWindow(z, np.zeros((10, 3)), z, z)
    with pytest.raises(ValueError, match="split must be in"):
        ResidualWindow(z, z, z, z, split=9)


@pytest.fixture(params=[False, True], ids=["numpy", "compiled"])
def filter_path(request: pytest.FixtureRequest) -> Iterator[bool]:
    """:func:`observer_filter` by numpy or by its compiled loop, restored after."""
    had = bool(signatures._KERNEL)
    use_compiled_filter(request.param)
    try:
        yield request.param
    finally:
        use_compiled_filter(had)


@pytest.mark.parametrize("kdt", [1e-3, 0.1, 1.0 / 3.0, 1.0])
@pytest.mark.parametrize("shape", [(0,), (1,), (700,), (400, 3), (300, 2, 4)])
def test_observer_filter_is_lfilter_to_the_bit(
    kdt: float, shape: tuple[int, ...], filter_path: bool
) -> None:
    # the oracle: scipy's transposed direct form of b = (0, K dt), a = (1, K dt - 1)
    from scipy.signal import lfilter

    assert bool(signatures._KERNEL) is filter_path
    rng = np.random.default_rng(len(shape) + round(kdt * 1000))
    x = rng.standard_normal(shape) * 10.0 ** rng.uniform(-3, 3, shape)
    want = lfilter([0.0, kdt], [1.0, kdt - 1.0], x, axis=0)
    got = observer_filter(x, kdt)
    assert got.dtype == np.float64 and got.shape == x.shape
    np.testing.assert_array_equal(got, want)
    # y_0 = 0, y_k = y_{k-1} + K dt (x_{k-1} - y_{k-1}): a step settles to it
    step = observer_filter(np.ones(50), kdt)
    assert step[0] == 0.0 and step[1] == pytest.approx(kdt)


def test_compiled_observer_filter_keeps_non_finite_samples_to_the_bit() -> None:
    # a lost sample (nan) or an overflow (inf) propagates as numpy's loop propagates it
    rng = np.random.default_rng(7)
    x = rng.standard_normal((200, 7))
    x[3, 2], x[5, 4], x[9, 0] = np.nan, np.inf, -np.inf
    had = bool(signatures._KERNEL)
    try:
        use_compiled_filter(False)
        with np.errstate(invalid="ignore"):
            want = observer_filter(x, 0.05)
        use_compiled_filter(True)
        got = observer_filter(x[:, None, :], 0.05)[:, 0, :]
    finally:
        use_compiled_filter(had)
    assert np.isnan(want[3:, 2]).all() and np.isfinite(want[:3, 2]).all()
    np.testing.assert_array_equal(got.view(np.int64), want.view(np.int64))
