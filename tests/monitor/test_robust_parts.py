"""The robust residual evaluation's parts on toy inputs: closed forms and exact restarts."""

from __future__ import annotations

import math

import numpy as np
import pytest

from fdi.detect import (
    Chi2,
    Chi2Detector,
    Cusum,
    CusumDetector,
    Glr,
    GlrDetector,
    Threshold,
    ThresholdDetector,
)
from fdi.errors import ConfigError
from fdi.monitor.adaptation import AdaptationSpec, ExcursionHold, ModelAdaptation
from fdi.monitor.normalise import (
    MotionScale,
    NormalisationKind,
    NormalisationSpec,
    fit_normalisation,
)
from fdi.monitor.rebase import RebaseSpec
from fdi.monitor.spec import DiagnosisSpec

DT, KDT = 1e-3, 0.1


def test_motion_scale_at_constant_velocity_is_the_closed_form():
    # v_k = V from k = 0: a = 0 and v_f,k = V (1 - (1 - K dt)^(k+1)), so
    # s_k = sqrt(1 + c_v² V² (1 - (1 - K dt)^(k+1))²)
    c_v, speed = 2.0, 0.3
    scale = MotionScale(NormalisationSpec("motion", (c_v,), (5.0,)), 1, dt=DT, kdt=KDT, batch=1)
    got = [float(scale.update(np.array([[speed]]))[0, 0]) for _ in range(40)]
    k = np.arange(40)
    want = np.sqrt(1.0 + (c_v * speed * (1.0 - (1.0 - KDT) ** (k + 1))) ** 2)
    np.testing.assert_allclose(got, want, rtol=1e-12)


def test_motion_scale_at_constant_acceleration_is_the_closed_form():
    # v_k = alpha k dt: a_k = alpha (k >= 1), a_0 = 0, so a_f,k = alpha (1 - (1 - K dt)^k)
    c_a, alpha = 0.5, 3.0
    scale = MotionScale(NormalisationSpec("motion", (), (c_a,)), 1, dt=DT, kdt=KDT, batch=1)
    got = [float(scale.update(np.array([[alpha * k * DT]]))[0, 0]) for k in range(40)]
    k = np.arange(40)
    want = np.sqrt(1.0 + (c_a * alpha * (1.0 - (1.0 - KDT) ** k)) ** 2)
    np.testing.assert_allclose(got, want, rtol=1e-12)


def test_fit_normalisation_recovers_the_coefficients_of_a_toy_residual():
    # r = sigma0 s(t) w, w white unit noise: E r² = sigma0² (1 + c_v² v_f² + c_a² a_f²)
    rng = np.random.default_rng(3)
    n, c_v, c_a = 40_000, 3.0, 0.4
    t = np.arange(n) * DT
    # two tones per joint: v² and a² are not tied to each other (one tone's sum is constant)
    v = np.column_stack(
        [
            0.5 * np.sin(2.0 * t) + 0.3 * np.sin(7.3 * t),
            0.8 * np.sin(1.3 * t + 1.0) + 0.2 * np.sin(9.1 * t),
        ]
    )
    scale = MotionScale(NormalisationSpec("motion", (c_v,), (c_a,)), 2, dt=DT, kdt=KDT, batch=1)
    s = np.array([scale.update(v[k : k + 1])[0].copy() for k in range(n)])
    r = 0.02 * s * rng.standard_normal((n, 2))
    spec = fit_normalisation([r[: n // 2], r[n // 2 :]], [v[: n // 2], v[n // 2 :]], dt=DT, kdt=KDT)
    assert spec.kind is NormalisationKind.MOTION
    np.testing.assert_allclose(spec.velocity, [c_v, c_v], rtol=0.06)
    np.testing.assert_allclose(spec.acceleration, [c_a, c_a], rtol=0.1)


def _observed_offset(adapt: ModelAdaptation, bias: np.ndarray, steps: int, frozen=None) -> None:
    """Run the momentum observer's filter on a toy joint whose model misses ``bias``.

    The torque the model misses is ``bias - theta_hat . phi``; the residual is its
    observer low-pass, ``r_k = r_{k-1} + K dt (raw_k - r_{k-1})`` with ``raw = -(missed)``.
    """
    r = np.zeros_like(bias)
    for _ in range(steps):
        correction = adapt.torque(np.zeros_like(bias))
        r += KDT * (-(bias - correction) - r)
        adapt.update(r, frozen)


def test_adaptation_learns_a_constant_torque_and_frozen_rows_keep_theirs():
    spec = AdaptationSpec(enabled=True, terms=("offset",), forgetting_time=20.0, prior=0.01)
    adapt = ModelAdaptation(spec, np.array([100.0, 50.0]), dt=DT, kdt=KDT, batch=2)
    bias = np.array([[0.4, -0.2], [0.4, -0.2]])
    _observed_offset(adapt, bias, 3000, frozen=np.array([False, True]))
    np.testing.assert_allclose(adapt.theta[0, :, 0], bias[0], rtol=1e-3)
    assert np.all(adapt.theta[1] == 0.0)  # frozen from the start: nothing learnt
    # the bounded trace: P never exceeds its prior on a joint that is not excited
    assert np.all(np.trace(adapt._p, axis1=2, axis2=3) <= adapt._trace0 / adapt._lam + 1e-15)


def test_adaptation_absorbs_an_abrupt_step_slowly_after_it_has_converged():
    spec = AdaptationSpec(enabled=True, terms=("offset",), forgetting_time=20.0)
    adapt = ModelAdaptation(spec, np.array([100.0]), dt=DT, kdt=KDT, batch=1)
    _observed_offset(adapt, np.array([[0.1]]), 5000)  # converged on 0.1 N·m
    before = float(adapt.theta[0, 0, 0])
    _observed_offset(adapt, np.array([[1.1]]), 50)  # a 1 N·m step, for 50 ms
    # after 5 s the gain is about dt / T-ish: 50 ms moves the estimate by a few % of the step
    moved = float(adapt.theta[0, 0, 0]) - before
    assert 0.0 < moved < 0.05


def test_excursion_hold_freezes_from_the_first_trigger_for_hold_seconds_once():
    # triggers every 4 ms from 10 to 298 ms (a resetting CUSUM re-alarming), then one at 400 ms
    hold = ExcursionHold(1, hold=0.1, gap=0.05)
    steps = np.arange(500)
    trigger = ((steps >= 10) & (steps <= 298) & ((steps - 10) % 4 == 0)) | (steps == 400)
    frozen = np.array([hold.update(np.array([trig]), k * DT)[0] for k, trig in enumerate(trigger)])
    # held for 0.1 s of the first excursion; the lone trigger holds until 50 ms without one
    expected = ((steps >= 10) & (steps < 110)) | ((steps >= 400) & (steps <= 450))
    np.testing.assert_array_equal(frozen, expected)
    hold.restart([0])  # a re-based row: no excursion open, the next trigger holds again
    assert hold.update(np.array([True]), 0.501)[0]


def _moving_joint(adapt, bias, start, steps, rng, hold=None, scale=1.0, level=2.0):
    """The toy joint of :func:`_observed_offset` moving (``v = 0.5 sin(0.8 t)`` rad/s) with
    torque noise; with ``hold``, frozen while ``|r| / scale > level``. Returns the residual."""
    r = np.zeros((1, 1))
    above = np.zeros(1, dtype=bool)
    for k in range(start, start + steps):
        v = np.array([[0.5 * math.sin(0.8 * k * DT)]])
        correction = adapt.torque(v)
        r += KDT * (-(bias - correction) + 0.3 * rng.standard_normal((1, 1)) - r)
        frozen = None if hold is None else hold.update(above, k * DT)
        adapt.update(r, frozen)
        above = np.abs(r[:, 0]) / scale > level  # the next step's trigger
    return r


def test_a_held_excursion_keeps_the_estimate_that_the_step_would_otherwise_move():
    spec = AdaptationSpec(enabled=True, forgetting_time=20.0)
    tau_max = np.array([100.0])
    step = 0.03 * tau_max  # 3 % of the effort limit, N·m
    moved = {}
    for label in ("held", "free"):
        rng = np.random.default_rng(3)
        adapt = ModelAdaptation(spec, tau_max, dt=DT, kdt=KDT, batch=1)
        hold = ExcursionHold(1, hold=0.5, gap=5 * DT / KDT) if label == "held" else None
        # 5 s of convergence on a 0.1 N·m model error; the residual's σ is about 0.07 N·m
        _moving_joint(adapt, np.array([[0.1]]), 0, 5000, rng, hold, scale=0.07)
        before = adapt.theta.copy()
        v = np.array([[0.5 * math.sin(0.8 * 5.2)]])
        c0 = float(adapt.torque(v)[0, 0])
        _moving_joint(adapt, np.array([[0.1]]) + step, 5000, 200, rng, hold, scale=0.07)
        moved[label] = (float(adapt.torque(v)[0, 0]) - c0) / float(step[0])
        if label == "held":
            # 200 ms into the step: the excursion has frozen the estimate since its first steps
            np.testing.assert_allclose(adapt.theta, before, rtol=0, atol=1e-3 * float(step[0]))
            # after the 0.5 s hold the persistent error is learnt again
            _moving_joint(adapt, np.array([[0.1]]) + step, 5200, 1300, rng, hold, scale=0.07)
            assert not np.allclose(adapt.theta, before, atol=0.05 * float(step[0]))
    assert abs(moved["held"]) < 1e-3
    # without the hold the estimate takes a share of the step within the detection deadline
    # (0.22 on this toy joint: 5 s into the run the gain is still far above dt / T)
    assert 0.1 < moved["free"] < 0.4, moved


@pytest.mark.parametrize("compiled", [False, True])
def test_a_bounded_rate_caps_what_the_estimate_takes_of_a_step_within_the_deadline(compiled):
    tau_max = np.array([100.0])
    step = 0.03 * tau_max  # 3 % of the effort limit, N·m
    rate = 0.001  # 0.1 % of the effort limit per second: 0.1 N·m/s
    rng = np.random.default_rng(3)
    spec = AdaptationSpec(enabled=True, forgetting_time=20.0, max_rate=rate)
    adapt = ModelAdaptation(spec, tau_max, dt=DT, kdt=KDT, batch=1)
    # unbounded while the detectors do not watch: it converges on the 0.1 N·m error as
    # the unbounded estimate does (the same seed, the same 5 s)
    free = ModelAdaptation(AdaptationSpec(enabled=True, forgetting_time=20.0), tau_max,
                           dt=DT, kdt=KDT, batch=1)  # fmt: skip
    adapt.use_compiled(compiled)
    free.use_compiled(compiled)
    _moving_joint(adapt, np.array([[0.1]]), 0, 5000, rng)
    _moving_joint(free, np.array([[0.1]]), 0, 5000, np.random.default_rng(3))
    np.testing.assert_array_equal(adapt.theta, free.theta)
    v = np.array([[0.5 * math.sin(0.8 * 5.2)]])
    c0 = float(adapt.torque(v)[0, 0])
    r = np.zeros((1, 1))
    bias = np.array([[0.1]]) + step
    corrections = []
    for k in range(5000, 5200):  # 200 ms of the 3 % step, the detectors watching
        vk = np.array([[0.5 * math.sin(0.8 * k * DT)]])
        corrections.append(float(adapt.torque(vk)[0, 0]))
        r += KDT * (-(bias - corrections[-1]) + 0.3 * rng.standard_normal((1, 1)) - r)
        adapt.update(r, None, bounded=True)
        # |delta theta . phi(v_k)| <= max_rate tau_max dt = 1e-4 N·m per step
        moved_now = float(adapt.torque(vk)[0, 0]) - corrections[-1]
        assert abs(moved_now) <= rate * float(tau_max[0]) * DT * (1 + 1e-9)
    # the correction at the step's pose moved by at most 0.1 N·m/s x 0.2 s of the 3 N·m step
    # (plus the regressor's change along the path): under 1 %, against 22 % unbounded
    moved = (float(adapt.torque(v)[0, 0]) - c0) / float(step[0])
    assert 0.0 < moved < 0.01, moved


def test_max_rate_must_be_a_positive_number():
    assert math.isinf(AdaptationSpec().max_rate)
    with pytest.raises(ConfigError, match="max_rate") as e:
        AdaptationSpec(max_rate=-0.1)
    assert "got -0.1" in str(e.value)


def test_hold_level_must_be_a_positive_number():
    assert math.isinf(AdaptationSpec(hold_level=math.inf).hold_level)
    with pytest.raises(ConfigError, match="hold_level") as e:
        AdaptationSpec(hold_level=0.0)
    assert "got 0.0" in str(e.value)


@pytest.mark.parametrize(
    "make",
    [
        lambda: CusumDetector(config=Cusum(threshold=50.0)),
        lambda: GlrDetector(config=Glr(window=5, threshold=1e6)),
        lambda: Chi2Detector(config=Chi2(window=4, threshold=1e6)),
        lambda: ThresholdDetector(config=Threshold(threshold=1e6, debounce=3)),
    ],
    ids=["cusum", "glr", "chi2", "threshold"],
)
def test_a_restarted_row_continues_as_a_fresh_detector(make):
    rng = np.random.default_rng(0)
    x = rng.standard_normal((30, 3, 2)) + 0.5
    det = make()
    det.reset(3, 2)
    for k in range(12):
        det.update(x[k], k * DT)
    det.restart([1])
    fresh = make()
    fresh.reset(3, 2)
    ref = make()
    ref.reset(3, 2)
    for k in range(12):
        ref.update(x[k], k * DT)
    for k in range(12, 30):
        det.update(x[k], k * DT)
        fresh.update(x[k], k * DT)
        ref.update(x[k], k * DT)
        # row 1 as if it had started at sample 12; rows 0 and 2 as if nothing happened
        np.testing.assert_array_equal(det.statistic[1], fresh.statistic[1])
        np.testing.assert_array_equal(det.statistic[[0, 2]], ref.statistic[[0, 2]])


@pytest.mark.parametrize(
    ("section", "value", "key"),
    [
        ("adaptation", AdaptationSpec, "terms"),
        ("normalisation", NormalisationSpec, "kind"),
    ],
)
def test_bad_options_name_their_key(section, value, key):
    bad = {"terms": ("offset", "stiction")} if key == "terms" else {"kind": "scaled"}
    with pytest.raises(ConfigError, match=key) as e:
        value(**bad)
    assert "stiction" in str(e.value) or "scaled" in str(e.value)


def test_motion_normalisation_without_coefficients_runs_only_once_fitted_and_rebase_delay():
    left = NormalisationSpec("motion")
    assert left.to_fit and not NormalisationSpec("motion", (1.0,)).to_fit
    with pytest.raises(ConfigError, match=r"fdi\.fit\(scenario\) fits them"):
        MotionScale(left, 2, dt=DT, kdt=KDT, batch=1)
    with pytest.raises(ConfigError, match="isolation_delay"):
        DiagnosisSpec(isolation_delay=0.05, rebase=RebaseSpec(enabled=True, delay=0.04))
    with pytest.raises(ConfigError, match="one per joint"):
        NormalisationSpec("motion", (1.0, 2.0, 3.0)).coefficients(2)
    assert not math.isnan(DiagnosisSpec(rebase=RebaseSpec(enabled=True)).rebase.delay)
