"""A monitor's first calls made when it is built, and the regular step's tables kept.

:meth:`fdi.Monitor.warm` (called by the constructor) steps a scratch diagnosis
through a detection, an isolation and a re-base (:func:`fdi.monitor.warm.rehearse`),
and the monitor's own diagnosis builds the regular step's kernel tables with it
(:meth:`fdi.monitor.pipeline.BatchDiagnosis.warm`). The tables built then are the
ones the first step would build; after a re-base restarts the detectors on their
own arrays the tables are kept, and are the ones a rebuild gives. That the
monitor's events and statistics equal the offline diagnosis's is
``test_one_step.py``'s and ``test_fused.py``'s.
"""

from __future__ import annotations

import numpy as np
import pytest

import fdi
from fdi.faults import FaultClass
from fdi.monitor.fitted import FittedDiagnosis, fit_scenario
from fdi.monitor.pipeline import BatchDiagnosis
from fdi.monitor.regular import RegularStep
from fdi.monitor.warm import FAULT_SHARE, WATCH_FROM, rehearse


@pytest.fixture(scope="module")
def fit() -> FittedDiagnosis:
    return fit_scenario("panda-nominal")


def _tables(regular: RegularStep) -> tuple[np.ndarray, ...]:
    return regular._tab.copy(), regular._const.copy(), regular._command.copy()


def _rebuilt(regular: RegularStep, args: tuple[object, ...]) -> tuple[np.ndarray, ...]:
    regular._build(args)
    return _tables(regular)


def _regular(diag: BatchDiagnosis) -> RegularStep:
    regular = diag._regular
    if regular is None:
        raise AssertionError("the compiled Panda diagnosis runs the regular step")
    return regular


def test_the_rehearsal_detects_isolates_and_rebases_its_torque_step(
    fit: FittedDiagnosis,
) -> None:
    diag = rehearse(fit)
    k_fault = WATCH_FROM + 5
    detections = diag.detections(0)
    assert detections and all(e.time >= k_fault * fit.dt for e in detections)
    (iso,) = diag.isolations[0]
    assert (iso.fault_class, iso.joint) == (FaultClass.ACTUATOR, 1)
    (rebase,) = diag.rebases[0]
    # at rest the residual is the torque step, less its median before the detection (0)
    size = FAULT_SHARE * float(fit.diagnosis_model.effort_max[0])
    assert rebase.joint == 1
    assert abs(rebase.estimate) == pytest.approx(size, rel=0.02)


def test_a_monitors_tables_are_built_with_it_and_are_those_of_its_first_step(
    fit: FittedDiagnosis,
) -> None:
    monitor = fdi.Monitor(fit)
    regular = _regular(monitor.diagnosis)
    assert regular._detectors is not None  # built by the constructor
    built = _tables(regular)
    rng = np.random.default_rng(3)
    robot = fit.diagnosis_model
    for k in range(3):
        q = rng.uniform(robot.q_min, robot.q_max)
        monitor.step(k * fit.dt, q, rng.normal(0.0, 0.1, robot.nv), robot.gravity(q))
    assert regular.steps == 2  # steps 1 and 2 ran the regular kernels on those tables
    fused = monitor.diagnosis._fused
    assert fused is not None
    for got, want in zip(built, _rebuilt(regular, fused.args), strict=True):
        np.testing.assert_array_equal(got, want)


def test_a_rebase_keeps_the_tables_when_the_detectors_keep_their_arrays(
    fit: FittedDiagnosis,
) -> None:
    diag = rehearse(fit)  # returned at the step that re-based: the detectors restarted
    regular, fused = _regular(diag), diag._fused
    assert fused is not None and diag.rebases[0]
    before = regular._tab.copy()
    k = round(diag.rebases[0][0].time / fit.dt) + 1
    q = np.asarray(regular._samples[0]).copy()
    diag.measure(k, q, np.zeros_like(q))
    assert regular._detectors is fused.args  # the new arguments taken, not rebuilt
    np.testing.assert_array_equal(regular._tab, before)
    kept = _tables(regular)
    for got, want in zip(kept, _rebuilt(regular, fused.args), strict=True):
        np.testing.assert_array_equal(got, want)
