"""Fault schedule: every fault type's closed-form effect in its window, labels, seeded draws."""

from __future__ import annotations

import numpy as np
import pinocchio as pin
import pytest

from fdi.faults import (
    FRICTION_EPSILON,
    LABEL_DTYPE,
    FaultClass,
    FaultSchedule,
    FaultSpec,
    FaultType,
    fault_kind,
    fault_type_of_code,
    fault_types,
    payload_plant,
)
from fdi.faults.family import CHUNK, STREAM
from fdi.robot import Robot

DT, N = 1e-3, 200
T0, DUR = 0.05, 0.08
K0, K1 = 50, 130  # window steps [K0, K1)
J = 1  # joint 2, from 0
W = slice(K0, K1)
# Row 2 of every batch carries this fault too: no crosstalk, composition in one schedule.
OTHER = FaultSpec(FaultType.ACTUATOR_BIAS, t=0.1, joint=1, size=-3.0)
POINT = (0.1, 0.0, 0.02)  # collision point in the forearm frame, m
DIRECTION = (1.0, 0.0, -2.0)
SEEDS = (11, 12, 13)

CASES = {
    FaultType.ACTUATOR_BIAS: {"joint": 2, "size": 5.0},
    FaultType.LOSS_OF_EFFECTIVENESS: {"joint": 2, "size": 0.3},
    FaultType.ACTUATOR_STUCK: {"joint": "elbow"},
    FaultType.ACTUATOR_SATURATION: {"joint": 2, "size": 20.0},
    FaultType.SENSOR_BIAS: {"joint": 2, "size": 0.01},
    FaultType.SENSOR_DRIFT: {"joint": 2, "size": 0.2},
    FaultType.SENSOR_FREEZE: {"joint": 2},
    FaultType.SENSOR_NOISE: {"joint": 2, "size": 0.01},
    FaultType.SENSOR_DROPOUT: {"joint": 2},
    FaultType.SENSOR_GAIN: {"joint": 2, "size": 0.1, "channel": "velocity"},
    FaultType.EXTERNAL_IMPULSE: {"joint": 2, "size": 30.0},
    FaultType.EXTERNAL_STEP: {"joint": 2, "size": -7.0},
    FaultType.EXTERNAL_SINE: {"joint": 2, "size": 4.0, "frequency": 25.0, "phase": 0.3},
    FaultType.COLLISION: {"link": "forearm", "size": 40.0, "point": POINT, "direction": DIRECTION},
    FaultType.PAYLOAD: {"size": 3.0},
    FaultType.FRICTION: {"joint": 2, "viscous": 2.0, "coulomb": 1.5},
}


def signals(batch: int = 3, nv: int = 2, n: int = N) -> tuple[np.ndarray, ...]:
    k = np.arange(n)[:, None, None]
    b = np.arange(batch)[None, :, None]
    j = np.arange(nv)[None, None, :]
    tau = 40.0 * np.sin(0.05 * k + b + j) + 10.0 * (j + 1)
    q = 0.5 * np.sin(0.02 * k + 0.3 * b + j)
    v = 0.3 * np.cos(0.03 * k + b - j)
    return tau, q, v


def apply(schedule: FaultSchedule, tau, q, v) -> dict[str, np.ndarray]:
    n = tau.shape[0]
    out = {
        "tau": np.empty_like(tau),
        "q_meas": np.empty_like(q),
        "v_meas": np.empty_like(v),
        "ext": np.empty_like(tau),
        "fric": np.empty_like(tau),
        "labels": np.empty(tau.shape, dtype=LABEL_DTYPE),
        "payload": np.empty(tau.shape[:2]),
    }
    for k in range(n):
        out["tau"][k] = schedule.actuator(tau[k], k)
        out["q_meas"][k], out["v_meas"][k] = schedule.sensor(q[k], v[k], k)
        out["ext"][k] = schedule.external(q[k], k)
        out["fric"][k] = schedule.friction(v[k], k)
        out["labels"][k] = schedule.labels(k)
        out["payload"][k] = schedule.payload_kg(k)
    return out


def reference_draws(seed: int, fault: int, channel: int, n: int, *, normal: bool) -> np.ndarray:
    """Chunk c of SeedSequence(seed, spawn_key=(STREAM, fault, channel, c)), as documented."""
    chunks = []
    for c in range((n + CHUNK - 1) // CHUNK):
        rng = np.random.default_rng(
            np.random.SeedSequence(seed, spawn_key=(STREAM, fault, channel, c))
        )
        chunks.append(rng.standard_normal(CHUNK) if normal else rng.random(CHUNK))
    return np.concatenate(chunks)[:n]


def point_jacobian_fd(robot: Robot, q: np.ndarray, frame: str, point, h: float = 1e-6):
    """Linear Jacobian of a point fixed in a frame, by central differences of its position."""
    model, data = robot.model, robot.model.createData()
    fid = model.getFrameId(frame)

    def position(x: np.ndarray) -> np.ndarray:
        pin.framesForwardKinematics(model, data, x)
        return data.oMf[fid].act(np.array(point, dtype=float))

    cols = []
    for j in range(robot.nv):
        e = np.zeros(robot.nv)
        e[j] = h
        cols.append((position(q + e) - position(q - e)) / (2 * h))
    return np.column_stack(cols)


@pytest.mark.parametrize("fault_type", fault_types(), ids=str)
def test_every_fault_type_has_its_closed_form_in_its_window_only(arm2dof, fault_type):
    spec = FaultSpec(fault_type, t=T0, duration=DUR, **CASES[fault_type])
    schedule = FaultSchedule(arm2dof, [[spec], [], [OTHER]], dt=DT, n_steps=N, seeds=SEEDS)
    tau, q, v = signals()
    out = apply(schedule, tau, q, v)

    exp = {
        "tau": tau.copy(),
        "q_meas": q.copy(),
        "v_meas": v.copy(),
        "ext": np.zeros_like(tau),
        "fric": np.zeros_like(tau),
        "labels": np.zeros(tau.shape, dtype=LABEL_DTYPE),
        "payload": np.zeros(tau.shape[:2]),
    }
    exp["tau"][100:, 2, 0] -= 3.0  # OTHER on row 2
    exp["labels"][100:, 2, 0] = fault_kind(FaultType.ACTUATOR_BIAS).code
    t = np.arange(N) * DT
    s = spec.size
    T = FaultType
    if fault_type == T.ACTUATOR_BIAS:
        exp["tau"][W, 0, J] += s  # tau = tau_cmd + size
    elif fault_type == T.LOSS_OF_EFFECTIVENESS:
        exp["tau"][W, 0, J] *= 1 - s  # tau = (1 - size) tau_cmd
    elif fault_type == T.ACTUATOR_STUCK:
        exp["tau"][W, 0, J] = tau[K0, 0, J]
    elif fault_type == T.ACTUATOR_SATURATION:
        assert np.abs(tau[W, 0, J]).max() > s  # the limit bites
        exp["tau"][W, 0, J] = np.clip(tau[W, 0, J], -s, s)
    elif fault_type == T.SENSOR_BIAS:
        exp["q_meas"][W, 0, J] += s
    elif fault_type == T.SENSOR_DRIFT:
        exp["q_meas"][W, 0, J] += s * (t[W] - T0)
    elif fault_type == T.SENSOR_FREEZE:
        exp["q_meas"][W, 0, J] = q[K0, 0, J]
    elif fault_type == T.SENSOR_NOISE:
        draws = reference_draws(SEEDS[0], 0, 0, K1 - K0, normal=True)
        exp["q_meas"][W, 0, J] += s * draws
    elif fault_type == T.SENSOR_DROPOUT:
        exp["q_meas"][W, 0, J] = np.nan
    elif fault_type == T.SENSOR_GAIN:
        exp["v_meas"][W, 0, J] *= 1 + s  # y = (1 + size) y, on the velocity channel
    elif fault_type == T.EXTERNAL_IMPULSE:
        i = np.arange(K1 - K0)
        exp["ext"][W, 0, J] = s * np.sin(np.pi * (i + 0.5) / (K1 - K0))
    elif fault_type == T.EXTERNAL_STEP:
        exp["ext"][W, 0, J] = s
    elif fault_type == T.EXTERNAL_SINE:
        exp["ext"][W, 0, J] = s * np.sin(2 * np.pi * 25.0 * (t[W] - T0) + 0.3)
    elif fault_type == T.COLLISION:
        force = s * np.array(DIRECTION) / np.linalg.norm(DIRECTION)
        for k in range(K0, K1):
            jac = point_jacobian_fd(arm2dof, q[k, 0], "forearm", POINT)
            exp["ext"][k, 0] = jac.T @ force  # tau_ext = J_p^T F
    elif fault_type == T.PAYLOAD:
        exp["payload"][W, 0] = s
    elif fault_type == T.FRICTION:
        vj = v[W, 0, J]
        exp["fric"][W, 0, J] = -(2.0 * vj + 1.5 * np.tanh(vj / FRICTION_EPSILON))
    joints = [0, 1] if fault_type in (T.COLLISION, T.PAYLOAD) else [J]
    for j in joints:
        exp["labels"][W, 0, j] = fault_kind(fault_type).code

    tol = 1e-7 if fault_type == T.COLLISION else 1e-12
    for name in exp:
        np.testing.assert_allclose(out[name], exp[name], rtol=0, atol=tol, err_msg=name)
    if fault_type == T.COLLISION:
        assert np.abs(exp["ext"][W, 0]).min() > 1.0  # a real torque on both joints
    # Labels as one offline series equal the per-step labels.
    np.testing.assert_array_equal(schedule.label_series(), out["labels"])


def test_impulse_integral_closed_form(arm2dof):
    spec = FaultSpec(FaultType.EXTERNAL_IMPULSE, t=0.1, duration=0.04, joint=1, size=25.0)
    schedule = FaultSchedule(arm2dof, [[spec]], dt=DT, n_steps=300)
    q = np.zeros((1, 2))
    ext = np.array([schedule.external(q, k)[0, 0] for k in range(300)])
    n = 40
    # sum_i s sin(pi (i + 1/2) / N) dt = s dt / sin(pi / (2 N))
    assert ext.sum() * DT == pytest.approx(25.0 * DT / np.sin(np.pi / (2 * n)), rel=1e-12)
    assert ext.sum() * DT == pytest.approx(2 * 25.0 * 0.04 / np.pi, rel=1e-3)
    assert ext.max() == pytest.approx(25.0, rel=1e-3)
    assert np.count_nonzero(ext) == n


def test_collision_matches_finite_differences_on_ur5():
    ur5 = Robot.load("ur5")
    rng = np.random.default_rng(3)
    q = rng.uniform(-2, 2, (4, 6))
    point, direction = (0.05, -0.02, 0.1), (0.3, -1.0, 0.4)
    spec = FaultSpec(
        FaultType.COLLISION, t=0.0, size=60.0, link="wrist_1_link", point=point, direction=direction
    )
    schedule = FaultSchedule(ur5, [[spec]] * 4, dt=DT, n_steps=10)
    tau = schedule.external(q, 3)
    force = 60.0 * np.array(direction) / np.linalg.norm(direction)
    for b in range(4):
        jac = point_jacobian_fd(ur5, q[b], "wrist_1_link", point)
        np.testing.assert_allclose(tau[b], jac.T @ force, rtol=0, atol=1e-6)
        assert tau[b, 4:] == pytest.approx([0.0, 0.0], abs=1e-12)  # wrist 2 and 3 do not carry it
    labels = schedule.labels(3)
    assert labels[0].tolist() == [fault_kind(FaultType.COLLISION).code] * 4 + [0, 0]
    assert schedule.faults[0][0].joint == 3  # the link's parent joint, wrist_1_joint


def test_noise_burst_std_and_channels(arm2dof):
    n = 20000
    spec = FaultSpec(FaultType.SENSOR_NOISE, t=0.0, joint=1, size=0.02, channel="both")
    schedule = FaultSchedule(arm2dof, [[spec]], dt=DT, n_steps=n, seeds=[4])
    zeros = np.zeros((1, 2))
    qm = np.empty(n)
    vm = np.empty(n)
    for k in range(n):
        y_q, y_v = schedule.sensor(zeros, zeros, k)
        qm[k], vm[k] = y_q[0, 0], y_v[0, 0]
        assert y_q[0, 1] == 0.0 and y_v[0, 1] == 0.0
    # std of the sample std is sigma / sqrt(2 n) = 0.5 %: 3 % is 6 of them
    assert np.std(qm) == pytest.approx(0.02, rel=0.03)
    assert np.std(vm) == pytest.approx(0.02, rel=0.03)
    assert abs(np.mean(qm)) < 6 * 0.02 / np.sqrt(n)
    assert abs(np.corrcoef(qm, vm)[0, 1]) < 6 / np.sqrt(n)  # independent streams
    np.testing.assert_array_equal(qm, 0.02 * reference_draws(4, 0, 0, n, normal=True))
    np.testing.assert_array_equal(vm, 0.02 * reference_draws(4, 0, 1, n, normal=True))


def test_intermittent_dropout_fraction(arm2dof):
    n = 20000
    spec = FaultSpec(FaultType.SENSOR_DROPOUT, t=0.0, joint=2, probability=0.25, seed=8)
    schedule = FaultSchedule(arm2dof, [[spec]], dt=DT, n_steps=n)
    ones = np.ones((1, 2))
    lost = np.array([np.isnan(schedule.sensor(ones, ones, k)[0][0, 1]) for k in range(n)])
    sigma = np.sqrt(0.25 * 0.75 / n)
    assert abs(lost.mean() - 0.25) < 4 * sigma
    np.testing.assert_array_equal(lost, reference_draws(8, 0, 0, n, normal=False) < 0.25)


def test_seeded_draws_depend_on_the_scenario_only(arm2dof):
    noise = FaultSpec(FaultType.SENSOR_NOISE, t=0.01, duration=0.05, joint=1, size=0.1)
    drop = FaultSpec(FaultType.SENSOR_DROPOUT, t=0.0, joint=2, probability=0.5)
    n = 150
    tau, q, v = signals(batch=4, n=n)

    def run(rows, seeds):
        sched = FaultSchedule(arm2dof, rows, dt=DT, n_steps=n, seeds=seeds)
        return apply(sched, tau[:, : len(rows)], q[:, : len(rows)], v[:, : len(rows)])

    alone = run([[noise, drop]], [7])
    batched = run([[OTHER], [noise, drop], [noise, drop], [noise]], [7, 7, 9, 7])
    # Row 1 is the same scenario as the lone run (seed 7) on other signals: same draws.
    d_alone = alone["q_meas"][:, 0] - q[:, 0]
    d_batch = batched["q_meas"][:, 1] - q[:, 1]
    np.testing.assert_array_equal(np.isnan(d_alone), np.isnan(d_batch))
    np.testing.assert_allclose(d_alone, d_batch, rtol=0, atol=1e-15)
    # Another seed draws other numbers; the same seed with another fault list at the same index
    # draws the same noise.
    d_other = batched["q_meas"][:, 2] - q[:, 2]
    assert not np.allclose(d_other[10:60, 0], d_batch[10:60, 0])
    d_same = batched["q_meas"][:, 3] - q[:, 3]
    np.testing.assert_allclose(d_same[:, 0], d_batch[:, 0], rtol=0, atol=1e-15)
    # A fault's own seed overrides the scenario's.
    own = FaultSpec(FaultType.SENSOR_NOISE, t=0.0, joint=1, size=0.1, seed=3)
    a = run([[own], [own]], [1, 2])
    d0, d1 = a["q_meas"][:, 0] - q[:, 0], a["q_meas"][:, 1] - q[:, 1]
    np.testing.assert_allclose(d0, d1, rtol=0, atol=1e-15)
    assert np.abs(d0[:, 0]).min() > 0


def test_faults_compose_on_one_joint_and_the_last_started_labels_it(arm2dof):
    faults = [
        FaultSpec(FaultType.LOSS_OF_EFFECTIVENESS, t=0.01, joint=1, size=0.5),
        FaultSpec(FaultType.ACTUATOR_BIAS, t=0.02, duration=0.02, joint=1, size=4.0),
        FaultSpec(FaultType.ACTUATOR_BIAS, t=0.03, duration=0.02, joint=1, size=1.0),
    ]
    schedule = FaultSchedule(arm2dof, [faults], dt=DT, n_steps=60)
    cmd = np.full((1, 2), 10.0)
    tau = np.array([schedule.actuator(cmd, k)[0, 0] for k in range(60)])
    labels = schedule.label_series()[:, 0, 0]
    assert tau[:10].tolist() == [10.0] * 10
    assert tau[10:20].tolist() == [5.0] * 10  # (1 - 0.5) 10
    assert tau[20:30].tolist() == [9.0] * 10  # + 4
    assert tau[30:40].tolist() == [10.0] * 10  # + 4 + 1
    assert tau[40:50].tolist() == [6.0] * 10  # + 1
    assert tau[50:].tolist() == [5.0] * 10
    code = {t: fault_kind(t).code for t in fault_types()}
    expected = [0] * 10 + [code[FaultType.LOSS_OF_EFFECTIVENESS]] * 10
    expected += [code[FaultType.ACTUATOR_BIAS]] * 30 + [code[FaultType.LOSS_OF_EFFECTIVENESS]] * 10
    assert labels.tolist() == expected


def test_stuck_torque_is_latched_at_onset_across_segments_until_reset(arm2dof):
    faults = [
        FaultSpec(FaultType.ACTUATOR_STUCK, t=0.005, duration=0.02, joint=2),
        FaultSpec(FaultType.EXTERNAL_STEP, t=0.01, joint=1, size=1.0),  # a new segment mid-window
        FaultSpec(FaultType.SENSOR_FREEZE, t=0.005, duration=0.02, joint=1, channel="velocity"),
    ]
    schedule = FaultSchedule(arm2dof, [faults], dt=DT, n_steps=40)
    held = []
    for k in range(40):
        cmd = np.array([[0.0, float(k)]])
        y = np.array([[0.0, 0.0]]), np.array([[float(-k), 0.0]])
        held.append((schedule.actuator(cmd, k)[0, 1], schedule.sensor(*y, k)[1][0, 0]))
    tau, vm = np.array(held).T
    assert tau.tolist() == list(range(5)) + [5.0] * 20 + list(range(25, 40))
    assert vm.tolist() == [-k for k in range(5)] + [-5.0] * 20 + [-k for k in range(25, 40)]
    schedule.reset()
    assert schedule.actuator(np.array([[0.0, 17.0]]), 17)[0, 1] == 17.0  # re-latched after reset


def test_out_arguments_write_in_place(arm2dof):
    faults = [
        FaultSpec(FaultType.ACTUATOR_BIAS, t=0.0, joint=1, size=2.0),
        FaultSpec(FaultType.SENSOR_BIAS, t=0.0, joint=2, size=0.5, channel="both"),
        FaultSpec(FaultType.EXTERNAL_STEP, t=0.0, joint=2, size=3.0),
    ]
    schedule = FaultSchedule(arm2dof, [faults, []], dt=DT, n_steps=5)
    tau = np.ones((2, 2))
    assert schedule.actuator(tau, 0, out=tau) is tau
    assert tau.tolist() == [[3.0, 1.0], [1.0, 1.0]]
    q, v = np.zeros((2, 2)), np.zeros((2, 2))
    qo, vo = schedule.sensor(q, v, 1, out=(q, v))
    assert qo is q and vo is v and q.tolist() == v.tolist() == [[0.0, 0.5], [0.0, 0.0]]
    ext = np.full((2, 2), 9.0)
    schedule.external(q, 2, out=ext)
    assert ext.tolist() == [[0.0, 3.0], [0.0, 0.0]]
    tau_in = np.ones((2, 2))
    schedule.actuator(tau_in, 3)
    assert tau_in.tolist() == [[1.0, 1.0], [1.0, 1.0]]  # inputs are not modified without out
    with pytest.raises(ValueError, match=r"step 5 is outside the run \[0, 5\)"):
        schedule.labels(5)


def test_payload_plant_is_the_stated_model_change(arm2dof):
    spec = FaultSpec(FaultType.PAYLOAD, t=0.02, duration=0.01, size=5.0)
    schedule = FaultSchedule(arm2dof, [[spec], []], dt=DT, n_steps=50)
    changes = schedule.plant_changes()
    assert changes.payload_steps == (20, 30)
    assert changes.payload_masses == (0.0, 5.0)
    plants = changes.plants(arm2dof)
    assert plants[0.0] is arm2dof
    true = plants[5.0]
    rng = np.random.default_rng(0)
    for q in rng.uniform(-1.5, 1.5, (5, 2)):
        c1, c12 = np.cos(q[0]), np.cos(q[0] + q[1])
        # g_true - g = m g0 J_p,z^T with the tip at l1 (cos q1, sin q1) + l2 (cos q12, sin q12)
        dg = 5.0 * 9.81 * np.array([0.5 * c1 + 0.3 * c12, 0.3 * c12])
        np.testing.assert_allclose(true.gravity(q) - arm2dof.gravity(q), dg, rtol=1e-9, atol=1e-9)
        jp = arm2dof.jacobian(q)[:3]
        np.testing.assert_allclose(
            true.mass_matrix(q) - arm2dof.mass_matrix(q), 5.0 * jp.T @ jp, rtol=0, atol=1e-10
        )
    assert payload_plant(arm2dof, 2.0).payload_kg == 2.0
    assert schedule.payload_kg(25).tolist() == [5.0, 0.0]
    assert schedule.payload_kg(30).tolist() == [0.0, 0.0]


def test_friction_closed_form_and_rows(arm2dof):
    spec = FaultSpec(FaultType.FRICTION, t=0.0, joint=1, coulomb=3.0, epsilon=0.05)
    schedule = FaultSchedule(arm2dof, [[], [spec]], dt=DT, n_steps=5)
    v = np.array([[0.2, 0.2], [0.2, -0.01]])
    tau = schedule.friction(v, 0)
    assert tau[0].tolist() == [0.0, 0.0] and tau[1, 1] == 0.0
    assert tau[1, 0] == pytest.approx(-3.0 * np.tanh(0.2 / 0.05), rel=1e-15)
    assert schedule.plant_changes().friction_rows == (1,)
    assert schedule.plant_changes().payload_steps == ()


def test_label_codes_and_classes():
    assert [fault_kind(t).code for t in fault_types()] == list(range(1, 17))
    assert all(fault_type_of_code(fault_kind(t).code) == t for t in fault_types())
    with pytest.raises(ValueError, match="label code 0 names no fault type; valid: 1..16"):
        fault_type_of_code(0)
    classes = [fault_kind(t).fault_class for t in fault_types()]
    assert (
        classes
        == [FaultClass.ACTUATOR] * 4
        + [FaultClass.SENSOR] * 6
        + [FaultClass.EXTERNAL] * 4
        + [FaultClass.MODEL_CHANGE] * 2
    )
    assert list(fault_types()) == [
        "actuator_bias",
        "loss_of_effectiveness",
        "actuator_stuck",
        "actuator_saturation",
        "sensor_bias",
        "sensor_drift",
        "sensor_freeze",
        "sensor_noise",
        "sensor_dropout",
        "sensor_gain",
        "external_impulse",
        "external_step",
        "external_sine",
        "collision",
        "payload",
        "friction",
    ]


def test_off_grid_onset_takes_the_next_step_and_the_exact_t0(arm2dof):
    spec = FaultSpec(FaultType.SENSOR_DRIFT, t=0.0105, duration=0.002, joint=1, size=2.0)
    schedule = FaultSchedule(arm2dof, [[spec]], dt=DT, n_steps=20)
    assert (schedule.faults[0][0].k_start, schedule.faults[0][0].k_end) == (11, 13)
    zeros = np.zeros((1, 2))
    drift = np.array([schedule.sensor(zeros, zeros, k)[0][0, 0] for k in range(20)])
    expected = np.zeros(20)
    expected[11:13] = 2.0 * (np.arange(11, 13) * DT - 0.0105)  # size (t - t0), t0 exact
    np.testing.assert_allclose(drift, expected, rtol=0, atol=1e-15)
    assert np.flatnonzero(schedule.label_series()[:, 0, 0]).tolist() == [11, 12]


def test_faults_sharing_a_cell_or_a_row_add_up(arm2dof):
    sine = {"type": "external_sine", "t": 0.0, "joint": 1, "size": 2.0, "frequency": 5.0}
    coll = {"type": "collision", "t": 0.0, "size": 10.0, "direction": [0, 0, -1]}
    noise = {"type": "sensor_noise", "t": 0.0, "joint": 2, "size": 0.1}
    pair = [sine, {**sine, "phase": 1.0}, coll, {**coll, "link": "upper_arm"}, noise, noise]
    singles = [[f] for f in pair]
    together = FaultSchedule(arm2dof, [pair], dt=DT, n_steps=50, seeds=[5])
    apart = FaultSchedule(arm2dof, singles, dt=DT, n_steps=50, seeds=[5] * 6)
    rng = np.random.default_rng(1)
    for k in (0, 17, 49):
        q = rng.uniform(-1, 1, (1, 2))
        ext = together.external(q, k)
        parts = apart.external(np.repeat(q, 6, axis=0), k)
        np.testing.assert_allclose(ext[0], parts.sum(axis=0), rtol=0, atol=1e-12)
    # Two noise faults on one joint: the sum of their two streams (fault indices 4 and 5).
    zeros = np.zeros((1, 2))
    y = np.array([together.sensor(zeros, zeros, k)[0][0, 1] for k in range(50)])
    streams = [reference_draws(5, i, 0, 50, normal=True) for i in (4, 5)]
    np.testing.assert_allclose(y, 0.1 * (streams[0] + streams[1]), rtol=0, atol=1e-15)
