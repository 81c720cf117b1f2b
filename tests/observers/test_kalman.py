"""The batch Kalman filter against filterpy, and the disturbance Kalman observer on the arm."""

from __future__ import annotations

import math

import numpy as np
import pytest
from filterpy.kalman import KalmanFilter
from scipy import stats

from fdi._config import from_dict
from fdi.errors import ConfigError
from fdi.observers import BatchKalmanFilter, KalmanObserver, KalmanSpec, SensorNoise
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
    """Noisy measured q, v, commanded tau and the true disturbance, each (n, batch, nv).

    The arm holds a pose with a PD law on the measurements plus gravity compensation and
    a small sinusoid; the plant (ABA, semi-implicit Euler, one step per control step)
    also receives a constant ``ext`` from step ``onset`` on plus, with ``walk`` > 0, a
    random walk of that intensity ((N m)²/s) held over each step.
    """
    nv = robot.nv
    rng = np.random.default_rng(seed)
    q0 = rng.uniform(-0.6, 0.6, (batch, nv))
    q, v = q0.copy(), np.zeros((batch, nv))
    phase = rng.uniform(0, 2 * np.pi, (batch, nv))
    inertia = np.diag(robot.mass_matrix(q0[0]))
    amp = 0.01 * robot.effort_max
    res = float(np.max(noise.resolution))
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
        out[:, k] = qm, vm, tau, d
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


# -- the batch filter against filterpy ------------------------------------------------------------


def _random_spd(rng: np.random.Generator, m: int, scale: float) -> np.ndarray:
    a = rng.standard_normal((m, m))
    return scale * (a @ a.T + m * np.eye(m))


@pytest.mark.parametrize(("n", "m", "batch"), [(3, 1, 1), (3, 2, 4), (4, 3, 3), (2, 2, 1)])
def test_batch_filter_equals_filterpy_on_random_models(n: int, m: int, batch: int) -> None:
    rng = np.random.default_rng(n * 10 + m)
    F = np.eye(n) + 0.05 * rng.standard_normal((n, n))
    H = rng.standard_normal((m, n))
    B = rng.standard_normal((n, 2))
    Q = np.stack([_random_spd(rng, n, 1e-3) for _ in range(batch)])
    x0 = rng.standard_normal((batch, n))
    P0 = np.stack([_random_spd(rng, n, 1.0) for _ in range(batch)])
    kf = BatchKalmanFilter(F, H, B, Q)
    kf.reset(x0, P0)
    refs = [_filterpy(F, B, H, Q[b], x0[b], P0[b]) for b in range(batch)]
    for _ in range(60):
        u = rng.standard_normal((batch, 2))
        z = rng.standard_normal((batch, m))
        R = np.stack([_random_spd(rng, m, 0.1) for _ in range(batch)])
        kf.predict(u)
        kf.update(z, R)
        for b, f in enumerate(refs):
            f.predict(u=u[b].reshape(-1, 1))
            f.update(z[b].reshape(-1, 1), R=R[b])
            _close(kf.x[b], f.x[:, 0], "x")
            _close(kf.P[b], f.P, "P")
            _close(kf.y[b], f.y[:, 0], "y")
            _close(kf.S[b], f.S, "S")
            _close(kf.nis[b], (f.y.T @ f.SI @ f.y).item(), "nis")
            assert kf.nis[b] == pytest.approx(f.mahalanobis**2, rel=RTOL)


def test_batch_filter_masked_rows_keep_the_prediction() -> None:
    F, H = np.array([[1.0, 0.1], [0.0, 1.0]]), np.array([[1.0, 0.0]])
    kf = BatchKalmanFilter(F, H, Q=0.01 * np.eye(2))
    kf.reset(np.array([[1.0, 2.0], [1.0, 2.0]]), np.eye(2))
    kf.predict()
    x_prior, p_prior = kf.x.copy(), kf.P.copy()
    kf.update(np.array([[0.5], [np.nan]]), np.array([[0.1]]), mask=np.array([True, False]))
    np.testing.assert_array_equal(kf.x[1], x_prior[1])
    np.testing.assert_array_equal(kf.P[1], p_prior[1])
    assert np.isnan(kf.nis[1]) and np.isnan(kf.y[1, 0])
    assert np.isfinite(kf.nis[0]) and not np.array_equal(kf.x[0], x_prior[0])


# -- the disturbance observer ----------------------------------------------------------------------


def _momentum_model(robot: Robot, q: np.ndarray, v: np.ndarray, tau: np.ndarray) -> tuple:
    """z_k = M(q_k) v_k and u_{k-1} = ((M_k - M_{k-1}) v_k + dt (tau_{k-1} - C v - g)) / dt."""
    mass = robot.mass_matrix(q)
    nle = robot.inverse_dynamics(q, v, np.zeros_like(v))  # C(q, v) v + g(q)
    z = np.einsum("kij,kj->ki", mass, v)
    u = np.einsum("kij,kj->ki", mass[1:] - mass[:-1], v[1:]) / DT + tau[:-1] - nle[:-1]
    return z, u


@pytest.mark.parametrize(
    ("name", "batch", "mass_every", "n"),
    [("arm2dof", 1, 1, 300), ("arm2dof", 3, 10, 300), ("ur5", 2, 10, 60)],
)
def test_kalman_observer_equals_filterpy_on_every_step(
    name: str, batch: int, mass_every: int, n: int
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
