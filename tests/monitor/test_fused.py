"""The fused step (:mod:`fdi.monitor.fused`, :mod:`fdi.monitor.regular`) against the parts.

With ``[diagnosis] compiled = true`` the diagnosis runs each regular step in three
kernel calls around one RNEA call (:class:`fdi.monitor.regular.RegularStep`), and
a step those do not cover in one kernel call each for its observers, its command
and its detectors; ``BatchDiagnosis(..., fused=False)`` makes one call per part
(the kernels of :mod:`fdi.monitor.compiled`, themselves tested against numpy in
``test_compiled.py`` and ``test_compiled_steps.py``). Over runs with faults, a
lost measurement, a missed sample, re-basing (on a joint and on a payload), the
model adaptation and the motion normalisation, every output, statistic, alarm and
event agrees bit for bit, in a recorded run and streaming as :class:`fdi.Monitor`
steps it. (The default suite's ``test_compiled.py`` compares the fused compiled
step with numpy.)"""

from __future__ import annotations

import numpy as np
import pytest

import fdi
from fdi.faults import parse_fault
from fdi.monitor.fitted import FittedDiagnosis, fit_scenario
from fdi.monitor.pipeline import BatchDiagnosis
from fdi.monitor.regular import _table

PANDA = fdi.Scenario.load("panda-nominal").replace(
    duration=1.8,
    faults=(
        parse_fault("actuator_bias:joint=2,t=1.3,size=5"),
        parse_fault("sensor_dropout:joint=4,t=1.6,duration=0.01"),
    ),
)


def _diagnosis(fit: FittedDiagnosis, n: int | None, fused: bool) -> BatchDiagnosis:
    return BatchDiagnosis(
        fit.spec,
        fit.diagnosis_model,
        fit.noise,
        dt=fit.dt,
        n_steps=n,
        batch=1,
        calibration=fit.calibration,
        velocity_weight=fit.velocity_weight,
        friction=fit.friction,
        fused=fused,
    )


def _step(diag: BatchDiagnosis, run: fdi.Run, missed: int) -> None:
    """Step ``run``'s samples as the loop does; step ``missed`` as a lost sample, torque held."""
    nan = np.full((1, diag.nv), np.nan)
    tau = run.tau_cmd[0][None]
    for k in range(len(run.t)):
        q, v = run.q_meas[k][None], run.v_meas[k][None]
        if k == missed:
            q, v = nan, nan
        else:
            diag.check_validity(k, np.isfinite(q) & np.isfinite(v))
            tau = run.tau_cmd[k][None]
        diag.measure(k, q, v)
        diag.command(k, tau)
    diag.finish(len(run.t))


@pytest.mark.slow
def test_the_fused_step_equals_a_kernel_call_per_part_on_the_panda() -> None:
    run = fdi.simulate(PANDA)
    kinds = [e.kind for e in run.events]
    # both faults isolated (the dropout's through the validity check), the bias re-based
    assert kinds.count("isolation") == 2 and "rebase" in kinds
    fit = fit_scenario(PANDA)
    assert fit.spec.adaptation.enabled and fit.spec.rebase.enabled and fit.spec.compiled
    fused, parts = (_diagnosis(fit, len(run.t), f) for f in (True, False))
    # the kernels the fused step replaces are in use: the observers, all four detectors
    assert fused._observe is not None and fused._fused is not None
    assert sorted(fused._fused.fused) == [0, 1, 2, 3] and fused._fused.rest == []
    assert parts._observe is None and parts._fused is None and parts._regular is None
    missed = int(round(1.0 / fit.dt))  # a missed sample once the detectors watch
    for diag in (fused, parts):
        _step(diag, run, missed)
    assert fused.outputs.keys() == parts.outputs.keys()
    for name, x in fused.outputs.items():
        np.testing.assert_array_equal(x, parts.outputs[name], err_msg=name)
    for name, a in fused.alarms.items():
        np.testing.assert_array_equal(a, parts.alarms[name], err_msg=name)
    assert fused.detections(0) == parts.detections(0)
    assert fused.isolations == parts.isolations and fused.rebases == parts.rebases
    assert len(fused.rebases[0]) >= 1 and len(fused.detections(0)) >= 2
    # the missed sample is a lost one: no consistency residual, no Kalman correction
    assert np.isnan(fused.consistency[missed]).all() and np.isnan(fused.nis[missed]).all()
    # every step after the first was a regular one (the re-base is on a joint offset)
    assert fused._regular is not None and fused._regular.steps == len(run.t) - 1


@pytest.mark.slow
def test_the_fused_step_equals_a_kernel_call_per_part_on_two_joints() -> None:
    base = fdi.Scenario.load("arm2dof-nominal")
    scenario = base.replace(
        duration=1.6, faults=(parse_fault("actuator_bias:joint=1,t=1.2,size=5"),)
    )
    run = fdi.simulate(scenario)
    fit = fit_scenario(scenario)
    fused, parts = (_diagnosis(fit, len(run.t), f) for f in (True, False))
    assert fused._fused is not None and fused._observe is not None
    # the identified model's friction and the motion normalisation, in the regular step
    assert fit.friction is not None and fused._scale is not None
    for diag in (fused, parts):
        _step(diag, run, missed=1300)
    assert fused._regular is not None and fused._regular.steps == len(run.t) - 1
    for name, x in fused.outputs.items():
        np.testing.assert_array_equal(x, parts.outputs[name], err_msg=name)
    assert fused.detections(0) == parts.detections(0) != []
    assert fused.isolations == parts.isolations


@pytest.mark.slow
def test_a_payload_re_base_leaves_the_regular_step_for_the_fused_calls_bit_for_bit() -> None:
    scenario = fdi.Scenario.load("panda-nominal").replace(
        duration=2.0, faults=(parse_fault("payload:t=1.3,size=2"),)
    )
    run = fdi.simulate(scenario)
    fit = fit_scenario(scenario)
    fused, parts = (_diagnosis(fit, len(run.t), f) for f in (True, False))
    for diag in (fused, parts):
        _step(diag, run, missed=-1)
    (rebase,) = fused.rebases[0]
    assert rebase.unit == "kg" and rebase.joint == 0
    # regular up to the re-base on the payload, the fused calls from the step after it
    assert fused._regular is not None
    assert fused._regular.steps == int(round(rebase.time / fit.dt))
    for name, x in fused.outputs.items():
        np.testing.assert_array_equal(x, parts.outputs[name], err_msg=name)
    assert fused.detections(0) == parts.detections(0)
    assert fused.isolations == parts.isolations and fused.rebases == parts.rebases


@pytest.mark.slow
def test_the_streaming_regular_step_equals_a_kernel_call_per_part_at_every_step() -> None:
    """As :class:`fdi.Monitor` steps it: one row, the last step kept, events as they come."""
    run = fdi.simulate(PANDA)
    fit = fit_scenario(PANDA)
    fused, parts = (_diagnosis(fit, None, f) for f in (True, False))
    nan = np.full((1, fused.nv), np.nan)
    for k in range(len(run.t)):
        q, v = (nan, nan) if k == 1500 else (run.q_meas[k][None], run.v_meas[k][None])
        for diag in (fused, parts):
            diag.check_validity(k, np.isfinite(q) & np.isfinite(v))
            diag.measure(k, q, v)
            diag.command(k, run.tau_cmd[k][None])
        for name, x in fused.outputs.items():
            np.testing.assert_array_equal(x, parts.outputs[name], err_msg=f"{name} at {k}")
        assert fused.detection_count(0) == parts.detection_count(0)
    assert fused._regular is not None and fused._regular.steps == len(run.t) - 1
    assert fused.detections(0) == parts.detections(0) != []
    assert fused.isolations == parts.isolations and fused.rebases == parts.rebases != [[]]


def test_a_kernel_table_names_the_array_that_does_not_fit() -> None:
    layout = ("f2 raw", "b1 measured")
    tab = _table(layout, [np.zeros((2, 3)), np.ones(4, dtype=bool)])
    raw = np.zeros((2, 3))
    assert tab.shape == (2, 5) and tab[1, 1:].tolist() == [4, 0, 0, 0]
    assert _table(layout, [raw, np.ones(4, dtype=bool)])[0, 0] == raw.ctypes.data
    with pytest.raises(TypeError, match="measured: must be a C-contiguous 1-d bool array"):
        _table(layout, [raw, np.ones(4)])
    with pytest.raises(TypeError, match="raw: must be a C-contiguous 2-d float64"):
        _table(layout, [np.zeros((3, 2)).T, np.ones(4, dtype=bool)])
    with pytest.raises(TypeError, match="the table holds 2 arrays, got 1"):
        _table(layout, [raw])
