"""The robust residual evaluation in the closed loop: drift tracked, faults still found, re-basing.

On ``arm2dof-nominal``'s arm within the identified model's family (its drawn inertias
and friction, the observers reading the command: :meth:`fdi.Scenario.within_model_family`)
with its identified model, thresholds calibrated on four fault-free runs with the option
under test on: the mechanisms against exact numbers. The shipped sensing and friction
are measured by ``benchmarks/operation.py --diagnosis``.
"""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

import fdi
from fdi.faults import FaultSpec, FaultType
from fdi.monitor.adaptation import AdaptationSpec
from fdi.monitor.rebase import RebaseSpec
from fdi.scenario import Scenario
from fdi.sim.fit import calibrate_scenario
from fdi.sim.identification import identify_scenario

pytestmark = pytest.mark.slow

#: The elbow's effort limit, N·m (urdf/arm2dof.urdf), and a step of 3 % of it.
ELBOW_EFFORT = 90.59
STEP = 0.03 * ELBOW_EFFORT


@pytest.fixture(scope="module")
def identified(tmp_path_factory: pytest.TempPathFactory) -> Scenario:
    """``arm2dof-nominal`` with its model identified (once per module) in a file.

    The plain residual (the base's robust options off): each test turns on the one it tests.
    """
    base = Scenario.load("arm2dof-nominal").within_model_family()
    path = identify_scenario(base).save(tmp_path_factory.mktemp("model") / "model.toml")
    return base.replace(diagnosis=dataclasses.replace(base.diagnosis.plain(), model=str(path)))


def _calibrated(base: Scenario, tmp_path, **options) -> Scenario:
    diag = dataclasses.replace(base.diagnosis, calibration_runs=4, **options)
    s = base.replace(diagnosis=diag)
    path = calibrate_scenario(s).save(tmp_path / "calibration.toml")
    return s.replace(diagnosis=dataclasses.replace(diag, calibration=str(path)))


def _primary_detections(run: fdi.Run, primary: str) -> list[float]:
    return [e.time for e in run.events if e.kind == "detection" and e.detector == primary]


def test_rebasing_after_a_payload_restores_a_quiet_residual_and_finds_a_later_step(
    identified, tmp_path
):
    s = _calibrated(identified, tmp_path, rebase=RebaseSpec(enabled=True))
    faults = (
        FaultSpec(type=FaultType.PAYLOAD, t=3.0, size=0.5),
        FaultSpec(type=FaultType.ACTUATOR_BIAS, t=6.0, joint=2, size=STEP),
    )
    runs = fdi.simulate([s.replace(name=f"r{i}", seed=300 + i, faults=faults) for i in range(4)])
    for run in runs:
        first, second = run.metrics["rebases"][:2]
        # the payload, estimated within 5 %, re-based 0.2 s after its detection
        assert first["unit"] == "kg" and first["class"] == "model_change"
        assert first["estimate"] == pytest.approx(0.5, rel=0.05)
        assert first["time"] == pytest.approx(first["detection_time"] + 0.2, abs=1.5e-3)
        # blind: in alarm from the detection to the re-base
        blind = first["time"] - first["detection_time"]
        assert run.metrics["diagnosis"][0]["blind_s"] == pytest.approx(blind, abs=5e-3)
        # quiet again: the elbow's residual after the re-base as before the payload
        r = run.residual[:, 1]
        k0, k1 = int(round(first["time"] / s.dt)) + 1, 6000
        before = r[500:3000]
        assert abs(r[k0:k1].mean()) < 0.5 * before.std()
        assert r[k0:k1].std() < 1.5 * before.std()
        dets = _primary_detections(run, s.diagnosis.primary)
        assert not [t for t in dets if first["time"] < t < 6.0]
        # the step 3 s later is found within 200 ms, and re-based on as a torque of ~STEP
        after = [t - 6.0 for t in dets if t >= 6.0]
        assert after and after[0] <= 0.2
        assert second["joint"] == "elbow" and second["estimate"] == pytest.approx(STEP, rel=0.05)


def _drift(joints: tuple[int, ...], steps: int, until: float, viscous: tuple[float, ...]):
    """A slow friction rise as ``steps`` small friction faults spread over ``[0.5, until]`` s."""
    times = np.linspace(0.5, until, steps)
    return tuple(
        FaultSpec(type=FaultType.FRICTION, t=float(t), joint=j, viscous=viscous[j - 1] / steps)
        for t in times
        for j in joints
    )


def test_adaptation_tracks_a_slow_friction_drift_without_alarms_and_finds_a_step(
    identified, tmp_path
):
    # viscous friction rising by 5 % of the true arm's (16.3, 5.2 N·m·s/rad) over 9 s, with
    # a forgetting time of 1 s: the time scales of 5 % in 3 minutes at T = 20 s (a joint's
    # warm-up takes tens of minutes)
    drift = _drift((1, 2), 60, 9.5, (0.05 * 16.3, 0.05 * 5.2))
    adaptation = AdaptationSpec(enabled=True, forgetting_time=1.0)
    adapted = _calibrated(identified, tmp_path, adaptation=adaptation)
    plain = _calibrated(identified, tmp_path / "plain")
    primary = adapted.diagnosis.primary
    step = FaultSpec(type=FaultType.ACTUATOR_BIAS, t=6.0, joint=2, size=STEP)
    rows = [(s, f, i) for s in (adapted, plain) for f in (drift, (*drift, step)) for i in range(3)]
    runs = fdi.simulate(
        [s.replace(name=f"d{n}", seed=500 + i, faults=f) for n, (s, f, i) in enumerate(rows)]
    )
    alarms = {"adapted": 0, "plain": 0}
    for (s, f, _), run in zip(rows, runs, strict=True):
        dets = _primary_detections(run, primary)
        label = "adapted" if s is adapted else "plain"
        if len(f) == len(drift):  # the drift alone
            alarms[label] += len(dets)
        elif s is adapted:
            after = [t - 6.0 for t in dets if t >= 6.0]
            assert after and after[0] <= 0.2, dets
    assert alarms["adapted"] == 0
    assert alarms["plain"] >= 3  # the same drift alarms without the adaptation


def test_the_shipped_robust_options_find_a_bias_3_s_after_a_payload_within_the_deadline(
    identified, tmp_path
):
    shipped = Scenario.load("arm2dof-nominal").diagnosis
    assert shipped.adaptation.enabled and shipped.rebase.enabled
    s = _calibrated(
        identified,
        tmp_path,
        adaptation=shipped.adaptation,
        normalisation=shipped.normalisation,
        rebase=shipped.rebase,
    )
    faults = (
        FaultSpec(type=FaultType.PAYLOAD, t=3.0, size=0.5),
        FaultSpec(type=FaultType.ACTUATOR_BIAS, t=6.0, joint=2, size=STEP),
    )
    runs = fdi.simulate([s.replace(name=f"p{i}", seed=700 + i, faults=faults) for i in range(2)])
    for run in runs:
        payload, bias = run.metrics["diagnosis"]
        assert payload["detected"] and payload["isolated_class"] == "model_change"
        # re-based 0.2 s after the payload's detection: blind for that long only
        assert 0.19 <= payload["blind_s"] <= 0.25
        # the 3 % elbow bias 3 s later: found within 200 ms and isolated on the elbow
        assert bias["in_time"] and 0.0 <= bias["delay"] <= 0.2, bias
        assert bias["isolated_joint"] == "elbow"
