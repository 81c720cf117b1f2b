"""The controller contract, the factory and its configuration, computed torque."""

from __future__ import annotations

import dataclasses
import pickle

import numpy as np
import pytest

from fdi._config import from_dict, to_dict
from fdi.control import (
    PID,
    AntiWindup,
    ComputedTorque,
    Controller,
    ControllerKind,
    ControllerSpec,
    DerivativeMode,
    FuzzyPID,
    InferenceMethod,
    load_rule_base,
    make_controller,
)
from fdi.errors import ConfigError
from fdi.robot import Robot

DT = 1e-3
KINDS = list(ControllerKind)


def _inputs(batch: int, seed: int = 0) -> tuple[np.ndarray, ...]:
    rng = np.random.default_rng(seed)
    q_ref = rng.uniform(-1, 1, (batch, 2))
    v_ref = rng.uniform(-0.5, 0.5, (batch, 2))
    a_ref = rng.uniform(-1, 1, (batch, 2))
    q_meas = q_ref + rng.uniform(-0.05, 0.05, (batch, 2))
    v_meas = v_ref + rng.uniform(-0.5, 0.5, (batch, 2))
    return q_ref, v_ref, a_ref, q_meas, v_meas


@pytest.mark.parametrize("kind", KINDS)
def test_contract_shapes_limits_and_batch_independence(
    arm2dof: Robot, kind: ControllerKind
) -> None:
    c = make_controller(kind, arm2dof, dt=DT)
    assert c.nv == 2 and c.dt == DT
    batch = 5
    c.reset(batch)
    steps = [_inputs(batch, seed) for seed in range(4)]
    outs, gains = [], []
    for x in steps:
        tau = c.step(*x)
        assert tau.shape == (batch, 2)
        assert np.all(np.abs(tau) <= arm2dof.effort_max)
        assert c.gains.shape == (batch, 2, 3)
        outs.append(tau.copy())
        gains.append(np.array(c.gains))
    # Row b of the batch is the run of scenario b alone.
    single = make_controller(kind, arm2dof, dt=DT)
    for b in (0, 3):
        single.reset(1)
        for k, x in enumerate(steps):
            tau = single.step(*(a[b : b + 1] for a in x))
            np.testing.assert_allclose(tau[0], outs[k][b], rtol=1e-12, atol=1e-12)
            np.testing.assert_allclose(single.gains[0], gains[k][b], rtol=1e-12)
    # reset() forgets the state.
    c.reset(batch)
    np.testing.assert_allclose(c.step(*steps[0]), outs[0], rtol=1e-12)


def test_factory_builds_each_kind(arm2dof: Robot) -> None:
    assert type(make_controller("pid", arm2dof, dt=DT)) is PID
    assert type(make_controller(ControllerKind.FUZZY_PID, arm2dof, dt=DT)) is FuzzyPID
    assert type(make_controller("computed_torque", arm2dof, dt=DT)) is ComputedTorque
    fz = make_controller(ControllerSpec(rules="seed7x9", e_range=0.1), arm2dof, dt=DT)
    assert isinstance(fz, FuzzyPID)
    assert fz.rule_base.name == "seed7x9"
    np.testing.assert_allclose(fz.e_range, 0.1)
    # Base gains: explicit > preset > pole placement.
    pid = make_controller("pid", arm2dof, dt=DT, kp=(1.0, 2.0), ki=(3.0, 4.0), kd=(5.0, 6.0))
    np.testing.assert_array_equal(pid.base_gains.as_array(), [[1, 3, 5], [2, 4, 6]])
    pid = make_controller("pid", arm2dof, dt=DT, gain_preset="arm2dof_payload20")
    assert pid.base_gains.kp[1] == pytest.approx(905.9)
    pid = make_controller("pid", arm2dof, dt=DT, bandwidth=10.0)
    m = np.diag(arm2dof.mass_matrix(np.zeros(2)))
    np.testing.assert_allclose(pid.base_gains.kp, 3 * m * 100.0)
    ct = make_controller("computed_torque", arm2dof, dt=DT, bandwidth=10.0)
    np.testing.assert_allclose(ct.gains[0], [[100.0, 0.0, 20.0]] * 2)


def test_config_errors(arm2dof: Robot) -> None:
    with pytest.raises(
        ConfigError,
        match=r"kind: unknown controller kind 'lqr'; valid: pid, fuzzy_pid, computed_torque",
    ):
        make_controller("lqr", arm2dof, dt=DT)
    with pytest.raises(
        ConfigError, match=r"rules: unknown rule base 'liu9x9'; shipped rule bases: liu7x7, seed7x9"
    ):
        ControllerSpec(rules="liu9x9")
    with pytest.raises(ConfigError, match=r"valid options: kind, rules, inference"):
        make_controller("pid", arm2dof, dt=DT, gain=3.0)
    with pytest.raises(ConfigError, match=r"kd: give kp, ki and kd together; missing kd, ki"):
        ControllerSpec(kp=(1.0, 2.0))
    with pytest.raises(ConfigError, match=r"kp: needs 2 values \(one per joint\), got 3"):
        make_controller("pid", arm2dof, dt=DT, kp=(1.0, 2.0, 3.0), ki=(1.0, 1, 1), kd=(1.0, 1, 1))
    with pytest.raises(ConfigError, match=r"bandwidth: must be a finite number > 0, got -1.0"):
        ControllerSpec(bandwidth=-1.0)
    with pytest.raises(ConfigError, match=r"gain_preset: give either gain_preset or kp/ki/kd"):
        ControllerSpec(gain_preset="arm2dof", kp=(1.0, 1), ki=(1.0, 1), kd=(1.0, 1))


def test_config_from_toml_table() -> None:
    table = {
        "kind": "pid",
        "rules": "seed7x9",
        "inference": "exact",
        "derivative": "measurement",
        "anti_windup": "none",
        "gravity_compensation": False,
        "bandwidth": 20,
    }
    cfg = from_dict(ControllerSpec, table, key="controller", source="s.toml")
    assert cfg.kind is ControllerKind.PID
    assert cfg.inference is InferenceMethod.EXACT
    assert cfg.derivative is DerivativeMode.MEASUREMENT
    assert cfg.anti_windup is AntiWindup.NONE
    assert cfg.bandwidth == 20.0
    assert from_dict(ControllerSpec, to_dict(cfg)) == cfg
    with pytest.raises(ConfigError, match=r"s\.toml: controller\.rule: unknown key 'rule'"):
        from_dict(ControllerSpec, {"rule": "liu7x7"}, key="controller", source="s.toml")
    with pytest.raises(ConfigError, match=r"controller\.rules: unknown rule base 'x'"):
        from_dict(ControllerSpec, {"rules": "x"}, key="controller", source="s.toml")
    defaults = ControllerSpec()
    assert defaults.kind is ControllerKind.FUZZY_PID and defaults.rules == "liu7x7"
    assert dataclasses.replace(defaults, kind=ControllerKind.PID).rules == "liu7x7"


# --- computed torque --------------------------------------------------------------------


def test_computed_torque_is_rnea(arm2dof: Robot) -> None:
    c = ComputedTorque(robot=arm2dof, omega=[20.0, 30.0], dt=DT)
    c.reset(6)
    q_ref, v_ref, a_ref, q, v = _inputs(6, seed=4)
    kp, kd = np.array([400.0, 900.0]), np.array([40.0, 60.0])
    a_cmd = a_ref + kp * (q_ref - q) + kd * (v_ref - v)
    expect = np.clip(arm2dof.inverse_dynamics(q, v, a_cmd), -arm2dof.effort_max, arm2dof.effort_max)
    np.testing.assert_allclose(c.step(q_ref, v_ref, a_ref, q, v), expect, rtol=1e-12)
    np.testing.assert_array_equal(c.gains[2], [[400.0, 0.0, 40.0], [900.0, 0.0, 60.0]])


def test_computed_torque_tracks_the_nominal_plant_exactly(arm2dof: Robot) -> None:
    # Reference: a smooth acceleration, integrated by the plant's own scheme (semi-implicit
    # Euler) from the plant's initial state. On the nominal plant a = a_cmd = a_ref, so the
    # error stays zero up to rounding; a PID on the same run does not.
    n = 500
    t = np.arange(n) * DT
    a_ref = np.stack([2.0 * np.sin(3 * t), -1.5 * np.cos(2 * t)], axis=1)
    q_ref, v_ref = np.zeros((n, 2)), np.zeros((n, 2))
    q_ref[0], v_ref[0] = [0.3, -0.4], [0.1, 0.2]
    for k in range(n - 1):
        v_ref[k + 1] = v_ref[k] + DT * a_ref[k]
        q_ref[k + 1] = q_ref[k] + DT * v_ref[k + 1]
    errors = {}
    for kind in (ControllerKind.COMPUTED_TORQUE, ControllerKind.PID):
        c = make_controller(kind, arm2dof, dt=DT)
        c.reset(1)
        q, v = q_ref[:1].copy(), v_ref[:1].copy()
        err = 0.0
        for k in range(n - 1):
            tau = c.step(q_ref[k : k + 1], v_ref[k : k + 1], a_ref[k : k + 1], q, v)
            a = arm2dof.forward_dynamics(q[0], v[0], tau[0])
            v = v + DT * a
            q = q + DT * v
            err = max(err, float(np.abs(q[0] - q_ref[k + 1]).max()))
        errors[kind] = err
    assert errors[ControllerKind.COMPUTED_TORQUE] < 1e-10
    assert errors[ControllerKind.PID] > 1e-5


def test_computed_torque_of_one_state(arm2dof: Robot) -> None:
    # One state (nv,) in, one torque (nv,) out: the same numbers as a batch of one.
    c = ComputedTorque(robot=arm2dof, omega=[20.0, 30.0], dt=DT)
    x = _inputs(1, seed=5)
    tau = c.step(*(a[0] for a in x))
    assert tau.shape == (2,)
    np.testing.assert_array_equal(tau, c.step(*x)[0])


def test_computed_torque_validation(arm2dof: Robot) -> None:
    with pytest.raises(ValueError, match="omega must be one value or 2 values > 0"):
        ComputedTorque(robot=arm2dof, omega=[1.0, 2.0, 3.0], dt=DT)
    with pytest.raises(ValueError, match="dt must be > 0"):
        ComputedTorque(robot=arm2dof, omega=10.0, dt=-1.0)


# --- small-batch and numpy paths ---------------------------------------------------------


def _law_cases() -> list[tuple[str, dict[str, object]]]:
    cases: list[tuple[str, dict[str, object]]] = []
    for kind in ("pid", "fuzzy_pid"):
        for grav, ff in ((False, False), (True, False), (True, True)):
            for mode in DerivativeMode:
                for aw in AntiWindup:
                    opts = dict(
                        gravity_compensation=grav, feedforward=ff, derivative=mode, anti_windup=aw
                    )
                    cases.append((kind, opts))
    cases.append(("fuzzy_pid", dict(rules="seed7x9", e_range=0.02, ec_range=0.3)))
    return cases


def _clamped_fuzzy(robot: Robot) -> FuzzyPID:
    # Increments large enough for the gain bounds to act.
    rb = load_rule_base("liu7x7")
    rb = dataclasses.replace(
        rb, kp=dataclasses.replace(rb.kp, scale=0.6), kd=dataclasses.replace(rb.kd, scale=0.6)
    )
    gains = ControllerSpec().base_gains(robot, dt=DT)
    return FuzzyPID(robot=robot, gains=gains, dt=DT, rule_base=rb, effort_max=[500.0, 200.0])


def _run(c: Controller, batch: int, steps: int = 40) -> tuple[np.ndarray, ...]:
    rng = np.random.default_rng(batch)
    taus, gains = [], []
    for k in range(steps):
        scale = (1e-3, 0.05, 0.3, 2.0)[k % 4]  # from the universe centre to saturation
        q_ref = rng.uniform(-1, 1, (batch, 2))
        v_ref = rng.uniform(-0.5, 0.5, (batch, 2))
        a_ref = rng.uniform(-1, 1, (batch, 2))
        q = q_ref + rng.uniform(-scale, scale, (batch, 2))
        v = v_ref + rng.uniform(-10 * scale, 10 * scale, (batch, 2))
        if k == 5:
            q[0, 0], v[0, 1] = q_ref[0, 0], v_ref[0, 1]  # exact zeros
        taus.append(c.step(q_ref, v_ref, a_ref, q, v))
        gains.append(np.array(c.gains))
    return np.array(taus), np.array(gains), c.integral


@pytest.mark.parametrize("batch", [1, 4])
@pytest.mark.parametrize(("kind", "opts"), [*_law_cases(), ("clamped", {})])
def test_small_batch_path_is_the_numpy_path_bit_for_bit(
    arm2dof: Robot, kind: str, opts: dict[str, object], batch: int
) -> None:
    # A batch of at most SMALL_BATCH joint values runs on Python floats; the same
    # controller forced onto its numpy path must give the very same bits.
    runs = []
    for small in (True, False):
        c = (
            _clamped_fuzzy(arm2dof)
            if kind == "clamped"
            else make_controller(kind, arm2dof, dt=DT, **opts)
        )
        c.reset(batch)
        assert c._small
        c._small = small
        runs.append(_run(c, batch))
    for got, ref in zip(*runs, strict=True):
        assert got.tobytes() == ref.tobytes()
    if isinstance(c, FuzzyPID):  # the schedule acted, and for "clamped" the bounds too
        gains = runs[0][1]
        assert np.unique(gains[:, 0, 0, 0]).size > 10
        lo, hi = c.gain_bounds
        at_bound = ((gains == lo) | (gains == hi)).any()
        assert at_bound == (kind == "clamped")


@pytest.mark.parametrize("batch", [1, 16])  # the small-batch and the numpy path
@pytest.mark.parametrize("kind", ["pid", "fuzzy_pid"])
def test_nan_error_stays_in_its_joint(arm2dof: Robot, kind: str, batch: int) -> None:
    c = make_controller(kind, arm2dof, dt=DT, gravity_compensation=False)
    c.reset(batch)
    q_ref, v_ref, a_ref, q, v = _inputs(batch, seed=3)
    q[0, 1] = np.nan
    with np.errstate(invalid="ignore"):
        tau = c.step(q_ref, v_ref, a_ref, q, v)
    assert np.isnan(tau[0, 1]) and np.isfinite(np.delete(tau.ravel(), 1)).all()
    gains = c.gains.reshape(-1, 3)
    if kind == "fuzzy_pid":
        assert np.isnan(gains[1]).all()
    assert np.isfinite(np.delete(gains, 1, axis=0)).all()


@pytest.mark.parametrize("batch", [3, 16])
@pytest.mark.parametrize("kind", KINDS)
def test_pickled_controller_carries_on(arm2dof: Robot, kind: ControllerKind, batch: int) -> None:
    # No gravity compensation: the batched model calls set up a worker pool that does not pickle.
    opts = {} if kind is ControllerKind.COMPUTED_TORQUE else {"gravity_compensation": False}
    model = Robot.load("arm2dof")
    c = make_controller(kind, model, dt=DT, **opts)
    c.reset(batch)
    if kind is ControllerKind.COMPUTED_TORQUE and batch > 1:
        steps = []  # its batched RNEA call sets up the pool: pickle it fresh
    else:
        steps = [_inputs(batch, seed) for seed in range(3)]
    for x in steps:
        c.step(*x)
    copy = pickle.loads(pickle.dumps(c))
    np.testing.assert_array_equal(copy.gains, c.gains)
    for seed in range(3, 6):
        x = _inputs(batch, seed)
        np.testing.assert_array_equal(copy.step(*x), c.step(*x))
        np.testing.assert_array_equal(copy.gains, c.gains)
    if isinstance(c, PID):
        np.testing.assert_array_equal(copy.integral, c.integral)


@pytest.mark.parametrize("batch", [1, 16])
@pytest.mark.parametrize("kind", KINDS)
def test_outputs_are_fresh_and_inputs_may_be_any_array_like(
    arm2dof: Robot, kind: ControllerKind, batch: int
) -> None:
    c, ref = make_controller(kind, arm2dof, dt=DT), make_controller(kind, arm2dof, dt=DT)
    c.reset(batch)
    ref.reset(batch)
    x0, x1 = _inputs(batch, 0), _inputs(batch, 1)
    tau0 = c.step(*x0)
    kept = tau0.copy()
    gains_view = c.gains
    with pytest.raises(ValueError):
        gains_view[0, 0, 0] = 1.0
    tau1 = c.step(*x1)
    np.testing.assert_array_equal(tau0, kept)  # a new array each step
    assert tau1 is not tau0
    # Nested lists and Fortran-ordered arrays give the results of C-ordered float64 arrays
    # (to rounding: the model may evaluate them with another of its kernels).
    for convert in (lambda a: a.tolist(), np.asfortranarray):
        ref.reset(batch)
        ref.step(*x0)
        np.testing.assert_allclose(ref.step(*map(convert, x1)), tau1, rtol=1e-13, atol=1e-12)
        np.testing.assert_allclose(ref.gains, c.gains, rtol=1e-13)
