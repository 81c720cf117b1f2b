"""Fault-tolerant control: the gain-scale hook, the tolerance law and its effect in the loop."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

import fdi
from fdi.control import PID, FuzzyPID, PIDConfig, PIDGains
from fdi.control.rulebase import load_rule_base
from fdi.errors import ConfigError
from fdi.faults import FaultSpec, FaultType
from fdi.monitor.spec import ToleranceSpec
from fdi.monitor.tolerance import NOISE_MARGIN, FaultTolerance
from fdi.robot import Robot

DT = 1e-3
GAINS = PIDGains.from_values(kp=[1000.0, 300.0], ki=[4000.0, 1500.0], kd=[50.0, 9.0])

# A 1.5 s run of arm2dof-nominal with a 5 % actuator bias on joint 1 at 0.8 s for 0.5 s
# (14.3 N m), tolerance off: the last state and command of the loop as it was before the
# tolerance hooks existed, and of the same run without the fault. They are compared to
# round-off (a relative 1e-9): numpy's AVX-512 kernels round some functions differently in
# the last bit, and the closed loop carries that into its state (the bit-for-bit record of
# the loop is tests/data/fingerprints.json, computed with those kernels off).
REF_FAULT = FaultSpec(type=FaultType.ACTUATOR_BIAS, joint=1, t=0.8, duration=0.5, size=14.3)
REF_Q = ("0x1.fdfa94bf7570cp-2", "-0x1.859f66f780df7p-1")
REF_TAU = ("0x1.b61371e40ff8dp+4", "0x1.016af13a131bap+1")
REF_Q_FREE = ("0x1.ff2127e75eb38p-2", "-0x1.85b835bcdd541p-1")


def _with(s: fdi.Scenario, name: str, tol: ToleranceSpec, *faults: FaultSpec) -> fdi.Scenario:
    return s.replace(
        name=name, faults=faults, diagnosis=dataclasses.replace(s.diagnosis, tolerance=tol)
    )


def _states(rng: np.random.Generator, b: int) -> tuple[np.ndarray, ...]:
    q_ref, v_ref = rng.uniform(-1, 1, (b, 2)), rng.uniform(-1, 1, (b, 2))
    q = q_ref - rng.uniform(-0.06, 0.06, (b, 2))
    v = v_ref - rng.uniform(-0.6, 0.6, (b, 2))
    return q_ref, v_ref, np.zeros((b, 2)), q, v


# -- the controller hook -----------------------------------------------------------------------


def test_gain_scale_is_the_pid_law_with_scaled_kp_ki(arm2dof: Robot) -> None:
    beta = np.array([[2.0, 1.0], [1.5, 3.0]])
    opts = PIDConfig(gravity_compensation=False)
    c = PID(robot=arm2dof, gains=GAINS, dt=DT, config=opts)
    c.reset(2)
    c.set_gain_scale(beta)
    x = _states(np.random.default_rng(1), 2)
    e, ec = x[0] - x[3], x[1] - x[4]
    # tau = β Kp e + β Ki e dt + Kd ec
    expected = beta * GAINS.kp * e + beta * GAINS.ki * e * DT + GAINS.kd * ec
    np.testing.assert_allclose(c.step(*x), expected, rtol=1e-12)
    np.testing.assert_allclose(c.gains[..., 0], beta * GAINS.kp, rtol=0)
    np.testing.assert_allclose(c.gains[..., 2], np.broadcast_to(GAINS.kd, (2, 2)), rtol=0)
    # None restores the base gains and the unscaled law.
    c.set_gain_scale(None)
    assert c.gain_scale is None
    np.testing.assert_array_equal(c.gains, np.broadcast_to(GAINS.as_array(), (2, 2, 3)))


def test_fuzzy_gain_scale_small_and_numpy_paths_agree_bitwise(arm2dof: Robot) -> None:
    rb = load_rule_base("liu7x7")
    x = _states(np.random.default_rng(2), 5)  # 10 joint values: the numpy path
    beta = np.linspace(1.0, 2.0, 10).reshape(5, 2)
    big = FuzzyPID(robot=arm2dof, gains=GAINS, dt=DT, rule_base=rb)
    big.reset(5)
    big.set_gain_scale(beta)
    plain = FuzzyPID(robot=arm2dof, gains=GAINS, dt=DT, rule_base=rb)
    plain.reset(5)
    for _ in range(3):
        tau_big = big.step(*x)
        plain.step(*x)
    # K within β [K_min, K_max]: Kp and Ki are the unscaled schedule times β, Kd unchanged.
    np.testing.assert_allclose(big.gains[..., :2], plain.gains[..., :2] * beta[..., None])
    np.testing.assert_array_equal(big.gains[..., 2], plain.gains[..., 2])
    for b in range(5):
        one = FuzzyPID(robot=arm2dof, gains=GAINS, dt=DT, rule_base=rb)
        one.reset(1)  # 2 joint values: the small-batch path
        one.set_gain_scale(beta[b : b + 1])
        row = tuple(a[b : b + 1] for a in x)
        for _ in range(3):
            tau_one = one.step(*row)
        np.testing.assert_array_equal(tau_one, tau_big[b : b + 1])
        np.testing.assert_array_equal(one.gains, big.gains[b : b + 1])


def test_unit_gain_scale_changes_no_bit(arm2dof: Robot) -> None:
    rb = load_rule_base("liu7x7")
    x = _states(np.random.default_rng(3), 1)
    a = FuzzyPID(robot=arm2dof, gains=GAINS, dt=DT, rule_base=rb)
    b = FuzzyPID(robot=arm2dof, gains=GAINS, dt=DT, rule_base=rb)
    b.set_gain_scale(np.ones((1, 2)))
    for _ in range(5):
        np.testing.assert_array_equal(a.step(*x), b.step(*x))


def test_gain_scale_rejects_bad_values(arm2dof: Robot) -> None:
    c = PID(robot=arm2dof, gains=GAINS, dt=DT)
    c.reset(2)
    with pytest.raises(ValueError, match=r"broadcast to \(batch, nv\) = \(2, 2\)"):
        c.set_gain_scale(np.ones(3))
    with pytest.raises(ValueError, match="finite and > 0"):
        c.set_gain_scale([[1.0, 0.0], [1.0, 1.0]])


# -- the tolerance law -------------------------------------------------------------------------


def test_tolerance_law_closed_form() -> None:
    tau_max = np.array([200.0, 50.0])
    specs = [
        ToleranceSpec(adapt=True, compensate=True, gain_boost=3.0, full_boost_at=0.1),
        ToleranceSpec(adapt=True, gain_boost=2.0, full_boost_at=0.2),
    ]
    tol = FaultTolerance(specs, tau_max)
    d_hat = np.array([[-12.0, 4.0], [30.0, -20.0]])
    d_std = np.array([[1.0, 0.5], [2.0, 1.0]])
    nothing = np.zeros((2, 2), dtype=bool)
    assert not tol.update(nothing, d_hat, d_std)  # nothing acts before a diagnosis
    np.testing.assert_array_equal(tol.gain_scale, 1.0)
    np.testing.assert_array_equal(tol.compensation, 0.0)
    diagnosed = np.array([[True, False], [True, True]])
    assert tol.update(diagnosed, d_hat, d_std)
    # σ = clip((|d̂| - 3 σ_d) / (f τ_max), 0, 1) ; β = 1 + (boost - 1) σ
    sigma = np.clip((np.abs(d_hat) - NOISE_MARGIN * d_std) / ([[0.1], [0.2]] * tau_max), 0, 1)
    beta = 1 + np.array([[2.0], [1.0]]) * sigma
    expected = np.where(diagnosed, beta, 1.0)
    np.testing.assert_allclose(tol.gain_scale, expected, rtol=1e-14)
    assert tol.gain_scale[0, 0] == pytest.approx(1 + 2 * 9 / 20)
    assert tol.gain_scale[1, 1] == 2.0  # (20 - 3) / 10 > 1: full boost
    # Only the compensating row subtracts d̂, on its diagnosed joint.
    np.testing.assert_array_equal(tol.compensation, [[-12.0, 0.0], [0.0, 0.0]])


@pytest.mark.parametrize(
    ("kwargs", "key"),
    [
        ({"gain_boost": 0.5}, "gain_boost"),
        ({"full_boost_at": 0.0}, "full_boost_at"),
        ({"full_boost_at": 1.5}, "full_boost_at"),
        ({"adapt": 1}, "adapt"),
    ],
)
def test_tolerance_spec_rejects_bad_values(kwargs: dict[str, object], key: str) -> None:
    with pytest.raises(ConfigError, match=key) as info:
        ToleranceSpec(**kwargs)  # type: ignore[arg-type]
    assert info.value.key == key


def test_adapt_needs_a_pid_controller() -> None:
    base = fdi.Scenario.load("arm2dof-nominal").ideal().replace(duration=0.3)
    ct = dataclasses.replace(base.controller, kind=fdi.control.ControllerKind.COMPUTED_TORQUE)
    s = _with(base.replace(controller=ct), "ct-adapt", ToleranceSpec(adapt=True))
    with pytest.raises(ConfigError, match="adapt needs a PID or fuzzy PID") as info:
        fdi.simulate([s])
    assert info.value.key == "diagnosis.tolerance.adapt"


# -- in the loop -------------------------------------------------------------------------------


def test_no_tolerance_is_the_loop_as_it_was() -> None:
    base = fdi.Scenario.load("arm2dof-nominal").ideal().replace(duration=1.5)
    runs = fdi.simulate(
        [
            _with(base, "off", ToleranceSpec(), REF_FAULT),
            base.replace(name="free"),
            # Tolerance on, but nothing diagnosed: nothing may change.
            _with(base, "free-both", ToleranceSpec(adapt=True, compensate=True)),
        ]
    )
    off, free, free_both = runs
    for got, want in ((off.q[-1], REF_Q), (off.tau_cmd[-1], REF_TAU), (free.q[-1], REF_Q_FREE)):
        np.testing.assert_allclose(got, [float.fromhex(x) for x in want], rtol=1e-9, atol=0)
    for name in ("q", "v", "tau_cmd", "tau_applied", "gains"):
        np.testing.assert_array_equal(getattr(free_both, name), getattr(free, name))


def test_tolerance_lowers_the_post_fault_error_of_a_diagnosed_actuator_bias() -> None:
    # 20 % of joint 1's effort limit from 0.8 s for 0.7 s in a 1.6 s run.
    base = fdi.Scenario.load("arm2dof-nominal").ideal().replace(duration=1.6)
    # a bias from 0.8 s: the plain residual (the shipped adaptation's detectors watch
    # from 1 s on)
    base = base.replace(diagnosis=base.diagnosis.plain())
    fault = FaultSpec(type=FaultType.ACTUATOR_BIAS, joint=1, t=0.8, duration=0.7, size=57.24)
    modes = {
        "none": ToleranceSpec(),
        "adapt": ToleranceSpec(adapt=True),
        "compensate": ToleranceSpec(compensate=True),
        "both": ToleranceSpec(adapt=True, compensate=True),
    }
    runs = {r.name: r for r in fdi.simulate([_with(base, m, t, fault) for m, t in modes.items()])}
    rmse = {}
    for name, run in runs.items():
        d = run.metrics["diagnosis"][0]
        # Either class triggers the tolerance (a constant joint torque ties them).
        assert d["isolated_joint"] == "shoulder" and d["isolated_class"] in ("actuator", "external")
        isolated = next(e.time for e in run.events if e.kind == "isolation")
        after = (run.t >= isolated) & (run.t < 1.5)
        err = np.linalg.norm(run.ee_error[after], axis=1)
        rmse[name] = float(np.sqrt(np.mean(err**2)))
        # Before the isolation every mode is the same run.
        before = run.t < isolated
        np.testing.assert_array_equal(run.q[before], runs["none"].q[before])
    assert rmse["adapt"] < 0.8 * rmse["none"]
    assert rmse["compensate"] < 0.9 * rmse["none"]
    assert rmse["both"] < min(rmse["adapt"], rmse["compensate"])
    # The run metric's settled window [t0 + 0.5 s, t1) agrees for compensation.
    after_m = {n: r.metrics["diagnosis"][0]["rmse_after_m"] for n, r in runs.items()}
    assert after_m["compensate"] < after_m["none"]
    # The momentum residual is fed the compensated command: it still shows the bias.
    j = runs["none"].t >= 1.0
    for name in ("adapt", "compensate", "both"):
        r = runs[name].residual[j & (runs[name].t < 1.5), 0].mean()
        assert r == pytest.approx(57.24, rel=0.05)
