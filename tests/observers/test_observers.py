"""Residual generators: momentum observer and inverse-dynamics residual on the real arms."""

from __future__ import annotations

import math
from collections.abc import Callable

import numpy as np
import pytest

from fdi._config import from_dict
from fdi.errors import ConfigError
from fdi.observers import (
    InverseDynamicsConfig,
    InverseDynamicsResidual,
    KalmanObserver,
    MomentumForm,
    MomentumObserver,
    MomentumObserverConfig,
    ObserverBank,
    SensorNoise,
    run_offline,
)
from fdi.robot import Robot
from fdi.scenario import Scenario

DT = 0.001
SENSORS = SensorNoise(position_std=2e-5, velocity_std=1e-3, resolution=2 * math.pi / 131072)


def simulate(
    robot: Robot,
    n: int,
    *,
    batch: int = 1,
    ext: np.ndarray | Callable[[float], np.ndarray] | None = None,
    substeps: int = 1,
    noise: SensorNoise | None = None,
    seed: int = 0,
    feedback: bool = False,
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Measured q, v and commanded tau, (n, batch, nv), of the arm under an external torque.

    The command is gravity compensation plus a small sinusoid (plus a PD hold on the
    measurements with ``feedback``); the plant (ABA, semi-implicit Euler with
    ``substeps`` per control step) also receives ``ext``, which the observers never see.
    """
    nv = robot.nv
    rng = np.random.default_rng(seed)
    q0 = np.clip(rng.uniform(-0.8, 0.8, (batch, nv)), robot.q_min + 0.2, robot.q_max - 0.2)
    q, v = q0.copy(), np.zeros((batch, nv))
    phase = rng.uniform(0, 2 * np.pi, (batch, nv))
    amp = 0.01 * robot.effort_max
    inertia = np.diag(robot.mass_matrix(q0[0]))  # PD gains scaled per joint: 20 rad/s, damping 1
    out = np.empty((3, n, batch, nv))
    h = dt_sub = DT / substeps
    for k in range(n):
        t = k * DT
        qm, vm = q.copy(), v.copy()
        if noise is not None:
            qm += rng.standard_normal(q.shape) * noise.position_std
            res = float(np.max(noise.resolution))
            if res > 0:
                qm = np.rint(qm / res) * res
            vm += rng.standard_normal(v.shape) * noise.velocity_std
        # tau_cmd = g(q_meas) + small sinusoid (+ PD hold)
        tau = robot.gravity(qm) + amp * np.sin(2 * np.pi * 0.5 * t + phase)
        if feedback:
            tau += inertia * (400.0 * (q0 - qm) - 40.0 * vm)
        out[:, k] = qm, vm, tau
        d = 0.0 if ext is None else (ext(t) if callable(ext) else ext)
        for _ in range(substeps):
            a = robot.forward_dynamics(q, v, tau + d)
            v = v + a * h
            q = q + v * dt_sub
    return out[0], out[1], out[2]


# -- momentum observer ----------------------------------------------------------------------------


@pytest.mark.parametrize("form", list(MomentumForm))
def test_momentum_converges_to_external_torque_within_1pc_after_5_over_k(
    arm2dof: Robot, form: MomentumForm
) -> None:
    gain = (100.0, 60.0)
    tau_ext = np.array([5.0, -2.0])
    q, v, tau = simulate(arm2dof, 400, batch=2, ext=tau_ext, substeps=10, seed=1, feedback=True)
    obs = MomentumObserver(arm2dof, DT, MomentumObserverConfig(gain=gain, form=form))
    r = run_offline(obs, q, v, tau)["residual"]
    for j, kj in enumerate(gain):
        settled = int(round(5.0 / kj / DT))
        err = np.abs(r[settled:, :, j] - tau_ext[j]) / abs(tau_ext[j])
        assert err.max() < 0.01, (form, j, err.max())
        # and not yet converged at 2/K: the time constant is 1/K, not faster
        early = np.abs(r[int(round(2.0 / kj / DT)), :, j] - tau_ext[j]) / abs(tau_ext[j])
        assert early.min() > 0.1


def test_momentum_step_form_is_the_closed_form_on_the_loop_plant(arm2dof: Robot) -> None:
    # One semi-implicit Euler step per control step (the loop's plant): exact discrete response
    # r_k = (1 - (1 - K dt)^k) tau_ext.
    tau_ext = np.array([7.0, 1.5])
    q, v, tau = simulate(arm2dof, 120, batch=3, ext=tau_ext, seed=2)
    obs = MomentumObserver(arm2dof, DT, MomentumObserverConfig(gain=80.0))
    r = run_offline(obs, q, v, tau)["residual"]
    k = np.arange(120)[:, None, None]
    expected = (1.0 - (1.0 - 80.0 * DT) ** k) * tau_ext
    np.testing.assert_allclose(r, np.broadcast_to(expected, r.shape), rtol=0, atol=1e-9 * 7.0)


def test_momentum_forms_agree(arm2dof: Robot) -> None:
    # The Coriolis form's left-rectangle integral differs from the exact step form by O(dt).
    tau_ext = lambda t: np.array([4.0, -1.0]) * (t > 0.05)  # noqa: E731
    q, v, tau = simulate(arm2dof, 300, batch=2, ext=tau_ext, substeps=10, seed=3, feedback=True)
    rs = [
        run_offline(
            MomentumObserver(arm2dof, DT, MomentumObserverConfig(gain=50.0, form=f)), q, v, tau
        )["residual"]
        for f in MomentumForm
    ]
    assert np.abs(rs[0] - rs[1]).max() < 0.005 * 4.0
    assert np.abs(rs[0]).max() > 3.0  # both saw the step


def test_momentum_literal_integral_equals_step_recursion(arm2dof: Robot) -> None:
    # r_k = K (p_k - p_hat_k), p_hat_k = p_hat_{k-1} + du_k + dt r_{k-1}, with
    # du_k = (M_k - M_{k-1}) v_k + dt (tau_{k-1} - C v - g) from the Robot API.
    gain = 70.0
    q, v, tau = simulate(arm2dof, 150, ext=np.array([3.0, 1.0]), substeps=4, seed=4)
    q, v, tau = q[:, 0], v[:, 0], tau[:, 0]
    mass = arm2dof.mass_matrix(q)
    nle = arm2dof.inverse_dynamics(q, v, np.zeros_like(v))
    p = np.einsum("kij,kj->ki", mass, v)
    p_hat, r = p[0].copy(), np.zeros(2)
    literal = [r.copy()]
    for k in range(1, len(q)):
        du = (mass[k] - mass[k - 1]) @ v[k] + DT * (tau[k - 1] - nle[k - 1])
        p_hat = p_hat + du + DT * r
        r = gain * (p[k] - p_hat)
        literal.append(r.copy())
    obs = MomentumObserver(arm2dof, DT, MomentumObserverConfig(gain=gain))
    np.testing.assert_allclose(
        run_offline(obs, q, v, tau)["residual"], np.array(literal), rtol=0, atol=1e-9
    )


def test_momentum_converges_on_ur5(ur5: Robot) -> None:
    tau_ext = np.array([10.0, -8.0, 4.0, 1.0, -1.0, 0.5])
    q, v, tau = simulate(ur5, 120, ext=tau_ext, substeps=5, seed=5, feedback=True)
    for form in MomentumForm:
        obs = MomentumObserver(ur5, DT, MomentumObserverConfig(gain=100.0, form=form))
        r = run_offline(obs, q, v, tau)["residual"][:, 0]
        assert np.all(np.abs(r[50:] - tau_ext) < 0.01 * np.abs(tau_ext)), form


def test_momentum_noise_matches_closed_form(arm2dof: Robot) -> None:
    # At rest, white velocity noise s_v gives r_i noise std K sqrt(2 / (2 - K dt)) |M_i| s_v.
    gain, s_v = 100.0, 1e-3
    noise = SensorNoise(velocity_std=s_v)
    q, v, tau = simulate(arm2dof, 20000, noise=noise, seed=6, feedback=True)
    r = run_offline(MomentumObserver(arm2dof, DT, MomentumObserverConfig(gain=gain)), q, v, tau)
    mass = arm2dof.mass_matrix(q[0, 0])
    kdt = gain * DT
    expected = gain * math.sqrt(2.0 / (2.0 - kdt)) * np.linalg.norm(mass, axis=1) * s_v
    measured = r["residual"][500:, 0].std(axis=0)
    np.testing.assert_allclose(measured, expected, rtol=0.06)


# -- inverse-dynamics residual --------------------------------------------------------------------


def _cascade_step(alpha: float, order: int, k: np.ndarray) -> np.ndarray:
    """Step response at sample k of N sections, input from sample 0: closed forms N = 1, 2."""
    beta = 1.0 - alpha
    if order == 1:
        return 1.0 - beta ** (k + 1)
    return 1.0 - (k + 2) * beta ** (k + 1) + (k + 1) * beta ** (k + 2)


@pytest.mark.parametrize("order", [1, 2])
def test_inverse_dynamics_residual_is_the_filter_step_response(arm2dof: Robot, order: int) -> None:
    tau_ext = np.array([-6.0, 2.5])
    config = InverseDynamicsConfig(time_constant=0.004, order=order)
    q, v, tau = simulate(arm2dof, 100, batch=2, ext=tau_ext, seed=7)
    obs = InverseDynamicsResidual(arm2dof, DT, config)
    r = run_offline(obs, q, v, tau)["residual"]
    # raw_k = tau_ext from step 1 on: r_k = S_{k-1} tau_ext
    k = np.arange(1, 100)[:, None, None]
    expected = _cascade_step(obs.alpha, order, k - 1) * tau_ext
    np.testing.assert_allclose(r[1:], np.broadcast_to(expected, r[1:].shape), rtol=0, atol=6e-9)
    assert np.all(r[0] == 0.0)


def test_inverse_dynamics_converges_within_1pc_on_a_continuous_plant(arm2dof: Robot) -> None:
    # Plant at 10 substeps per control step: within 1 % once the filter's own response is
    # within 0.5 % (the other 0.5 % bounds the one-step acceleration's model error).
    tau_ext = np.array([5.0, -2.0])
    config = InverseDynamicsConfig(time_constant=0.005, order=2)
    q, v, tau = simulate(arm2dof, 300, batch=2, ext=tau_ext, substeps=10, seed=8, feedback=True)
    obs = InverseDynamicsResidual(arm2dof, DT, config)
    r = run_offline(obs, q, v, tau)["residual"]
    k = np.arange(300)
    settled = int(np.argmax(_cascade_step(obs.alpha, 2, k - 1) >= 0.995))
    assert 35 <= settled <= 40  # about 7.4 T
    err = np.abs(r[settled:] - tau_ext) / np.abs(tau_ext)
    assert err.max() < 0.01


def test_inverse_dynamics_delay(arm2dof: Robot) -> None:
    obs = InverseDynamicsResidual(arm2dof, DT, InverseDynamicsConfig(time_constant=0.005, order=2))
    beta = math.exp(-DT / 0.005)
    assert obs.delay == pytest.approx(DT / 2 + 2 * DT * beta / (1 - beta), rel=1e-12)
    assert obs.delay == pytest.approx(0.010, abs=0.001)


def test_first_order_inverse_dynamics_equals_the_step_momentum_observer(arm2dof: Robot) -> None:
    gain = 120.0
    time_constant = -DT / math.log(1.0 - gain * DT)  # alpha = K dt
    q, v, tau = simulate(arm2dof, 300, batch=2, noise=SENSORS, seed=9, ext=np.array([2.0, 0.5]))
    mo = MomentumObserver(arm2dof, DT, MomentumObserverConfig(gain=gain))
    idr = InverseDynamicsResidual(arm2dof, DT, InverseDynamicsConfig(time_constant, order=1))
    np.testing.assert_allclose(
        run_offline(idr, q, v, tau)["residual"],
        run_offline(mo, q, v, tau)["residual"],
        rtol=0,
        atol=1e-9,
    )


# -- batch, bank, robustness ----------------------------------------------------------------------


def _observers(
    robot: Robot,
) -> dict[str, MomentumObserver | InverseDynamicsResidual | KalmanObserver]:
    return {
        "id": InverseDynamicsResidual(robot, DT),
        "mo": MomentumObserver(robot, DT),
        "mo_coriolis": MomentumObserver(
            robot, DT, MomentumObserverConfig(form=MomentumForm.CORIOLIS)
        ),
        "kf": KalmanObserver(robot, DT, SENSORS),
    }


def test_batch_equals_per_row(arm2dof: Robot) -> None:
    q, v, tau = simulate(arm2dof, 120, batch=3, noise=SENSORS, seed=10, ext=np.array([1.0, -1.0]))
    for name, obs in _observers(arm2dof).items():
        batch = run_offline(obs, q, v, tau)["residual"]
        assert batch.shape == (120, 3, 2)
        for b in range(3):
            row = run_offline(obs, q[:, b], v[:, b], tau[:, b])["residual"]
            np.testing.assert_allclose(batch[:, b], row, rtol=1e-12, atol=1e-12, err_msg=name)


def test_bank_equals_separate_observers(arm2dof: Robot) -> None:
    q, v, tau = simulate(arm2dof, 100, batch=2, noise=SENSORS, seed=11, ext=np.array([3.0, 0.0]))
    separate = {n: run_offline(o, q, v, tau)["residual"] for n, o in _observers(arm2dof).items()}
    observers = _observers(arm2dof)
    bank = ObserverBank(observers)
    assert bank.terms.mass_every == 10  # the Kalman observer's refresh of M(q)
    bank.reset(2)
    for k in range(100):
        out = bank.update(q[k], v[k], tau[k])
        for name, r in out.items():
            np.testing.assert_allclose(r, separate[name][k], rtol=1e-12, atol=1e-12)


def test_bank_rejects_mixed_robots(arm2dof: Robot, ur5: Robot) -> None:
    with pytest.raises(ValueError, match="every observer of a bank must share"):
        ObserverBank({"a": MomentumObserver(arm2dof, DT), "b": MomentumObserver(ur5, DT)})
    with pytest.raises(ValueError, match="dt = 0.002 s"):
        ObserverBank({"a": MomentumObserver(arm2dof, DT), "b": MomentumObserver(arm2dof, 0.002)})


def test_dropout_rows_hold_the_last_sample_and_spare_the_others(arm2dof: Robot) -> None:
    q, v, tau = simulate(arm2dof, 200, batch=2, noise=SENSORS, seed=12)
    qd, vd = q.copy(), v.copy()
    qd[80:90, 1] = np.nan  # row 1 loses its position samples for 10 steps
    vd[80:85, 1, 0] = np.nan
    for name, obs in _observers(arm2dof).items():
        clean = run_offline(obs, q, v, tau)["residual"]
        out = run_offline(obs, qd, vd, tau)["residual"]
        assert np.all(np.isfinite(out)), name
        np.testing.assert_array_equal(out[:, 0], clean[:, 0])  # row 0 untouched
        np.testing.assert_array_equal(out[:80, 1], clean[:80, 1])
    held = _observers(arm2dof)["mo"]
    held.reset(1)
    held.update(q[0, :1], v[0, :1], tau[0, :1])
    held.update(np.full((1, 2), np.nan), v[1, :1], tau[1, :1])
    terms = held._terms
    assert terms is not None
    np.testing.assert_array_equal(terms.q, q[0, :1])
    assert not terms.measured[0]


def test_update_rejects_wrong_shapes(arm2dof: Robot) -> None:
    obs = MomentumObserver(arm2dof, DT)
    with pytest.raises(RuntimeError, match="call reset"):
        obs.update(np.zeros((1, 2)), np.zeros((1, 2)), np.zeros((1, 2)))
    obs.reset(3)
    with pytest.raises(ValueError, match=r"q_meas must have shape \(3, 2\) \(batch, nv\)"):
        obs.update(np.zeros((2, 2)), np.zeros((3, 2)), np.zeros((3, 2)))
    with pytest.raises(ValueError, match="batch must be an integer >= 1"):
        obs.reset(0)


# -- configuration ---------------------------------------------------------------------------------


def test_config_errors(arm2dof: Robot) -> None:
    with pytest.raises(ConfigError, match="gain: must be a finite gain > 0 1/s, got 0.0"):
        MomentumObserverConfig(gain=0.0)
    with pytest.raises(ConfigError, match=r"gain\[1\]: must be a finite gain > 0"):
        MomentumObserverConfig(gain=(10.0, -1.0))
    with pytest.raises(ConfigError, match=r"gain: expected one value or 2 values"):
        MomentumObserver(arm2dof, DT, MomentumObserverConfig(gain=(10.0, 20.0, 30.0)))
    with pytest.raises(
        ConfigError,
        match=r"joint .elbow. has K = 2000.0 1/s at dt = 0.001 s \(valid: 0 < K <= 1000 1/s\)",
    ):
        MomentumObserver(arm2dof, DT, MomentumObserverConfig(gain=(100.0, 2000.0)))
    with pytest.raises(ConfigError, match="time_constant: must be a finite time > 0 s"):
        InverseDynamicsConfig(time_constant=-1.0)
    with pytest.raises(ConfigError, match="order: must be an integer from 1 to 4, got 5"):
        InverseDynamicsConfig(order=5)
    with pytest.raises(ConfigError, match="velocity_std: must be a finite number >= 0"):
        SensorNoise(velocity_std=-1e-3)
    with pytest.raises(ValueError, match="dt must be a finite period > 0 s"):
        MomentumObserver(arm2dof, 0.0)


def test_config_from_toml_tables_names_the_key_path() -> None:
    cfg = from_dict(MomentumObserverConfig, {"gain": [80, 40], "form": "coriolis"})
    assert cfg == MomentumObserverConfig(gain=(80.0, 40.0), form=MomentumForm.CORIOLIS)
    with pytest.raises(ConfigError, match=r"observers\.momentum\.gain\[1\]: must be a finite gain"):
        from_dict(MomentumObserverConfig, {"gain": [80, -4]}, key="observers.momentum")
    with pytest.raises(ConfigError, match=r"observers\.momentum\.form: unknown value 'euler'"):
        from_dict(MomentumObserverConfig, {"form": "euler"}, key="observers.momentum")
    with pytest.raises(ConfigError, match=r"observers\.id\.order: must be an integer"):
        from_dict(InverseDynamicsConfig, {"order": 0}, key="observers.id")


# -- sensor model ---------------------------------------------------------------------------------


def test_sensor_noise_from_the_scenario() -> None:
    spec = Scenario.load("paper-feasible").sensors
    noise = SensorNoise.from_spec(spec)
    h = 2 * math.pi / 131072
    np.testing.assert_allclose(noise.position_variance(2), [2e-5**2 + h**2 / 12] * 2, rtol=1e-15)
    np.testing.assert_allclose(noise.velocity_variance(2), [1e-6, 1e-6], rtol=1e-15)


def test_quantisation_variance_is_h2_over_12() -> None:
    # The sensor model's assumption: rounding error uniform on [-h/2, h/2].
    h = 2 * math.pi / 4096
    rng = np.random.default_rng(13)
    q = rng.uniform(-1.0, 1.0, 200_000)
    err = np.rint(q / h) * h - q
    assert err.var() == pytest.approx(SensorNoise(resolution=h).position_variance(1)[0], rel=0.01)
