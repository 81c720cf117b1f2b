import dataclasses

import numpy as np
import pinocchio as pin
import pytest

import fdi
from fdi.control import ControllerKind, SignalSource
from fdi.errors import LimitViolation
from fdi.robot import Robot
from fdi.scenario import Scenario


def _short(name="paper-feasible", duration=0.6, **changes):
    return Scenario.load(name).ideal().replace(duration=duration, **changes)


@pytest.fixture(scope="module")
def feasible_run():
    return fdi.simulate(_short())


def test_plant_integration_is_semi_implicit_euler_on_aba(feasible_run):
    run = feasible_run
    robot = Robot.load("arm2dof")
    dt = 1e-3
    for k in (0, 100, 260, 599 - 1):
        a = pin.aba(robot.model, robot.data, run.q[k], run.v[k], run.tau_applied[k])
        np.testing.assert_allclose(run.v[k + 1], run.v[k] + a * dt, rtol=0, atol=1e-12)
        np.testing.assert_allclose(run.q[k + 1], run.q[k] + run.v[k + 1] * dt, rtol=0, atol=1e-12)


def test_disturbances_enter_at_their_points(feasible_run):
    run = feasible_run
    t = run.t
    in_act = (t >= 0.25 - 1e-9) & (t < 0.28 - 1e-9)
    unsat = np.all(np.abs(run.tau_applied) < Robot.load("arm2dof").effort_max, axis=1)
    diff = run.tau_applied - run.tau_cmd
    np.testing.assert_allclose(diff[in_act & unsat], -10.0, atol=1e-9)
    np.testing.assert_allclose(diff[~in_act & unsat], 0.0, atol=1e-9)
    # Sensor step of -0.01 rad on both joints, noise 2e-5 rad, encoder step 4.8e-5 rad.
    in_sens = (t >= 0.35 - 1e-9) & (t < 0.38 - 1e-9)
    dev = run.q_meas - run.q
    assert np.all(np.abs(dev[in_sens] + 0.01) < 2e-4)
    assert np.all(np.abs(dev[~in_sens]) < 2e-4)
    # Reference step of +10 mm on x: the joint reference moves, the nominal path does not.
    in_ref = (t >= 0.15 - 1e-9) & (t < 0.18 - 1e-9)
    ref = Robot.load("arm2dof").end_effector_position(run.q_ref)
    d = ref[in_ref] - run.ee_ref[in_ref]
    np.testing.assert_allclose(d, np.broadcast_to([0.01, 0, 0], d.shape), atol=1e-9)
    np.testing.assert_allclose(ref[~in_ref] - run.ee_ref[~in_ref], 0.0, atol=1e-9)


def test_tracking_and_events(feasible_run):
    run = feasible_run
    assert run.status == "ok" and run.n_steps == 600 and run.nv == 2
    robot = Robot.load("arm2dof")
    np.testing.assert_allclose(run.ee_pos, robot.end_effector_position(run.q), atol=1e-12)
    assert run.metrics["rmse_m"] < 0.01
    kinds = [(e.kind, round(e.time, 3)) for e in run.events if e.kind.startswith("disturbance")]
    assert kinds == [
        ("disturbance_onset", 0.15),
        ("disturbance_end", 0.18),
        ("disturbance_onset", 0.25),
        ("disturbance_end", 0.28),
        ("disturbance_onset", 0.35),
        ("disturbance_end", 0.38),
    ]
    assert run.metadata["limits_relaxed"] is False and run.metadata["limit_violations"] == []
    assert run.metadata["scenario"]["name"] == "paper-feasible"


def test_seeded_determinism_independent_of_batch(feasible_run):
    other = _short(seed=7).replace(name="other")
    again, _ = fdi.simulate([_short(), other])
    for name in fdi.records.SERIES:
        np.testing.assert_array_equal(getattr(again, name), getattr(feasible_run, name))
    assert not np.array_equal(_.q_meas, feasible_run.q_meas)


def test_computed_torque_tracks_the_nominal_plant_to_the_integration_error():
    # With an exact model and no noise the only error left is the 1 ms step of
    # semi-implicit Euler against the exact reference, which shrinks at least as fast as dt.
    errors = []
    for dt in (1e-3, 5e-4):
        s = _short(duration=0.5, disturbances=(), sensors=fdi.scenario.SensorSpec(), dt=dt)
        s = s.replace(controller=s.controller.__class__(kind=ControllerKind.COMPUTED_TORQUE))
        errors.append(np.max(np.abs(fdi.simulate(s).error)))
    assert errors[0] < 1e-5
    assert errors[1] < 0.6 * errors[0]


def test_paper_runs_with_limits_relaxed_and_records_them():
    run = fdi.simulate(_short("paper", duration=0.5))
    assert run.metadata["limits_relaxed"] is True
    found = {(v["joint"], v["kind"]) for v in run.metadata["limit_violations"]}
    assert (2, "position") in found
    second = run.joint_names[1]
    assert any(
        e.kind == "limit_violation" and e.joint == second and e.channel == "position"
        for e in run.events
    )


def test_paper_with_limits_enforced_fails_before_running():
    with pytest.raises(LimitViolation, match=r"joint elbow leaves its position limit"):
        fdi.simulate(_short("paper", duration=0.5, relax_limits=False))


def test_logged_run_reads_back_identical(tmp_path):
    run = fdi.simulate(_short(duration=0.4), log_dir=tmp_path)
    assert run.path == tmp_path / "paper-feasible.mcap" and run.path.exists()
    back = fdi.load_run(run.path)
    for name in fdi.records.SERIES:
        np.testing.assert_array_equal(getattr(back, name), getattr(run, name))
    np.testing.assert_array_equal(back.t, run.t)
    assert back.events == run.events and back.metrics == run.metrics
    # the velocity estimate the controller read (paper-feasible's error rate is the observer's)
    assert run.v_hat is not None and back.v_hat is not None
    assert back.v_hat.tobytes() == run.v_hat.tobytes()


def test_a_run_carries_the_velocity_estimate_its_controller_read():
    from fdi.observers.kalman import DEFAULT_INTENSITY
    from fdi.sim.assemble import make_run
    from fdi.sim.execute import run_group
    from fdi.sim.prepare import RobotCache, prepare

    s = _short(duration=0.3, disturbances=())
    assert s.controller.error_rate is SignalSource.OBSERVER
    kalman = dataclasses.replace(s.diagnosis.kalman, disturbance_intensity=DEFAULT_INTENSITY)
    s = s.replace(diagnosis=dataclasses.replace(s.diagnosis, model="nominal", kalman=kalman))
    robots = RobotCache()
    prepared = prepare([s, s.replace(name="other", seed=7)], robots)  # the observers only
    result = run_group(prepared, robots)
    assert result.v_hat is not None and result.v_hat.shape == (300, 2, 2)
    nominal = robots(s.robot, options=s.robot_options)
    runs = [make_run(p, nominal, result, row) for row, p in enumerate(prepared)]
    for row, run in enumerate(runs):
        assert run.v_hat is not None and run.v_hat.flags.c_contiguous
        np.testing.assert_array_equal(run.v_hat, result.v_hat[:, row])
        # the estimate, not the measurement: nearer the true velocity after the warm-up
        # (seed 0: 0.1 and 0.5 of the measurement's error on joints 1 and 2)
        est = np.std(run.v_hat[100:] - run.v[100:], axis=0)
        meas = np.std(run.v_meas[100:] - run.v[100:], axis=0)
        assert np.all(est < 0.7 * meas), (est, meas)
    assert not np.array_equal(runs[0].v_hat, runs[1].v_hat)


def test_a_measured_rate_run_carries_no_velocity_estimate(tmp_path):
    s = _short(duration=0.2, disturbances=(), diagnosis=fdi.monitor.DiagnosisSpec(enabled=False))
    s = s.replace(controller=dataclasses.replace(s.controller, error_rate=SignalSource.MEASURED))
    run = fdi.simulate(s, log_dir=tmp_path)
    assert run.v_hat is None
    log = fdi.io.McapLog(run.path)
    assert "/controller/estimate" not in log.channels and "/gains" in log.channels
    assert fdi.load_run(run.path).v_hat is None


def test_a_diverging_row_is_cut_and_marked_without_taking_the_batch_down():
    # A plant about 3000 times lighter than the controller's model: the nominal
    # gains make its discrete loop unstable, so its velocity blows up.
    from fdi.sim.loop import DIVERGENCE_BOUND, BatchReference, run_batch
    from fdi.sim.parts import loop_parts
    from fdi.sim.plan import plan_reference

    nominal = Robot.load("arm2dof")
    model = pin.Model(nominal.model)
    for i in range(1, model.njoints):
        body = model.inertias[i]
        model.inertias[i] = pin.Inertia(body.mass * 3e-4, body.lever, body.inertia * 3e-4)
    light = Robot(model, ee_frame="tool0", name="light")
    s = _short(duration=0.3, disturbances=())
    s = s.replace(controller=dataclasses.replace(s.controller, error_rate=SignalSource.MEASURED))
    plan = plan_reference(s, nominal)
    ref = [np.stack([getattr(plan, a)] * 2, axis=1) for a in ("q", "qd", "qdd")]
    result = run_batch(loop_parts([s, s], nominal, [nominal, light]), BatchReference(*ref))
    assert result.diverged_at[0] == -1
    k = int(result.diverged_at[1])
    assert 1 < k < s.n_steps
    q, v = result.series["q"][:, 1], result.series["v"][:, 1]
    q_bound, v_bound = DIVERGENCE_BOUND
    # Every state kept (before the reported step) is within the bounds; the
    # velocity was blowing up towards them; the row was then parked at rest.
    assert np.all(np.abs(q[:k]) < q_bound) and np.all(np.abs(v[:k]) < v_bound)
    healthy_peak = np.abs(result.series["v"][:, 0]).max()
    assert np.abs(v[:k]).max() > 100 * healthy_peak
    np.testing.assert_array_equal(q[k], 0.0)
    # The healthy row is the same as when it runs alone.
    alone = run_batch(loop_parts([s], nominal, [nominal]), BatchReference(*[r[:, :1] for r in ref]))
    np.testing.assert_array_equal(alone.series["q"][:, 0], result.series["q"][:, 0])


def test_runs_that_share_a_name_log_to_files_of_their_own(tmp_path):
    base = _short(duration=0.2, disturbances=())
    runs = fdi.simulate([base.replace(seed=s) for s in range(3)], log_dir=tmp_path)
    paths = [r.path for r in runs]
    assert paths == [tmp_path / f"paper-feasible-seed{s}.mcap" for s in range(3)]
    assert sorted(p.name for p in tmp_path.iterdir()) == sorted(p.name for p in paths)
    for s, (run, path) in enumerate(zip(runs, paths, strict=True)):
        back = fdi.load_run(path)
        assert back.metadata["seed"] == s and back.metadata["scenario"]["seed"] == s
        np.testing.assert_array_equal(back.q_meas, run.q_meas)
    assert not np.array_equal(runs[0].q_meas, runs[1].q_meas)


def test_log_names_stay_plain_when_unique_and_never_collide():
    from fdi.sim.simulate import log_names

    s = _short(duration=0.2, disturbances=())
    assert log_names([s, s.replace(name="b")]) == ["paper-feasible.mcap", "b.mcap"]
    # same name and seed: an index; a made-up name never takes another scenario's own
    same = [s.replace(name="a"), s.replace(name="a"), s.replace(name="a-2")]
    assert log_names(same) == ["a-1.mcap", "a-2-2.mcap", "a-2.mcap"]
    mixed = [s.replace(name="a", seed=1), s.replace(name="a", seed=1), s.replace(name="a", seed=2)]
    assert log_names(mixed) == ["a-1.mcap", "a-2.mcap", "a-3.mcap"]


def test_duration_and_period_are_the_scenarios_exactly(tmp_path):
    run = fdi.simulate(_short(duration=0.5, disturbances=()), log_dir=tmp_path)
    assert run.t[-1] - run.t[0] != 0.5  # the samples span one period less
    assert run.metrics["duration_s"] == 0.5 and run.metrics["dt_s"] == 0.001
    log = fdi.io.McapLog(run.path)
    info = log.metadata("pin-fdi")
    assert info["duration_s"] == "0.5" and info["dt_s"] == "0.001"
    back = fdi.load_run(run.path)
    assert back.metrics["duration_s"] == 0.5 and back.metrics["dt_s"] == 0.001


def test_a_fault_free_run_is_the_same_beside_faulty_runs():
    # without the diagnosis, labels are the run's own business: none for a fault-free run,
    # whatever its batch-mates carry (a resumed campaign batches runs differently)
    free = _short(duration=0.3, disturbances=()).replace(
        diagnosis=fdi.monitor.DiagnosisSpec(enabled=False)
    )
    # the observer's error rate needs the diagnosis: this run reads the measurements
    free = free.replace(
        controller=dataclasses.replace(free.controller, error_rate=SignalSource.MEASURED)
    )
    faulty = free.replace(
        name="faulty", faults=(fdi.parse_fault("actuator_bias:joint=1,t=0.1,size=5"),)
    )
    alone = fdi.simulate(free)
    beside, other = fdi.simulate([free, faulty])
    assert alone.labels is None and beside.labels is None
    assert other.labels is not None and other.labels[:, 0].max() > 0
    np.testing.assert_array_equal(beside.q, alone.q)
