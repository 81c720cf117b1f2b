"""The disturbance Kalman observer on the arm, against filterpy."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest
from filterpy.kalman import KalmanFilter
from scipy import stats

from fdi._config import from_dict
from fdi.errors import ConfigError
from fdi.observers import KalmanObserver, KalmanSpec, SensorNoise
from fdi.robot import Robot

DT = 0.001
SENSORS = SensorNoise(position_std=2e-5, velocity_std=1e-3, resolution=2 * math.pi / 131072)
RTOL = 1e-10


def simulate(
    robot: Robot,
    n: int,
    *,
    batch: int = 1,
    ext: np.ndarray | None = None,
    onset: int = 0,
    walk: float = 0.0,
    noise: SensorNoise = SENSORS,
    seed: int = 0,
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Noisy measured q, v, measured tau and the true disturbance, each (n, batch, nv).

    The arm holds a pose with a PD law on the measurements plus gravity compensation and
    a small sinusoid; the plant (ABA, semi-implicit Euler, one step per control step)
    also receives a constant ``ext`` from step ``onset`` on plus, with ``walk`` > 0, a
    random walk of that intensity ((N m)²/s) held over each step. The torque returned is
    the command plus, with ``noise.torque_std`` > 0, a white measurement noise of that σ
    (the plant receives the command).
    """
    nv = robot.nv
    rng = np.random.default_rng(seed)
    q0 = rng.uniform(-0.6, 0.6, (batch, nv))
    q, v = q0.copy(), np.zeros((batch, nv))
    phase = rng.uniform(0, 2 * np.pi, (batch, nv))
    inertia = np.diag(robot.mass_matrix(q0[0]))
    amp = 0.01 * robot.effort_max
    res = float(np.max(noise.resolution))
    s_tau = noise.torque_std
    d = np.zeros((batch, nv))
    out = np.empty((4, n, batch, nv))
    for k in range(n):
        qm = q + rng.standard_normal(q.shape) * noise.position_std
        if res > 0:
            qm = np.rint(qm / res) * res
        vm = v + rng.standard_normal(v.shape) * noise.velocity_std
        # tau_cmd = g(q_meas) + PD hold + small sinusoid
        tau = robot.gravity(qm) + inertia * (400.0 * (q0 - qm) - 40.0 * vm)
        tau += amp * np.sin(2 * np.pi * 0.5 * k * DT + phase)
        if walk > 0.0 and k > 0:
            d += rng.standard_normal(d.shape) * math.sqrt(walk * DT)
        if ext is not None and k == onset:
            d += ext
        tau_meas = tau
        if np.any(np.asarray(s_tau) > 0):
            tau_meas = tau + rng.standard_normal(tau.shape) * np.asarray(s_tau)
        out[:, k] = qm, vm, tau_meas, d
        v = v + robot.forward_dynamics(q, v, tau + d) * DT
        q = q + v * DT
    return out[0], out[1], out[2], out[3]


def _filterpy(F, B, H, Q, x0, P0) -> KalmanFilter:  # noqa: ANN001
    f = KalmanFilter(dim_x=F.shape[0], dim_z=H.shape[0], dim_u=0 if B is None else B.shape[1])
    f.F, f.H, f.Q = F.copy(), H.copy(), Q.copy()
    f.B = None if B is None else B.copy()
    f.x = x0.reshape(-1, 1).copy()
    f.P = P0.copy()
    return f


def _close(actual: np.ndarray, desired: np.ndarray, what: str) -> None:
    """Equal to RTOL relative to the largest entry of the same block (rows of one quantity)."""
    scale = np.max(np.abs(desired))
    np.testing.assert_allclose(actual, desired, rtol=RTOL, atol=RTOL * scale, err_msg=what)


# -- the disturbance observer ----------------------------------------------------------------------


def _momentum_model(robot: Robot, q: np.ndarray, v: np.ndarray, tau: np.ndarray) -> tuple:
    """z_k = M(q_k) v_k and u_{k-1} = ((M_k - M_{k-1}) v_k + dt (tau_{k-1} - C v - g)) / dt."""
    mass = robot.mass_matrix(q)
    nle = robot.inverse_dynamics(q, v, np.zeros_like(v))  # C(q, v) v + g(q)
    z = np.einsum("kij,kj->ki", mass, v)
    u = np.einsum("kij,kj->ki", mass[1:] - mass[:-1], v[1:]) / DT + tau[:-1] - nle[:-1]
    return z, u


@pytest.mark.parametrize("compiled", [False, True], ids=["numpy", "compiled"])
@pytest.mark.parametrize(
    ("name", "batch", "mass_every", "n"),
    [("arm2dof", 1, 1, 300), ("arm2dof", 3, 10, 300), ("ur5", 2, 10, 60)],
)
def test_kalman_observer_equals_filterpy_on_every_step(
    name: str, batch: int, mass_every: int, n: int, compiled: bool
) -> None:
    # filterpy's KalmanFilter with the observer's F, B, H, Q, x0 = [z0; 0], P0 and R, fed
    # with z and u computed here from the Robot API; rows with different data.
    # A prior of 5 N m: with a wide prior (the default is the effort limit, P_dd = 8e4 (N m)²
    # against R ~ 1e-6 (N m s)²) and S's condition number of 2e3 (arm2dof) to 8e4 (ur5),
    # rounding in either implementation moves NIS by up to 3e-10 in the first steps.
    arm = Robot.load(name)
    nv = arm.nv
    ext = np.linspace(4.0, -1.0, nv)
    q, v, tau, _ = simulate(arm, n, batch=batch, ext=ext, seed=batch)
    config = KalmanSpec(
        disturbance_intensity=tuple(np.linspace(0.5, 0.05, nv)),
        disturbance_prior_std=5.0,
        mass_every=mass_every,
    )
    obs = KalmanObserver(arm, DT, SENSORS, config)
    obs.use_compiled(compiled)
    obs.reset(batch)
    obs.update(q[0], v[0], tau[0])
    models = [_momentum_model(arm, q[:, b], v[:, b], tau[:, b]) for b in range(batch)]
    assert obs.Q.shape == obs.P.shape == (batch, 2 * nv, 2 * nv)
    np.testing.assert_array_equal(obs.P[:, :nv, :nv], obs.R)  # P0 = blockdiag(R0, s_d0^2)
    np.testing.assert_array_equal(obs.d_std, 5.0)
    refs = []
    for b, (z, _) in enumerate(models):
        x0 = np.r_[z[0], np.zeros(nv)]
        refs.append(_filterpy(obs.F, obs.B, obs.H, obs.Q[b], x0, obs.P[b]))
    for k in range(1, n):
        obs.update(q[k], v[k], tau[k])
        P = obs.P
        for b, (f, (z, u)) in enumerate(zip(refs, models, strict=True)):
            f.predict(u=u[k - 1].reshape(-1, 1))
            f.update(z[k].reshape(-1, 1), R=obs.R[b])
            _close(z[k] - obs.momentum_error[b], f.x[:nv, 0], f"p at step {k}")
            _close(obs.d_hat[b], f.x[nv:, 0], f"d at step {k}")
            for block in (slice(0, nv), slice(nv, 2 * nv)):
                for other in (slice(0, nv), slice(nv, 2 * nv)):
                    _close(P[b, block, other], f.P[block, other], f"P at step {k}")
            _close(obs.innovation[b], f.y[:, 0], f"y at step {k}")
            _close(obs.innovation_cov[b], f.S, f"S at step {k}")
            _close(obs.nis[b], (f.y.T @ f.SI @ f.y).item(), f"nis at step {k}")


def test_kalman_matrices_follow_the_sensor_and_disturbance_models(arm2dof: Robot) -> None:
    q_d = (0.5, 0.05)
    obs = KalmanObserver(arm2dof, DT, SENSORS, KalmanSpec(disturbance_intensity=q_d))
    q, v, tau, _ = simulate(arm2dof, 12, seed=3)
    obs.reset(1)
    obs.update(q[0], v[0], tau[0])
    eye = np.eye(2)
    np.testing.assert_array_equal(obs.F, np.block([[eye, DT * eye], [0 * eye, eye]]))
    np.testing.assert_array_equal(obs.B, np.vstack([DT * eye, 0 * eye]))
    np.testing.assert_array_equal(obs.H, np.hstack([eye, 0 * eye]))
    # Q_dd = diag(q_d) dt ; Q_q = dt^2 G diag(s_q^2 + h^2/12) G^T
    Q = obs.Q[0]
    np.testing.assert_allclose(Q[2:, 2:], np.diag(q_d) * DT, rtol=1e-15)
    np.testing.assert_array_equal(Q[:2, 2:], 0.0)
    grad = np.array(
        [
            (arm2dof.gravity(q[0, 0] + 1e-6 * e) - arm2dof.gravity(q[0, 0] - 1e-6 * e)) / 2e-6
            for e in eye
        ]
    ).T
    var_q = 2e-5**2 + (2 * math.pi / 131072) ** 2 / 12
    np.testing.assert_allclose(Q[:2, :2], DT**2 * var_q * grad @ grad.T, rtol=1e-6)
    # R = M diag(s_v^2) M at q_0, refreshed at step 10 (mass_every = 10)
    for k in range(1, 12):
        obs.update(q[k], v[k], tau[k])
        j = 10 if k >= 10 else 0
        mass = arm2dof.mass_matrix(q[j, 0])
        np.testing.assert_allclose(obs.R[0], 1e-6 * mass @ mass, rtol=1e-12)


def test_kalman_d_hat_tracks_a_constant_disturbance(arm2dof: Robot) -> None:
    # From the wide prior: a disturbance present from the start is found within 1 % in 0.1 s.
    tau_ext = np.array([5.0, -2.0])
    d_hat, d_std, _ = _run_kf(arm2dof, 600, ext=tau_ext)
    np.testing.assert_array_equal(d_std[0, 0], arm2dof.effort_max)  # the prior band
    assert np.all(np.abs(d_hat[100:] - tau_ext) < 0.01 * np.abs(tau_ext))


def test_kalman_d_hat_tracks_a_step_in_steady_state(arm2dof: Robot) -> None:
    # A step at 0.5 s, the filter in steady state (q_d = 1e-3 (N m)²/s): within 1 % and
    # inside the 3-sigma band from 0.5 s after the step on; the band is narrow (< 0.02 N m).
    # The innovations see the step at once: NIS far beyond chi2(2)'s 1e-6 quantile.
    tau_ext = np.array([5.0, -2.0])
    onset = 500
    d_hat, d_std, nis = _run_kf(arm2dof, 1500, ext=tau_ext, onset=onset)
    err = np.abs(d_hat[onset + 500 :] - tau_ext)
    assert np.all(err < 0.01 * np.abs(tau_ext))
    assert np.all(err < 3.0 * d_std[onset + 500 :])
    assert np.all(d_std[onset:] < 0.02)
    assert np.all(np.abs(d_hat[onset + 10] - tau_ext) > 0.2 * np.abs(tau_ext))  # not instant
    assert np.all(nis[onset + 1 : onset + 4].max(axis=0) > stats.chi2.ppf(1 - 1e-6, df=2))
    assert np.all(nis[onset - 100 : onset].max(axis=0) < stats.chi2.ppf(1 - 1e-3, df=2))


def _run_kf(
    robot: Robot, n: int, *, ext: np.ndarray, onset: int = 0
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    q, v, tau, _ = simulate(robot, n, batch=2, ext=ext, onset=onset, seed=4)
    obs = KalmanObserver(robot, DT, SENSORS)
    obs.reset(2)
    d_hat, d_std, nis = [], [], []
    for k in range(n):
        obs.update(q[k], v[k], tau[k])
        d_hat.append(obs.d_hat.copy())
        d_std.append(obs.d_std.copy())
        nis.append(obs.nis.copy())
    return np.array(d_hat), np.array(d_std), np.array(nis)


def test_kalman_nis_fault_free_mean_is_the_measurement_dimension(arm2dof: Robot) -> None:
    # Sensor noise only, no disturbance, default q_d = 1e-3 (N m)²/s: the model's unrealised
    # walk puts the mean NIS about 3 % below nv = 2 on this arm (module docstring); tolerance
    # 5 % below, 1 % above (the statistical error of the mean is 0.3 % here).
    q, v, tau, _ = simulate(arm2dof, 5000, batch=8, seed=5)
    obs = KalmanObserver(arm2dof, DT, SENSORS)
    obs.reset(8)
    nis = []
    for k in range(5000):
        obs.update(q[k], v[k], tau[k])
        nis.append(obs.nis.copy())
    mean = float(np.mean(nis[500:]))
    assert 0.95 * 2 < mean < 1.01 * 2, mean


def test_kalman_nis_is_chi_squared_when_the_model_holds(arm2dof: Robot) -> None:
    # True disturbance = the filter's random walk (q_d = 10 (N m)²/s): NIS ~ chi2(2).
    q_d = 10.0
    q, v, tau, _ = simulate(arm2dof, 4000, batch=8, walk=q_d, seed=6)
    obs = KalmanObserver(arm2dof, DT, SENSORS, KalmanSpec(disturbance_intensity=q_d))
    obs.reset(8)
    nis = []
    for k in range(4000):
        obs.update(q[k], v[k], tau[k])
        nis.append(obs.nis.copy())
    sample = np.array(nis[500:]).ravel()
    assert sample.mean() == pytest.approx(2.0, rel=0.02)
    # tail: P(chi2(2) > 9.21) = 1 %
    assert np.mean(sample > stats.chi2.ppf(0.99, df=2)) == pytest.approx(0.01, abs=0.002)


def test_kalman_dropout_skips_the_update(arm2dof: Robot) -> None:
    q, v, tau, _ = simulate(arm2dof, 60, batch=2, seed=7)
    v[30:35, 1] = np.nan
    obs = KalmanObserver(arm2dof, DT, SENSORS)
    obs.reset(2)
    nis = []
    for k in range(60):
        obs.update(q[k], v[k], tau[k])
        nis.append(obs.nis.copy())
        assert obs.d_hat.shape == (2, 2) and obs.d_std.shape == (2, 2)
        assert obs.d_cov.shape == (2, 2, 2) and obs.innovation.shape == (2, 2)
    nis = np.array(nis)
    assert np.all(np.isnan(nis[30:35, 1])) and np.all(np.isfinite(nis[35:, 1]))
    assert np.all(np.isfinite(nis[:, 0]))
    assert nis[0, 0] == 0.0  # step 0: the filter starts at the measurement


def test_kalman_config_errors(arm2dof: Robot) -> None:
    with pytest.raises(ConfigError, match="disturbance_intensity: must be a finite number > 0"):
        KalmanSpec(disturbance_intensity=0.0)
    with pytest.raises(ConfigError, match=r"disturbance_prior_std\[1\]: must be a finite number"):
        KalmanSpec(disturbance_prior_std=(1.0, -1.0))
    with pytest.raises(ConfigError, match="velocity_std: the Kalman observer needs velocity noise"):
        KalmanObserver(arm2dof, DT, SensorNoise(position_std=1e-5))
    with pytest.raises(ConfigError, match="disturbance_intensity: expected one value or 2 values"):
        KalmanObserver(arm2dof, DT, SENSORS, KalmanSpec(disturbance_intensity=(1.0, 2.0, 3.0)))
    with pytest.raises(ConfigError, match=r"observers\.kf\.disturbance_intensity: must be"):
        from_dict(KalmanSpec, {"disturbance_intensity": -1.0}, key="observers.kf")
    cfg = from_dict(KalmanSpec, {"disturbance_intensity": [1, 2], "disturbance_prior_std": 50})
    assert cfg == KalmanSpec(disturbance_intensity=(1.0, 2.0), disturbance_prior_std=50.0)


# -- the measured torque's noise as an input noise ---------------------------------------------

#: arm2dof's shipped motor-current noise, N m (datasets/arm2dof-nominal.toml).
S_TAU = (0.86, 0.27)
NOISY = SensorNoise(
    position_std=2e-5, velocity_std=1e-3, resolution=2 * math.pi / 131072, torque_std=S_TAU
)


def test_the_input_noise_term_is_the_torque_sensing_variance_through_b(arm2dof: Robot) -> None:
    # Q(with the term) - Q(without) = B diag(s_tau^2) B^T = blockdiag(dt^2 diag(s_tau^2), 0):
    # 7.396e-7 and 7.29e-8 (N m s)^2 on the momentum, nothing on the disturbance.
    q, v, tau, _ = simulate(arm2dof, 2, seed=3)
    obs = {}
    for name, noise, spec in [
        ("with", NOISY, KalmanSpec()),
        ("off", NOISY, KalmanSpec(input_noise=False)),
        ("none", SENSORS, KalmanSpec()),
    ]:
        obs[name] = KalmanObserver(arm2dof, DT, noise, spec)
        obs[name].reset(1)
        obs[name].update(q[0], v[0], tau[0])
    extra = obs["with"].Q[0] - obs["none"].Q[0]
    np.testing.assert_allclose(extra[:2, :2], np.diag([7.396e-7, 7.29e-8]), rtol=1e-12, atol=1e-22)
    np.testing.assert_array_equal(extra[:, 2:], 0.0)
    sigma = np.diag(np.square(S_TAU))
    np.testing.assert_allclose(extra, obs["with"].B @ sigma @ obs["with"].B.T, atol=1e-22)
    np.testing.assert_array_equal(obs["off"].Q, obs["none"].Q)


def test_the_torque_noise_is_the_one_the_scenario_plant_draws() -> None:
    # SensorNoise.from_spec takes [sensors.torque] noise_std, the σ of fdi.sim.torque_sensing.
    from fdi.scenario import Scenario
    from fdi.sim.torque_sensing import scenario_sensing

    s = Scenario.load("arm2dof-nominal")
    noise = SensorNoise.from_spec(s.sensors)
    draw = scenario_sensing(s, 2)
    assert draw is not None
    np.testing.assert_array_equal(noise.torque_variance(2), np.square(draw.noise_std))
    np.testing.assert_array_equal(noise.torque_variance(2), np.square(S_TAU))
    ideal = s.within_model_family()  # reads the command: no torque noise
    assert SensorNoise.from_spec(ideal.sensors).torque_variance(2).tolist() == [0.0, 0.0]
    with pytest.raises(ConfigError, match=r"torque_std\[1\]: must be a finite number >= 0"):
        SensorNoise(torque_std=(0.1, -0.1))
    with pytest.raises(ConfigError, match="input_noise: expected bool, got int 1"):
        KalmanSpec(input_noise=1)  # type: ignore[arg-type]


@pytest.mark.parametrize("compiled", [False, True], ids=["numpy", "compiled"])
@pytest.mark.parametrize(("name", "batch", "n"), [("arm2dof", 2, 300), ("ur5", 2, 60)])
def test_kalman_with_torque_noise_equals_filterpy_on_every_step(
    name: str, batch: int, n: int, compiled: bool
) -> None:
    # filterpy's KalmanFilter with Q = Q_0 + B diag(s_tau^2) B^T built here (Q_0: the
    # observer without the term, checked against dg/dq above), fed with a noisy torque.
    arm = Robot.load(name)
    nv = arm.nv
    noise = dataclasses.replace(NOISY, torque_std=tuple(np.linspace(0.9, 0.1, nv)))
    q, v, tau, _ = simulate(arm, n, batch=batch, ext=np.linspace(3.0, -1.0, nv), noise=noise)
    config = KalmanSpec(disturbance_intensity=0.2, disturbance_prior_std=5.0, mass_every=10)
    obs = KalmanObserver(arm, DT, noise, config)
    bare = KalmanObserver(arm, DT, noise, dataclasses.replace(config, input_noise=False))
    obs.use_compiled(compiled)
    for o in (obs, bare):
        o.reset(batch)
        o.update(q[0], v[0], tau[0])
    sigma = np.diag(np.square(noise.torque_std))
    refs = []
    for b in range(batch):
        z, _ = _momentum_model(arm, q[:, b], v[:, b], tau[:, b])
        Q = bare.Q[b] + obs.B @ sigma @ obs.B.T
        refs.append(_filterpy(obs.F, obs.B, obs.H, Q, np.r_[z[0], np.zeros(nv)], obs.P[b]))
    models = [_momentum_model(arm, q[:, b], v[:, b], tau[:, b]) for b in range(batch)]
    for k in range(1, n):
        obs.update(q[k], v[k], tau[k])
        for b, (f, (z, u)) in enumerate(zip(refs, models, strict=True)):
            f.predict(u=u[k - 1].reshape(-1, 1))
            f.update(z[k].reshape(-1, 1), R=obs.R[b])
            _close(obs.d_hat[b], f.x[nv:, 0], f"d at step {k}")
            _close(obs.P[b, :nv, :nv], f.P[:nv, :nv], f"P_pp at step {k}")
            _close(obs.nis[b], (f.y.T @ f.SI @ f.y).item(), f"nis at step {k}")


def test_the_input_noise_term_makes_the_nis_consistent_under_torque_noise(arm2dof: Robot) -> None:
    # The observer reads the command plus arm2dof's motor-current noise, q_d = 1e-3: with the
    # term the fault-free mean NIS is nv = 2 within the tolerance of the noise-free test
    # above (2.003 on these seeds); without it the noise inflates the innovations (mean
    # NIS about 117).
    q, v, tau, _ = simulate(arm2dof, 3000, batch=8, noise=NOISY, seed=5)
    means = {}
    for on in (True, False):
        obs = KalmanObserver(arm2dof, DT, NOISY, KalmanSpec(input_noise=on))
        obs.reset(8)
        nis = []
        for k in range(3000):
            obs.update(q[k], v[k], tau[k])
            nis.append(obs.nis.copy())
        means[on] = float(np.mean(nis[500:]))
    assert 0.95 * 2 < means[True] < 1.01 * 2, means
    assert means[False] > 50.0, means
