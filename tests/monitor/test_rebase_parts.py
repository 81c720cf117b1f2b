"""The re-basing's payload-change rules, on hand-made isolations and windows."""

from __future__ import annotations

import numpy as np
import pytest

from fdi.faults import FaultClass
from fdi.isolate.isolator import Isolation
from fdi.monitor.rebase import Rebaser
from fdi.robot import Robot

DT = 1e-3


@pytest.fixture(scope="module")
def arm() -> Robot:
    return Robot.load("arm2dof")


def _carrying(arm: Robot, kg: float) -> Rebaser:
    rb = Rebaser(arm, dt=DT, kdt=0.1, batch=2)
    rb.add(0, 0, kg, np.zeros(arm.nv))  # row 0 carries kg, row 1 nothing
    return rb


def _external(dm: float, rho_m: float, rho_f: float, angle: float = 2.8) -> Isolation:
    feats = dict(
        payload_kg=dm, payload_fit_residual=rho_m, force_fit_residual=rho_f,
        force_angle_to_gravity=angle,
    )  # fmt: skip
    scores = {c: 0.25 for c in FaultClass}
    return Isolation(2, FaultClass.EXTERNAL, 0.9, scores, "tool force", feats)


def test_a_release_of_the_carried_payload_is_a_payload_change(arm) -> None:
    rb = _carrying(arm, 0.5)
    # dm = -0.54 kg, fit residual 0.068 against the tool force's 0.064 (within 0.1)
    got = rb.payload_change(0, _external(-0.54, 0.068, 0.064))
    assert (got.fault_class, got.joint) == (FaultClass.MODEL_CHANGE, 0)
    assert got.confidence == pytest.approx(1.0 - 0.068 / 0.3)  # 1 - rho_m / fit_tolerance
    assert sum(got.scores.values()) == pytest.approx(1.0)
    # not carrying anything, more than 1.5 x what is carried, a mass added, a poor fit,
    # or a tool force that fits better by more than 0.1 and is not upwards: unchanged
    for row, iso in [
        (1, _external(-0.54, 0.068, 0.064)),
        (0, _external(-0.76, 0.068, 0.064)),
        (0, _external(+0.2, 0.068, 0.064)),
        (0, _external(-0.5, 0.31, 0.3)),
        (0, _external(-0.5, 0.2, 0.05, angle=2.0)),
    ]:
        assert rb.payload_change(row, iso) is iso
    # the same fit, the force upwards within 15 deg of -g0: a release
    upwards = rb.payload_change(0, _external(-0.5, 0.2, 0.05, angle=np.pi - 0.2))
    assert upwards.fault_class is FaultClass.MODEL_CHANGE


def test_a_window_a_release_fits_re_bases_on_the_whole_payload(arm) -> None:
    rb = _carrying(arm, 0.5)
    # a static arm whose residual is -0.48 kg's gravity torque from the window's start,
    # filtered as the observer filters it: r_k = dm J^T g0 (1 - (1 - K dt)^k)
    n, q = 200, np.array([0.3, -0.6])
    jac = arm.jacobian(q)[:3]
    g0 = np.array(arm.model.gravity.linear)
    rise = 1.0 - (1.0 - 0.1) ** np.arange(n)
    residual = -0.48 * rise[:, None] * (jac.T @ g0)[None, :]
    qs, vs = np.tile(q, (n, 1)), np.zeros((n, 2))
    # isolated as an external torque on joint 2: the window says a release, within
    # 25 % of the 0.5 kg carried, so all of it
    got = rb.decide(0, FaultClass.EXTERNAL, 2, qs, vs, residual, np.zeros((50, 2)))
    assert got is not None and got[:3] == (FaultClass.MODEL_CHANGE, 0, -0.5)
    # on a row carrying nothing it stays the one-joint torque: the mean of the window's
    # second half on joint 2
    b = float(np.mean(residual[n // 2 :, 1]))
    got = rb.decide(1, FaultClass.EXTERNAL, 2, qs, vs, residual, np.zeros((50, 2)))
    assert got is not None and got[:2] == (FaultClass.EXTERNAL, 2)
    assert got[2] == pytest.approx(b)
    # a payload isolated on the carrying row: dm -0.48 is the whole 0.5 kg released;
    # -0.3 kg is not (|0.5 - 0.3| > 0.25 x 0.5) and is kept as fitted
    got = rb.decide(0, FaultClass.MODEL_CHANGE, 0, qs, vs, residual, None)
    assert got is not None and got[:3] == (FaultClass.MODEL_CHANGE, 0, -0.5)
    part = residual * (0.3 / 0.48)
    got = rb.decide(0, FaultClass.MODEL_CHANGE, 0, qs, vs, part, None)
    assert got is not None and got[2] == pytest.approx(-0.3, abs=1e-6)


def test_a_fault_that_ended_within_the_window_is_not_re_based_on(arm) -> None:
    rb = Rebaser(arm, dt=DT, kdt=0.1, batch=1)
    n, q = 200, np.array([0.3, -0.6])
    qs, vs = np.tile(q, (n, 1)), np.zeros((n, 2))
    k = np.arange(n)
    rise = 1.0 - (1.0 - 0.1) ** k  # r_k of a step from the window's start, filtered
    # a 4 N·m external torque on joint 2 that lasts: re-based on, the second half's mean
    lasting = np.zeros((n, 2))
    lasting[:, 1] = 4.0 * rise
    got = rb.decide(0, FaultClass.EXTERNAL, 2, qs, vs, lasting, None)
    assert got is not None and got[:2] == (FaultClass.EXTERNAL, 2)
    assert got[2] == pytest.approx(float(np.mean(lasting[n // 2 :, 1])))
    # the same torque gone at k = 120 (a collision): the second half's mean is 1.16 N·m,
    # the last quarter's (k >= 150: 4 x 0.9^(k - 119)) 0.030 N·m, a share of 0.026 < 0.5:
    # no re-base
    ended = lasting.copy()
    ended[120:, 1] = 4.0 * rise[119] * 0.9 ** (k[120:] - 119)
    assert rb.decide(0, FaultClass.EXTERNAL, 2, qs, vs, ended, None) is None
    # one that halves at k = 120: the last quarter's 2.015 N·m is 0.78 of the estimate's
    # 2.58, kept
    halved = lasting.copy()
    halved[120:, 1] = 2.0 + (4.0 * rise[119] - 2.0) * 0.9 ** (k[120:] - 119)
    got = rb.decide(0, FaultClass.EXTERNAL, 2, qs, vs, halved, None)
    assert got is not None and got[2] == pytest.approx(float(np.mean(halved[n // 2 :, 1])))
    # a 0.5 kg payload's gravity torque that lasts, and one that ended at k = 100
    jac = arm.jacobian(q)[:3]
    g0 = np.array(arm.model.gravity.linear)
    pay = 0.5 * rise[:, None] * (jac.T @ g0)[None, :]
    got = rb.decide(0, FaultClass.MODEL_CHANGE, 0, qs, vs, pay, None)
    assert got is not None and got[2] == pytest.approx(0.5, rel=0.05)
    gone = pay.copy()
    gone[100:] = pay[99] * 0.9 ** (k[100:, None] - 99)
    assert rb.decide(0, FaultClass.MODEL_CHANGE, 0, qs, vs, gone, None) is None
    assert not rb.any  # decide estimates; only add changes the model


def test_a_pick_up_isolated_as_a_one_joint_torque_re_bases_on_the_payload(arm) -> None:
    rb = Rebaser(arm, dt=DT, kdt=0.1, batch=1)  # carrying nothing
    # a static arm whose residual is +0.5 kg's gravity torque from the window's start,
    # filtered as the observer filters it: r_k = dm J^T g0 (1 - (1 - K dt)^k)
    n, q = 200, np.array([0.3, -0.6])
    jac = arm.jacobian(q)[:3]
    g0 = np.array(arm.model.gravity.linear)
    rise = 1.0 - (1.0 - 0.1) ** np.arange(n)
    tau = jac.T @ g0  # N·m per kg, on both joints
    assert np.all(np.abs(tau) > 0.5)
    residual = 0.5 * rise[:, None] * tau[None, :]
    qs, vs = np.tile(q, (n, 1)), np.zeros((n, 2))
    # isolated as an external torque on joint 2: the payload fits the window (both
    # joints) and the one-joint torque leaves joint 1 unexplained, so the payload
    got = rb.decide(0, FaultClass.EXTERNAL, 2, qs, vs, residual, np.zeros((50, 2)))
    assert got is not None and got[:2] == (FaultClass.MODEL_CHANGE, 0)
    assert got[2] == pytest.approx(0.5, rel=1e-6)
    # a torque on joint 2 alone, of the payload's size there: stays the one-joint torque
    alone = residual.copy()
    alone[:, 0] = 0.0
    got = rb.decide(0, FaultClass.EXTERNAL, 2, qs, vs, alone, np.zeros((50, 2)))
    assert got is not None and got[:2] == (FaultClass.EXTERNAL, 2)
    assert got[2] == pytest.approx(float(np.mean(alone[n // 2 :, 1])))


def _friction_window(n: int, b_v: float, b_c: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The elbow at ``v = 0.6 sin(2 pi 1.5 t)`` rad/s from t = 0.05 s, its friction's residual.

    ``tau_f = -(b_v v + b_c tanh(v / 0.01))`` (fdi.faults.friction_torque), filtered as the
    observer filters it from the window's start: ``r_k = r_{k-1} + K dt (tau_{k-1} - r_{k-1})``.
    """
    t = 0.05 + DT * np.arange(n)
    v = np.zeros((n, 2))
    v[:, 0] = 0.3
    v[:, 1] = 0.6 * np.sin(2 * np.pi * 1.5 * t)
    tau = -(b_v * v[:, 1] + b_c * np.tanh(v[:, 1] / 0.01))
    r = np.zeros((n, 2))
    for k in range(1, n):
        r[k, 1] = r[k - 1, 1] + 0.1 * (tau[k - 1] - r[k - 1, 1])
    q = np.tile(np.array([0.3, -0.6]), (n, 1))
    return q, v, r


def test_a_friction_change_is_re_based_on_in_the_friction_form(arm) -> None:
    rb = Rebaser(arm, dt=DT, kdt=0.1, batch=1)
    # 2 N·m·s/rad viscous and 0.5 N·m Coulomb on the elbow: the window's fit gives both
    q, v, r = _friction_window(200, 2.0, 0.5)
    got = rb.decide(0, FaultClass.MODEL_CHANGE, 2, q, v, r, None)
    assert got is not None and got[:2] == (FaultClass.MODEL_CHANGE, 2)
    assert got.size == pytest.approx(2.0, abs=1e-6)
    assert got.coulomb == pytest.approx(0.5, abs=1e-6)
    assert got.unit == "N·m·s/rad"
    # at rest (|v| < 10 eps = 0.1 rad/s) nothing is fitted
    assert rb.decide(0, FaultClass.MODEL_CHANGE, 2, q, 0.05 * v, r, None) is None


def test_a_re_based_friction_cancels_its_residual_as_the_motion_goes_on(arm) -> None:
    # the same friction over 1.2 s, re-based at 0.2 s: the correction follows b_v v + b_c
    # tanh(v / eps) through the velocity's reversals (t = 1/3, 2/3 and 1 s) to 1e-9 N·m;
    # the constant a one-joint torque's re-base takes (the window's second half's mean,
    # v from 0.43 to 0.6 rad/s: -1.62 N·m) leaves 1.7 + 1.62 = 3.32 N·m at v = -0.6 rad/s
    n, k0 = 1200, 200
    q, v, r = _friction_window(n, 2.0, 0.5)
    rb = Rebaser(arm, dt=DT, kdt=0.1, batch=1)
    found = rb.decide(0, FaultClass.MODEL_CHANGE, 2, q[:k0], v[:k0], r[:k0], None)
    assert found is not None
    rb.add(0, found.joint, found.size, r[k0 - 1], found.coulomb)
    constant = Rebaser(arm, dt=DT, kdt=0.1, batch=1)
    size = constant.estimate(FaultClass.EXTERNAL, 2, q[:k0], v[:k0], r[:k0])
    assert size == pytest.approx(-1.62, abs=0.01)
    constant.add(0, 2, size, r[k0 - 1])
    left, left_c = np.zeros((n, 2)), np.zeros((n, 2))
    for k in range(k0, n):
        left[k], left_c[k] = r[k], r[k]
        rb.correct(left[k : k + 1], q[k - 1 : k], v[k - 1 : k], q[k : k + 1], v[k : k + 1])
        constant.correct(left_c[k : k + 1], q[k - 1 : k], v[k - 1 : k], q[k : k + 1], v[k : k + 1])
    assert np.max(np.abs(left[k0:])) < 1e-9
    assert np.max(np.abs(left_c[k0:, 1])) == pytest.approx(3.32, abs=0.01)


def test_a_one_joint_torque_that_follows_the_velocity_is_re_based_on_as_friction(arm) -> None:
    rng = np.random.default_rng(3)
    before = rng.normal(0.0, 0.05, (200, 2))  # sigma 0.05 N·m before the detection
    q, v, r = _friction_window(200, 2.0, 0.5)
    noisy = r + rng.normal(0.0, 0.05, r.shape)
    rb = Rebaser(arm, dt=DT, kdt=0.1, batch=1)
    got = rb.decide(0, FaultClass.EXTERNAL, 2, q, v, noisy, before)
    assert got is not None and got[:2] == (FaultClass.MODEL_CHANGE, 2)
    assert got.size == pytest.approx(2.0, abs=0.3)
    # a constant 4 N·m on the elbow, the same motion and noise: the friction form explains
    # no more than the noise, and it stays the one-joint torque
    rise = 1.0 - 0.9 ** np.arange(200)
    bias = np.zeros((200, 2))
    bias[:, 1] = 4.0 * rise
    bias += rng.normal(0.0, 0.05, bias.shape)
    got = rb.decide(0, FaultClass.EXTERNAL, 2, q, v, bias, before)
    assert got is not None and got[:2] == (FaultClass.EXTERNAL, 2)
    assert got.coulomb is None
    # carried, the friction's end reads as a torque that follows -v: b_v = -1.9 to -2.1
    # is within 25 % of the 2 N·m·s/rad carried, so all of it (and its Coulomb) is removed
    rb.add(0, 2, 2.0, np.zeros(2), coulomb=0.5)
    _, _, gone = _friction_window(200, -2.0, -0.5)
    got = rb.decide(0, FaultClass.EXTERNAL, 2, q, v, gone + rng.normal(0.0, 0.05, r.shape), before)
    assert got == (FaultClass.MODEL_CHANGE, 2, -2.0, -0.5, None)
    # on a row carrying no friction the same window stays a constant: friction is not
    # taken off that is not there
    fresh = Rebaser(arm, dt=DT, kdt=0.1, batch=1)
    got = fresh.decide(0, FaultClass.EXTERNAL, 2, q, v, gone, before)
    assert got is not None and got[:2] == (FaultClass.EXTERNAL, 2)


def test_a_payload_is_re_based_on_as_each_joints_torque_sensing_sees_it(arm) -> None:
    # torque constants 1.03 and 0.955 (motor currents read 1 + e_j times the torque): a
    # 0.5 kg payload's residual on a static arm is r_j,k = (1 + e_j) 0.5 phi_j rise_k,
    # phi = J_p^T g0; one mass fitted on both joints is sum_j (1 + e_j) 0.5 phi_j² /
    # sum_j phi_j², each joint's own (1 + e_j) 0.5 = 0.515 and 0.4775 kg
    n, q = 200, np.array([0.3, -0.6])
    phi = arm.jacobian(q)[:3].T @ np.array(arm.model.gravity.linear)
    gain = np.array([1.03, 0.955])
    rise = 1.0 - 0.9 ** np.arange(n)
    residual = rise[:, None] * (gain * 0.5 * phi)[None, :]
    qs, vs = np.tile(q, (n, 1)), np.zeros((n, 2))
    rb = Rebaser(arm, dt=DT, kdt=0.1, batch=1)
    got = rb.decide(0, FaultClass.MODEL_CHANGE, 0, qs, vs, residual, None)
    assert got is not None and got[:2] == (FaultClass.MODEL_CHANGE, 0)
    common = float(np.sum(gain * 0.5 * phi**2) / np.sum(phi**2))
    assert got.size == pytest.approx(common, abs=1e-6)
    assert got.joint_kg == pytest.approx((0.515, 0.4775), abs=1e-6)
    # carried, the correction cancels the residual at another pose to 1e-9 N·m; the common
    # mass would leave (1 + e_j) 0.5 phi_j - m phi_j there
    rb.add(0, 0, got.size, residual[-1], joint_kg=got.joint_kg)
    other = np.array([0.9, -0.2])
    phi2 = arm.jacobian(other)[:3].T @ np.array(arm.model.gravity.linear)
    left = np.zeros((1, 2))
    for _ in range(300):
        left[0] = gain * 0.5 * phi2  # the residual settles on the true torque there
        rb.correct(left, other[None], np.zeros((1, 2)), other[None], np.zeros((1, 2)))
    assert np.max(np.abs(left)) < 1e-9
    assert np.max(np.abs((gain * 0.5 - common) * phi2)) > 0.05
    # a joint seen 1.5 times as heavy is held at 1.2 times the common fit (JOINT_SPREAD)
    far = rise[:, None] * (np.array([1.0, 1.5]) * 0.5 * phi)[None, :]
    got = rb.joint_masses(0.5, np.tile(arm.jacobian(q)[:3], (n, 1, 1)), np.zeros((n, 3)), far)
    assert got == pytest.approx((0.5, 0.6), abs=1e-9)
    # putting all of it down removes each joint's share
    carried = float(rb.payload[0])
    rb.add(0, 0, -carried, np.zeros(2), joint_kg=tuple(-rb.payload_joint[0]))
    assert rb.payload[0] == 0.0 and not rb.payload_joint.any()
