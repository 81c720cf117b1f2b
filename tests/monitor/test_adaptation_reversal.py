"""The adaptation's reversal gate: no Coulomb term on a joint before its velocity reverses.

Toy joints fed straight to :class:`~fdi.monitor.adaptation.ModelAdaptation`: the torque
the model misses is observed through the momentum observer's low-pass
(``r_k = r_{k-1} + K dt (raw_k - r_{k-1})``, ``raw = -(missed - theta . phi)``).
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from fdi.errors import ConfigError
from fdi.monitor.adaptation import AdaptationSpec, ModelAdaptation

DT, KDT = 1e-3, 0.1
V_S = 0.2  # the Coulomb width, rad/s (the spec's default)


def _run(adapt: ModelAdaptation, velocity, missed, steps: int, *, start: int = 0) -> list[float]:
    """Step the toy joint; the Coulomb coefficient after each update."""
    r = np.zeros((1, 1))
    coulomb = []
    i = adapt.terms.index("coulomb")
    for k in range(start, start + steps):
        v = np.array([[velocity(k * DT)]])
        correction = adapt.torque(v)
        r += KDT * (-(missed(v) - correction) - r)
        adapt.update(r, None)
        coulomb.append(float(adapt.theta[0, 0, i]))
    return coulomb


def _coulomb_error(v: np.ndarray) -> np.ndarray:
    """What the model misses: 0.1 N·m constant and 0.5 N·m of Coulomb friction."""
    return 0.1 + 0.5 * np.tanh(v / V_S)


def test_a_joint_that_never_reverses_adapts_no_coulomb_term():
    # v = 0.3 + 0.2 sin(0.8 t) in [0.1, 0.5] rad/s: beyond +v_s, never below 0
    def velocity(t: float) -> float:
        return 0.3 + 0.2 * math.sin(0.8 * t)

    gate = AdaptationSpec(enabled=True, reversal=1.0)
    gated = ModelAdaptation(gate, np.array([100.0]), dt=DT, kdt=KDT, batch=1)
    coulomb = _run(gated, velocity, _coulomb_error, 5000)
    assert coulomb == [0.0] * 5000  # exactly: its column is zero, so is its gain
    assert not gated.reversed.any()
    # P's Coulomb row and column untouched by the data: diagonal, P_0 grown by the forgetting
    p = gated._p[0, 0]
    np.testing.assert_array_equal(p[2, :2], [0.0, 0.0])
    assert p[2, 2] >= (0.01 * 100.0) ** 2
    # the offset and viscous terms learn as they do without the Coulomb term
    two_terms = AdaptationSpec(enabled=True, terms=("offset", "viscous"), reversal=1.0)
    two = ModelAdaptation(two_terms, np.array([100.0]), dt=DT, kdt=KDT, batch=1)
    r = np.zeros((1, 1))
    for k in range(5000):
        v = np.array([[velocity(k * DT)]])
        r += KDT * (-(_coulomb_error(v) - two.torque(v)) - r)
        two.update(r, None)
    np.testing.assert_array_equal(gated.theta[..., :2], two.theta)
    # the same joint with the gate off (reversal = 0) adapts a Coulomb coefficient
    free = ModelAdaptation(AdaptationSpec(enabled=True, reversal=0.0), np.array([100.0]), dt=DT,
                           kdt=KDT, batch=1)  # fmt: skip
    assert free.reversed.all()
    assert _run(free, velocity, _coulomb_error, 5000)[-1] != 0.0


def test_after_one_reversal_the_coulomb_term_is_learnt():
    # v = 0.5 sin(0.8 t) first reaches -v_s = -0.2 rad/s at 0.8 t = pi + asin(0.4):
    # t = 4.44139 s, the step k = 4442 (v_4441 = -0.19989, v_4442 = -0.20018 rad/s)
    def velocity(t: float) -> float:
        return 0.5 * math.sin(0.8 * t)

    assert velocity(4.441) > -V_S >= velocity(4.442)
    spec = AdaptationSpec(enabled=True, forgetting_time=5.0, reversal=1.0)
    adapt = ModelAdaptation(spec, np.array([100.0]), dt=DT, kdt=KDT, batch=1)
    adapt.use_compiled()  # the kernels' step (the numpy reference's, bit for bit)
    coulomb = _run(adapt, velocity, _coulomb_error, 4442)
    # +v_s is reached at 0.6 s, but the column stays zero until the velocity has reversed
    assert coulomb == [0.0] * 4442 and not adapt.reversed.any()
    coulomb += _run(adapt, velocity, _coulomb_error, 30_000, start=4442)
    assert adapt.reversed.all() and coulomb[4442] != 0.0
    # the missed torque is in the adapted family: the correction reproduces it over the
    # velocities of the motion, and the Coulomb coefficient is most of the 0.5 N·m (the
    # rest in the viscous one: below 0.5 rad/s tanh(v / v_s) is partly v / v_s)
    v = np.linspace(-0.5, 0.5, 101)
    offset, viscous, coulomb_c = adapt.theta[0, 0]
    correction = offset + viscous * v + coulomb_c * np.tanh(v / V_S)
    assert np.abs(correction - _coulomb_error(v)).max() < 0.01
    assert 0.45 < adapt.theta[0, 0, 2] < 0.5


def test_the_coulomb_column_opens_at_the_reversal_and_ignores_lost_samples():
    spec = AdaptationSpec(enabled=True, reversal=0.5)  # v_r = 0.5 v_s = 0.1 rad/s
    adapt = ModelAdaptation(spec, np.array([10.0, 10.0]), dt=DT, kdt=KDT, batch=1)
    # joint 1 goes to +0.12 then -0.1 rad/s (reversed at the 4th sample); joint 2 is lost
    # (NaN) where it would have reversed, and stays within the band
    samples = [(0.05, 0.05), (0.12, 0.3), (-0.05, math.nan), (-0.1, -0.05), (0.03, -0.02)]
    cols = [adapt.coulomb_regressor(np.array([s]))[0] for s in samples]
    want = [
        (0.0, 0.0),
        (0.0, 0.0),
        (0.0, 0.0),
        (np.tanh(-0.1 * (1.0 / V_S)), 0.0),  # v / v_s as the adaptation takes it
        (np.tanh(0.03 * (1.0 / V_S)), 0.0),
    ]
    np.testing.assert_array_equal(cols, want)
    np.testing.assert_array_equal(adapt.reversed, [[True, False]])


def test_reversal_must_be_a_finite_number_at_least_zero():
    assert AdaptationSpec().reversal == 0.0  # off: the Coulomb term adapted from the start
    for bad in (-0.5, math.inf):
        with pytest.raises(ConfigError, match="reversal") as e:
            AdaptationSpec(reversal=bad)
        assert f"got {bad!r}" in str(e.value) and "coulomb_velocity" in str(e.value)
    with pytest.raises(ConfigError, match="reversal: expected a number, got bool True"):
        AdaptationSpec(reversal=True)


def test_a_monitor_restart_closes_the_gate_again_as_a_fresh_monitor_starts():
    # the arm2dof task's first 4.6 s (no diagnosis in the loop) fed to a monitor with the
    # adaptation on at reversal = 0.5 (v_r = 0.1 rad/s), on a short plain fit's thresholds:
    # the gate's state is what is tested, not the alarms
    import dataclasses

    import fdi
    from fdi.monitor.fitted import fit_scenario

    base = fdi.Scenario.load("arm2dof-nominal").ideal()
    plain = base.replace(diagnosis=base.diagnosis.plain())
    fitted = fit_scenario(plain.replace(duration=1.0))
    adaptation = AdaptationSpec(enabled=True, reversal=0.5)
    fit = dataclasses.replace(fitted, spec=dataclasses.replace(fitted.spec, adaptation=adaptation))
    off = dataclasses.replace(plain.diagnosis, enabled=False)
    loop = fdi.simulate(plain.replace(duration=4.6, diagnosis=off))
    v_r = 0.5 * adaptation.coulomb_velocity
    # the joints reversed by 3.4 s, and those reversed between 3.5 s and the end
    v, cut, restart = loop.v_meas, 3400, 3500
    early = (v[:cut].max(axis=0) >= v_r) & (v[:cut].min(axis=0) <= -v_r)
    late = (v[restart:].max(axis=0) >= v_r) & (v[restart:].min(axis=0) <= -v_r)
    assert early.any() and late.any() and (early != late).any()

    def step(m: fdi.Monitor, k: int) -> None:
        m.step(loop.t[k], loop.q_meas[k], loop.v_meas[k], loop.tau_cmd[k])

    monitor = fdi.Monitor(fit, max_gap=0.05)
    for k in range(cut):
        step(monitor, k)
    np.testing.assert_array_equal(monitor.diagnosis.adaptation.reversed[0], early)
    # 0.1 s without samples: a restart, from which the monitor is a fresh one started there
    fresh = fdi.Monitor(fit, max_gap=0.05)
    for k in range(restart, len(loop.t)):
        step(monitor, k)
        step(fresh, k)
        a, b = monitor.diagnosis.adaptation, fresh.diagnosis.adaptation
        np.testing.assert_array_equal(a.reversed, b.reversed)
        np.testing.assert_array_equal(a.theta, b.theta)
        np.testing.assert_array_equal(monitor.diagnosis.residual[0], fresh.diagnosis.residual[0])
        if k == restart:  # the first sample after the restart: every Coulomb column closed
            assert not a.reversed.any()
            np.testing.assert_array_equal(a._phi[0, :, 2], 0.0)
    assert monitor.restarts == 1
    np.testing.assert_array_equal(monitor.diagnosis.adaptation.reversed[0], late)
