"""The compiled steps of the adaptation, the hold, the terms and the momentum observer.

Each kernel beside its numpy reference on the same inputs, bit for bit: the model
adaptation (7 joints, 3 rows, frozen rows and lost residuals), its excursion hold,
the observers' intake of the samples (lost ones held) and the momentum observer on
the Panda; the mass matrix (CRBA) against its RNEA columns; and the Panda's
monitor with the shipped robust diagnosis against the loop sample for sample and
against its numpy reference.
"""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
from observers.test_kalman import DT, simulate

import fdi
from fdi.faults import parse_fault
from fdi.monitor.adaptation import AdaptationSpec, ExcursionHold, ModelAdaptation
from fdi.monitor.fitted import fit_scenario
from fdi.observers import MomentumObserver
from fdi.observers.base import ObserverBank
from fdi.observers.terms import DynamicsTerms
from fdi.robot import Robot

PANDA_EFFORT = np.array([87.0, 87.0, 87.0, 87.0, 12.0, 12.0, 12.0])


@pytest.mark.parametrize("terms", [("offset", "viscous", "coulomb"), ("viscous",)])
def test_the_adaptation_kernels_equal_the_numpy_reference(terms: tuple[str, ...]) -> None:
    spec = AdaptationSpec(enabled=True, terms=terms, reversal=1.0)
    ref, com = (ModelAdaptation(spec, PANDA_EFFORT, dt=DT, kdt=0.1, batch=3) for _ in range(2))
    com.use_compiled()
    assert com.compiled and not ref.compiled
    rng = np.random.default_rng(3)
    # per row and joint a speed scale: some joints reverse (beyond ±v_s = 0.2 rad/s) within
    # a few samples, some after hundreds, the slowest never: the Coulomb column's gate
    speed = np.linspace(0.02, 0.4, 21).reshape(3, 7)
    for k in range(3000):
        v = rng.standard_normal((3, 7)) * speed
        r = rng.standard_normal((3, 7)) * 0.3 + 0.5
        if k % 97 == 0:
            r[1, 2] = np.nan  # a lost residual: no correction from it
        frozen = None if k % 4 else np.array([k % 8 == 0, False, True])
        np.testing.assert_array_equal(com.torque(v), ref.torque(v), f"torque at {k}")
        kept = ref.theta[2].copy()
        ref.update(r, frozen)
        com.update(r, frozen)
        if frozen is not None:  # row 2 frozen: its estimate stays
            np.testing.assert_array_equal(ref.theta[2], kept)
        np.testing.assert_array_equal(com.theta, ref.theta, f"theta at {k}")
        np.testing.assert_array_equal(com._p, ref._p, f"P at {k}")
    if "coulomb" in terms:  # the gate: open on the fast joints, shut on the slowest
        np.testing.assert_array_equal(com.reversed, ref.reversed)
        assert ref.reversed[2].all() and not ref.reversed[0, 0]
        assert np.all((ref.theta[..., -1] == 0.0) == ~ref.reversed)
    # the estimate learnt: the offset towards the residual's mean (e = -r < 0)
    assert np.all(ref.theta[2] != 0.0)
    if terms[0] == "offset":
        assert np.all(ref.theta[0, :, 0] < 0.0)


def test_the_excursion_hold_kernel_equals_the_numpy_reference() -> None:
    ref, com = (ExcursionHold(4, hold=0.05, gap=0.01) for _ in range(2))
    com.use_compiled()
    rng = np.random.default_rng(5)
    frozen_steps = 0
    for k in range(3000):
        trigger = rng.random(4) < (0.3 if (k // 200) % 2 else 0.005)
        want = ref.update(trigger, k * DT).copy()
        np.testing.assert_array_equal(com.update(trigger, k * DT), want, f"step {k}")
        frozen_steps += int(want.sum())
        if k == 1500:
            ref.restart([1])
            com.restart([1])
    for name in ("_open", "_start", "_last"):
        np.testing.assert_array_equal(getattr(com, name), getattr(ref, name), name)
    # the hold both froze rows and let them go: at most hold / dt steps per excursion
    assert 0 < frozen_steps < 4 * 3000


def test_the_terms_and_momentum_kernels_equal_the_numpy_observer() -> None:
    arm = Robot.load("panda")
    q, v, tau, _ = simulate(arm, 400, batch=2, ext=np.linspace(3.0, -1.0, 7), onset=200, seed=7)
    v[100:103, 1, 2] = np.nan  # row 1 loses a velocity sample, row 0 a position
    q[250, 0, 4] = np.inf
    banks = []
    for on in (False, True):
        bank = ObserverBank({"momentum": MomentumObserver(arm, DT)})
        bank.reset(2)
        bank.terms.use_compiled(on)
        bank.observers["momentum"].use_compiled(on)
        banks.append(bank)
    ref, com = banks
    assert com.terms.compiled and com.observers["momentum"].compiled
    late = []
    for k in range(400):
        want = ref.update(q[k], v[k], tau[k])["momentum"].copy()
        if k >= 300:
            late.append(want[0])
        got = com.update(q[k], v[k], tau[k])["momentum"]
        np.testing.assert_array_equal(got, want, f"residual at {k}")
        for name in ("q", "v", "raw", "measured"):
            np.testing.assert_array_equal(
                getattr(com.terms, name), getattr(ref.terms, name), f"{name} at {k}"
            )
    # the residual followed the external torque from step 200 (5 / K = 50 ms to settle),
    # within the noise of the measured velocity's derivative
    np.testing.assert_allclose(np.mean(late, axis=0), np.linspace(3.0, -1.0, 7), atol=0.3)


def test_a_lost_sample_is_held_and_flagged_by_the_compiled_intake() -> None:
    arm = Robot.load("panda")
    terms = DynamicsTerms(arm, DT)
    terms.use_compiled()
    terms.reset(2)
    first = np.arange(14.0).reshape(2, 7) * 0.01
    terms.measure(first, first)
    lost = first + 0.1
    lost[1, 3] = np.nan
    terms.measure(lost, lost)
    assert terms.measured.tolist() == [True, False]
    assert terms.q[1, 3] == first[1, 3] and terms.q[1, 2] == lost[1, 2]
    # a_{k-1} = (v_k - v_{k-1}) / dt: 0.1 rad/s over 1 ms, 0 where the sample was held
    np.testing.assert_allclose(terms._acc[0], 100.0, rtol=1e-12)
    assert terms._acc[1, 3] == 0.0


def test_the_mass_matrix_equals_its_rnea_columns() -> None:
    arm = Robot.load("panda")
    terms = DynamicsTerms(arm, DT, mass_every=1)
    rng = np.random.default_rng(0)
    q = rng.uniform(arm.q_min, arm.q_max, (5, arm.nv))
    terms.reset(5)
    terms.measure(q, np.zeros_like(q))
    eye, zero = np.eye(arm.nv), np.zeros(arm.nv)
    for b in range(5):
        # M e_j = RNEA(q, 0, e_j) - RNEA(q, 0, 0)
        g = arm.inverse_dynamics(q[b], zero, zero)
        cols = np.stack([arm.inverse_dynamics(q[b], zero, eye[j]) - g for j in range(arm.nv)], 1)
        scale = np.abs(cols).max()
        np.testing.assert_allclose(terms.mass[b], cols, rtol=0, atol=1e-13 * scale)
        np.testing.assert_array_equal(terms.mass[b], terms.mass[b].T)


@pytest.fixture(scope="module")
def panda() -> fdi.Scenario:
    """The Panda with the shipped (robust) diagnosis: an actuator bias after the settle."""
    base = fdi.Scenario.load("panda-nominal")
    assert base.diagnosis.adaptation.enabled and base.diagnosis.rebase.enabled
    return base.replace(duration=2.0, faults=(parse_fault("actuator_bias:joint=2,t=1.5,size=5"),))


@pytest.mark.slow
def test_the_panda_monitor_equals_its_loop_and_its_numpy_reference(panda) -> None:  # noqa: ANN001
    loop = fdi.simulate(panda)
    kinds = [e.kind for e in loop.events]
    assert "detection" in kinds and "isolation" in kinds and "rebase" in kinds
    monitors = []
    for compiled in (True, False):
        spec = dataclasses.replace(panda.diagnosis, compiled=compiled)
        monitors.append(fdi.Monitor(fit_scenario(panda.replace(diagnosis=spec))))
    com, ref = monitors
    names = panda.diagnosis.detector_names
    stats = {name: loop.statistic(name) for name in names}
    worst = 0.0
    for k in range(len(loop.t)):
        sample = (loop.t[k], loop.q_meas[k], loop.v_meas[k], loop.tau_cmd[k])
        com.step(*sample)
        ref.step(*sample)
        # compiled: the loop's own step, bit for bit
        np.testing.assert_array_equal(com.diagnosis.residual[0, 0], loop.residual[k])
        for name in names:
            np.testing.assert_array_equal(com.diagnosis.statistics[name][0, 0], stats[name][k])
        # numpy: the 7-joint Kalman filter's S^-1 up to rounding (tests/monitor/test_compiled.py),
        # carried over 2 s by the adaptation, which feeds the residual back into the torque
        want, got = ref.diagnosis.nis[0, 0], com.diagnosis.nis[0, 0]
        if k > 10:
            worst = max(worst, abs(got - want) / max(abs(want), 7.0))
        np.testing.assert_allclose(
            com.diagnosis.residual[0, 0], ref.diagnosis.residual[0, 0], rtol=0, atol=1e-9
        )
    assert worst <= 1e-8, worst
    for monitor in monitors:
        monitor.finish()
    events = [e.to_event(com.joint_names) for e in com.events]
    assert events == [e for e in loop.events if e.kind in ("detection", "isolation", "rebase")]
    # the reference finds the same: what, when, where
    found = [(e.kind, e.time, e.joint) for e in events]
    assert [
        (e.kind, e.time, e.joint) for e in (x.to_event(ref.joint_names) for x in ref.events)
    ] == found
