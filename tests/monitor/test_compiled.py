"""The compiled diagnosis step against its numpy reference (:mod:`fdi.monitor.compiled`).

Each kernel is stepped beside the numpy path on the same inputs: the Kalman
observer on arm2dof (bit for bit: the same operations in the same order) and on
the 7-joint Panda (to 1e-12 of each quantity's scale from step 10 on, 1e-10 in
the first steps: ``S^-1`` is an LU factorisation where numpy calls LAPACK), over
300 steps with a disturbance step (a fault) at step 150 and lost samples; each
detector bit for bit on 4 and 14 channels; and a whole faulty run through
:func:`fdi.simulate` both ways.
"""

from __future__ import annotations

import dataclasses
import pickle
import subprocess
import sys

import numpy as np
import pytest
from observers.test_kalman import DT, SENSORS, simulate

import fdi
from fdi.detect import (
    BatchDetector,
    Chi2,
    Chi2Detector,
    Cusum,
    CusumDetector,
    Glr,
    GlrDetector,
    NoiseModel,
    Threshold,
    ThresholdDetector,
)
from fdi.faults import parse_fault
from fdi.observers import KalmanObserver, KalmanSpec
from fdi.robot import Robot
from fdi.sim.calibration import fingerprint

STEPS, ONSET = 300, 150
#: Steps of the Kalman filter's start, where the prior's gain cancels (K_d C ~ P_dd): there
#: two LAPACK builds' inverses already move the NIS by up to 3e-10 (tests/observers/test_kalman.py)
SETTLE = 10
KALMAN_OUTPUTS = ("d_hat", "d_std", "nis", "innovation", "innovation_cov", "momentum_error", "P")


def _kalman_pair(arm: Robot, batch: int) -> tuple[KalmanObserver, KalmanObserver]:
    # a prior of 5 N m, as the filterpy tests (a prior at the effort limit makes the first
    # steps' gains cancel to 1e-10 in either implementation)
    config = KalmanSpec(
        disturbance_intensity=tuple(np.linspace(0.5, 0.05, arm.nv)),
        disturbance_prior_std=5.0,
        mass_every=10,
    )
    ref, com = (KalmanObserver(arm, DT, SENSORS, config) for _ in range(2))
    com.use_compiled()
    for obs in (ref, com):
        obs.reset(batch)
    assert com.compiled and not ref.compiled
    return ref, com


@pytest.mark.parametrize(("name", "exact"), [("arm2dof", True), ("panda", False)])
def test_the_kalman_kernel_equals_the_numpy_observer(name: str, exact: bool) -> None:
    arm = Robot.load(name)
    q, v, tau, _ = simulate(
        arm, STEPS, batch=3, ext=np.linspace(4.0, -1.0, arm.nv), onset=ONSET, seed=11
    )
    v[100:104, 1] = np.nan  # row 1 loses its samples: no correction there
    q[200, 2] = np.nan
    ref, com = _kalman_pair(arm, 3)
    worst = dict.fromkeys(KALMAN_OUTPUTS, 0.0)
    nis = np.empty((STEPS, 3))
    for k in range(STEPS):
        r_ref = ref.update(q[k], v[k], tau[k])
        r_com = com.update(q[k], v[k], tau[k])
        assert r_com is com.residual
        for attr in KALMAN_OUTPUTS:
            want, got = np.asarray(getattr(ref, attr)), np.asarray(getattr(com, attr))
            np.testing.assert_array_equal(np.isnan(got), np.isnan(want), f"{attr} at {k}")
            if exact:
                np.testing.assert_array_equal(got, want, f"{attr} at step {k}")
                continue
            # relative to the quantity's scale at this step (the NIS: at least nv)
            floor = float(arm.nv) if attr == "nis" else 1e-300
            scale = max(float(np.nanmax(np.abs(want), initial=0.0)), floor)
            err = float(np.nanmax(np.abs(got - want), initial=0.0)) / scale
            if k < SETTLE:
                assert err <= 1e-10, (attr, k, err)
            else:
                worst[attr] = max(worst[attr], err)
        np.testing.assert_array_equal(np.isnan(r_com), np.isnan(r_ref))
        nis[k] = com.nis
    assert all(err <= 1e-12 for err in worst.values()), worst
    # the steps compared include the fault's (the NIS jumps) and the skipped corrections
    assert np.all(nis[ONSET + 1] > 100 * np.nanmedian(nis[50:ONSET], axis=0))
    assert np.isnan(nis[100:104, 1]).all() and np.isnan(nis[200, 2])


def _series(channels: int, *, seed: int) -> np.ndarray:
    """Residual-like samples (STEPS, 2, channels): noise, a step at ONSET, lost samples."""
    rng = np.random.default_rng(seed)
    x = rng.standard_normal((STEPS, 2, channels)) * 0.3 + 0.05
    x[ONSET:, 0, 1] += 2.5  # a fault on row 0, channel 1
    x[ONSET + 40 :, 1, -1] -= 4.0
    x[90:94, 1, 0] = np.nan  # lost samples
    x[120, 0, :] = np.nan
    x[130, 1, 2] = np.inf
    return x


DETECTORS = [
    ("cusum", lambda: CusumDetector(Cusum(shift=1.0, threshold=4.0))),
    ("cusum-no-reset", lambda: CusumDetector(Cusum(shift=0.6, threshold=3.0, reset=False))),
    ("glr", lambda: GlrDetector(Glr(window=20, threshold=8.0))),
    ("glr-no-reset", lambda: GlrDetector(Glr(window=7, threshold=5.0, reset=False))),
    ("chi2", lambda: Chi2Detector(Chi2(window=1, threshold=6.0))),
    ("chi2-window", lambda: Chi2Detector(Chi2(window=20, threshold=40.0))),
    ("threshold", lambda: ThresholdDetector(Threshold(threshold=1.0))),
    (
        "threshold-debounced",
        lambda: ThresholdDetector(Threshold(threshold=0.8, debounce=3, hold=5)),
    ),
]


@pytest.mark.filterwarnings("ignore:invalid value encountered:RuntimeWarning")  # inf - inf
@pytest.mark.parametrize("channels", [4, 14])
@pytest.mark.parametrize(("label", "make"), DETECTORS, ids=[d[0] for d in DETECTORS])
def test_each_detector_kernel_equals_its_numpy_step(label: str, make, channels: int) -> None:  # noqa: ANN001
    x = _series(channels, seed=channels)
    noise = NoiseModel(
        offset=tuple(np.linspace(0.05, -0.05, channels)),
        scale=tuple(np.linspace(0.3, 0.6, channels)),
    )
    ref, com = make(), make()
    for det in (ref, com):
        det.noise = noise
        det.reset(2, channels)
    assert com.use_compiled() and com.compiled and not ref.compiled
    raised = 0
    for k in range(STEPS):
        want, got = ref.update(x[k], k * DT), com.update(x[k], k * DT)
        np.testing.assert_array_equal(got, want, f"{label} alarms at step {k}")
        np.testing.assert_array_equal(com.statistic, ref.statistic, f"{label} at step {k}")
        raised += int(want.sum())
        if k == 200:  # a re-base restarts row 0 on both
            ref.restart([0])
            com.restart([0])
    assert raised > 0, f"{label} never alarmed: the comparison saw no alarm path"
    for name, value in vars(ref).items():  # the state after the run, array by array
        if isinstance(value, np.ndarray) and name != "_tmp":  # CUSUM's scratch: numpy only
            np.testing.assert_array_equal(getattr(com, name), value, f"{label} state {name}")


def test_a_detector_without_a_kernel_stays_on_numpy() -> None:
    class Plain(CusumDetector):
        has_kernel = False

    det = Plain()
    assert det.use_compiled() is False and not det.compiled
    det.reset(1, 2)
    assert det.update(np.array([[0.0, 9.0]]), 0.0).tolist() == [[False, True]]


@pytest.fixture(scope="module")
def faulty() -> fdi.Scenario:
    return (
        fdi.Scenario.load("arm2dof-nominal")
        .ideal()
        .replace(
            duration=1.5,
            faults=(
                parse_fault("actuator_bias:joint=1,t=0.8,size=5"),
                parse_fault("sensor_dropout:joint=2,t=1.1,duration=0.02"),
            ),
        )
    )


def test_a_faulty_run_is_diagnosed_the_same_compiled_and_in_numpy(faulty: fdi.Scenario) -> None:
    def run(compiled: bool) -> fdi.Run:
        spec = dataclasses.replace(faulty.diagnosis, compiled=compiled)
        return fdi.simulate(faulty.replace(diagnosis=spec))

    ref, com = run(False), run(True)
    kinds = [e.kind for e in com.events]
    assert kinds.count("isolation") == 2 and "detection" in kinds
    assert com.events == ref.events
    for name in ("residual", "d_hat", "d_std", "nis"):
        np.testing.assert_array_equal(getattr(com, name), getattr(ref, name), name)


def test_the_switch_is_out_of_the_calibration_fingerprint(faulty: fdi.Scenario) -> None:
    off = faulty.replace(diagnosis=dataclasses.replace(faulty.diagnosis, compiled=False))
    assert faulty.diagnosis.compiled is True
    assert fingerprint(off) == fingerprint(faulty)


def test_building_a_diagnosis_loads_the_kernels_and_import_fdi_does_not() -> None:
    code = (
        "import sys, fdi; before = 'numba' in sys.modules; "
        "from fdi.monitor.compiled import use_compiled; from fdi.observers import KalmanObserver; "
        "print(before, 'numba' in sys.modules, 'fdi.detect._kernels' in sys.modules)"
    )
    out = subprocess.run(
        [sys.executable, "-c", code], capture_output=True, text=True, check=True, timeout=120
    )
    assert out.stdout.split() == ["False", "False", "False"]


def test_every_shipped_detector_has_a_kernel() -> None:
    kinds: list[type[BatchDetector]] = [CusumDetector, GlrDetector, Chi2Detector, ThresholdDetector]
    assert [k.__name__ for k in kinds if not k.has_kernel] == []


def test_a_compiled_detector_pickles_and_steps_on_compiled() -> None:
    det = GlrDetector(Glr(window=5, threshold=3.0))
    det.reset(1, 2)
    det.use_compiled()
    x = np.array([[0.5, 4.0]])
    det.update(x, 0.0)
    copy = pickle.loads(pickle.dumps(det))
    assert copy.compiled
    np.testing.assert_array_equal(copy.update(x, DT), det.update(x, DT))
    np.testing.assert_array_equal(copy.statistic, det.statistic)
