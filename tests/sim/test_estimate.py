"""The controller's state estimate from the Kalman observer: exactness, noise, fallback, replay."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

import fdi
from fdi.control import ControllerKind, ControllerSpec, SignalSource
from fdi.errors import ConfigError
from fdi.monitor.pipeline import BatchDiagnosis
from fdi.observers.kalman import DEFAULT_INTENSITY
from fdi.observers.sensor_model import SensorNoise
from fdi.robot import Robot
from fdi.sensors import SensorSpec
from fdi.sim.estimate import position_gain, replay_estimate
from fdi.sim.loop import BatchReference, BatchResult, run_batch
from fdi.sim.parts import loop_parts
from fdi.sim.plan import plan_reference

OBS = SignalSource.OBSERVER


def _scenario(duration: float, **controller: object) -> fdi.Scenario:
    """``paper-feasible`` for the observers alone: the intensity it gets on the ideal arm.

    The plant is the nominal arm and the observers read the command (no drive filter).
    """
    s = fdi.Scenario.load("paper-feasible").within_model_family().replace(duration=duration)
    controller = {"error_rate": SignalSource.MEASURED, **controller}
    kalman = dataclasses.replace(s.diagnosis.kalman, disturbance_intensity=DEFAULT_INTENSITY)
    return s.replace(
        controller=dataclasses.replace(s.controller, **controller),
        diagnosis=dataclasses.replace(s.diagnosis, kalman=kalman),
    )


def _run(
    s: fdi.Scenario,
    arm: Robot,
    *,
    model_noise: SensorNoise | None = None,
    faults: tuple[fdi.FaultSpec, ...] = (),
) -> BatchResult:
    """One row of ``s`` with the observers only (no calibration); only its reference step acts."""
    from fdi.faults.schedule import FaultSchedule
    from fdi.faults.validate import validate_faults

    plan = plan_reference(s, arm)
    noise = model_noise if model_noise is not None else SensorNoise.from_spec(s.sensors)
    diag = BatchDiagnosis(
        s.diagnosis, arm, noise, dt=s.dt, n_steps=s.n_steps, batch=1, calibration=None,
        velocity_weight=1.0,
    )  # fmt: skip
    schedule = None
    if faults:
        resolved = validate_faults(faults, arm, duration=s.duration, dt=s.dt, key="faults")
        schedule = FaultSchedule(arm, [resolved], dt=s.dt, n_steps=s.n_steps, seeds=[s.seed])
    parts = loop_parts([s], arm, [arm], faults=schedule, diagnosis=diag)
    ref = BatchReference(q=plan.q[:, None], v=plan.qd[:, None], a=plan.qdd[:, None])
    return run_batch(parts, ref)


def test_noise_free_the_observer_loop_equals_the_measured_loop_to_rounding(arm2dof: Robot) -> None:
    quiet = SensorSpec()  # no noise, no encoder: the estimate has nothing to remove
    base = _scenario(0.5).replace(sensors=quiet, disturbances=())
    model = SensorNoise(velocity_std=1e-3)  # the Kalman observer needs a measurement noise
    measured = _run(base, arm2dof, model_noise=model)
    observed = _run(
        _scenario(0.5, error_rate=OBS, error=OBS, observer_derivative=True).replace(
            sensors=quiet, disturbances=()
        ),
        arm2dof,
        model_noise=model,
    )
    assert measured.v_hat is None and observed.v_hat is not None
    np.testing.assert_allclose(observed.v_hat, measured.series["v"], rtol=0, atol=1e-12)
    for name in ("gains", "tau_cmd", "q", "v"):
        np.testing.assert_allclose(
            observed.series[name], measured.series[name], rtol=1e-9, atol=1e-12, err_msg=name
        )


def test_with_noise_the_velocity_estimate_is_closer_than_the_measurement(arm2dof: Robot) -> None:
    res = _run(_scenario(1.0, error_rate=OBS), arm2dof)
    assert res.v_hat is not None
    v = res.series["v"][100:, 0]
    est = np.std(res.v_hat[100:, 0] - v, axis=0)
    meas = np.std(res.series["v_meas"][100:, 0] - v, axis=0)
    # measured 1.0e-3 rad/s (the sensor), estimated about 0.4e-3 on each joint
    np.testing.assert_allclose(meas, 1e-3, rtol=0.1)
    assert np.all(est < 0.5 * meas), (est, meas)


def test_the_position_filter_gain_follows_the_noise_model() -> None:
    shipped = SensorNoise(position_std=2e-5, velocity_std=1e-3, resolution=2 * np.pi / 131072)
    np.testing.assert_allclose(position_gain(shipped, 2, 1e-3), 0.040, atol=0.001)
    np.testing.assert_array_equal(position_gain(SensorNoise(velocity_std=1e-3), 2, 1e-3), 1.0)


def test_lost_samples_fall_back_to_the_held_measurement(arm2dof: Robot) -> None:
    lost = fdi.parse_fault("sensor_dropout:joint=2,t=0.3,duration=0.05")
    res = _run(_scenario(0.6, error_rate=OBS, error=OBS), arm2dof, faults=(lost,))
    assert res.v_hat is not None
    v_meas = res.series["v_meas"][:, 0]
    gone = ~np.isfinite(res.series["q_meas"][:, 0]).all(axis=1)  # joint 2's position is lost
    k0, k1 = np.flatnonzero(gone)[[0, -1]]
    assert (k0, k1) == (300, 349)
    # during the loss the controller reads the held samples (the hold keeps joint 2's position
    # and velocity from before the loss), and one step after it the measured sample (the
    # observer skipped its correction at the last lost step); else the estimate
    for k in range(k0, k1 + 1):
        np.testing.assert_array_equal(res.v_hat[k, 0], [v_meas[k, 0], v_meas[k0 - 1, 1]])
    np.testing.assert_array_equal(res.v_hat[k1 + 1, 0], v_meas[k1 + 1])
    assert not np.array_equal(res.v_hat[k1 + 2, 0], v_meas[k1 + 2])
    assert not np.array_equal(res.v_hat[k0 - 1, 0], v_meas[k0 - 1])
    assert np.all(np.isfinite(res.series["tau_cmd"]))
    # the estimate replayed from the logged series is the one the controller read
    q_hat, v_hat = replay_estimate(
        arm2dof,
        SensorNoise.from_spec(_scenario(0.6).sensors),
        dt=1e-3,
        q_meas=res.series["q_meas"][:, 0],
        v_meas=v_meas,
        tau_cmd=res.series["tau_cmd"][:, 0],
        q0=res.series["q"][0, 0],
        v0=res.series["v"][0, 0],
    )
    np.testing.assert_allclose(v_hat, res.v_hat[:, 0], rtol=0, atol=1e-12)


def test_the_observer_estimate_needs_the_diagnosis(arm2dof: Robot) -> None:
    s = _scenario(0.4, error_rate=OBS)
    with pytest.raises(ConfigError, match="controller.error_rate"):
        loop_parts([s], arm2dof, [arm2dof])
    with pytest.raises(ConfigError, match="computed torque"):
        fdi.Scenario.load("paper-feasible").replace(
            controller=ControllerSpec(kind=ControllerKind.COMPUTED_TORQUE, error=OBS)
        )


def test_the_nis_gate_takes_the_measurement_while_the_model_does_not_hold(arm2dof: Robot) -> None:
    s = fdi.Scenario.load("paper-feasible").ideal().replace(duration=1.0)  # step at 0.25 s
    run = fdi.simulate(s)
    _, v_hat = replay_estimate(
        arm2dof,
        SensorNoise.from_spec(s.sensors),
        dt=s.dt,
        q_meas=run.q_meas,
        v_meas=run.v_meas,
        tau_cmd=run.tau_cmd,
        q0=run.q_ref[0],
        v0=run.v_ref[0],
        kalman=dataclasses.replace(  # as fitted
            s.diagnosis.kalman, disturbance_intensity=run.metadata["fit"]["intensity"]
        ),
    )
    fallback = np.all(v_hat == run.v_meas, axis=1)
    # from the step after the one the -10 N m step first shows in, through the step
    assert fallback[252:281].all()
    away = (run.t > 0.1) & (run.t < 0.14) | (run.t > 0.6)
    assert fallback[away].mean() < 0.01  # healthy: about 0.1 % of the steps


def test_the_prior_velocity_equals_the_one_step_forward_dynamics_prediction(
    arm2dof: Robot,
) -> None:
    """``y_v,k - M^-1 y_k`` is the observer's posterior of ``k - 1`` moved on by one ABA step."""
    from fdi.observers.kalman import KalmanObserver
    from fdi.observers.terms import DynamicsTerms
    from fdi.sim.estimate import LoopEstimate

    res = _run(_scenario(0.6, error_rate=OBS), arm2dof)
    noise = SensorNoise.from_spec(_scenario(0.6).sensors)
    q_meas, v_meas = res.series["q_meas"][:, 0], res.series["v_meas"][:, 0]
    tau = np.clip(res.series["tau_cmd"][:, 0], -arm2dof.effort_max, arm2dof.effort_max)
    kf = KalmanObserver(arm2dof, 1e-3, noise)
    kf.reset(1)
    terms = DynamicsTerms(arm2dof, 1e-3, mass_every=kf.mass_every)
    est = LoopEstimate(kf, terms, arm2dof, noise, dt=1e-3, gate_rate=None)
    gaps = []
    for k in range(len(tau)):
        if k > 0:
            # v_{k-1} + dt ABA(q_{k-1}, v_{k-1}, tau_{k-1} + d_hat_{k-1} - e_{k-1} / dt)
            force = tau[k - 1] + kf.d_hat[0] - kf.momentum_error[0] / 1e-3
            ahead = v_meas[k - 1] + 1e-3 * arm2dof.forward_dynamics(
                q_meas[k - 1], v_meas[k - 1], force
            )
        terms.measure(q_meas[k : k + 1], v_meas[k : k + 1])
        kf.step(terms)
        est.update(k, q_meas[k : k + 1], v_meas[k : k + 1], None)
        if k > 0:
            gaps.append(est.v_hat[0] - ahead)
        terms.command(tau[k : k + 1])
    gaps_a = np.array(gaps)
    # the two differ by M(q_j) against M(q_{k-1}) and C v at the sample: RMS 0.2 / 3.3 µrad/s
    # here, about 1 % of the estimate's own error (0.16 / 0.42 mrad/s RMS), at most 30 µrad/s
    assert np.all(np.sqrt(np.mean(gaps_a**2, axis=0)) < 1e-5)
    assert np.all(np.abs(gaps_a).max(axis=0) < 5e-5)
    np.testing.assert_allclose(est.v_hat[0], res.v_hat[-1, 0], rtol=0, atol=1e-12)
