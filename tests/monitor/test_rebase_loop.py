"""Re-basing in the closed loop: a payload picked up and put down, a second fault after one.

On ``arm2dof-nominal``'s arm within the identified model's family
(:meth:`fdi.Scenario.within_model_family`) with its identified model and thresholds
calibrated on four fault-free runs with ``[diagnosis.rebase]`` on. The payload is
the operation campaign's payload family's fault (``datasets/campaigns/
arm2dof-operation.toml``: 0.5 kg picked up at 3 s, put down at 7 s). The shipped
sensing and friction are measured by ``benchmarks/rebase.py``.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Iterator

import numpy as np
import pytest

import fdi
from fdi.faults import FaultSpec, FaultType
from fdi.monitor.rebase import RebaseSpec
from fdi.scenario import Scenario
from fdi.sim.fit import calibrate_scenario
from fdi.sim.identification import Identifier
from fdi.sim.prepare import RobotCache

pytestmark = pytest.mark.slow

#: The joints' effort limits, N·m (urdf/arm2dof.urdf).
EFFORT = (286.2, 90.59)
#: The residual's RMS after a re-base, over its RMS before the payload, at most.
QUIET = 1.5
#: Left out after a re-base, s: the filtered correction's start.
SETTLE = 0.05


@pytest.fixture(scope="module")
def rebased(tmp_path_factory) -> Iterator[Scenario]:
    """``arm2dof-nominal`` identified, calibrated on 4 runs with re-basing on (alone)."""
    identifier = Identifier(RobotCache())  # its model file lives as long as it does
    base = identifier(Scenario.load("arm2dof-nominal").within_model_family())
    diag = dataclasses.replace(
        base.diagnosis.plain(), calibration_runs=4, rebase=RebaseSpec(enabled=True)
    )
    s = base.replace(diagnosis=diag)
    path = calibrate_scenario(s).save(tmp_path_factory.mktemp("rebase") / "calibration.toml")
    yield s.replace(diagnosis=dataclasses.replace(diag, calibration=str(path)))
    del identifier


def _primary(run: fdi.Run, primary: str) -> list[float]:
    return [e.time for e in run.events if e.kind == "detection" and e.detector == primary]


def _rms(x: np.ndarray) -> np.ndarray:
    return np.sqrt(np.mean(x * x, axis=0))


def test_a_payload_put_down_is_re_based_on_again_and_the_residual_is_quiet(rebased) -> None:
    s = rebased
    pick = FaultSpec(type=FaultType.PAYLOAD, t=3.0, duration=4.0, size=0.5)
    runs = fdi.simulate([s.replace(name=f"p{i}", seed=500 + i, faults=(pick,)) for i in range(3)])
    for run in runs:
        m = run.metrics
        first, second = m["rebases"]  # exactly two: the pick-up and the put-down
        # both payload changes at the tool: +0.5 kg, then back to none
        assert (first["class"], first["joint"], first["unit"]) == ("model_change", "none", "kg")
        assert (second["class"], second["joint"], second["unit"]) == ("model_change", "none", "kg")
        assert first["estimate"] == pytest.approx(0.5, rel=0.05)
        assert 3.0 < first["time"] < 3.4 and 7.0 < second["time"] < 7.4
        # all of it put down: the model carries none (RELEASE_WHOLE)
        assert second["estimate"] == -first["estimate"]
        # quiet after each re-base: the residual's RMS within QUIET x its RMS before
        r, dt = np.asarray(run.residual), s.dt
        ref = _rms(r[int(0.5 / dt) : int(3.0 / dt)])
        held = r[int(round((first["time"] + SETTLE) / dt)) : int(7.0 / dt)]
        after = r[int(round((second["time"] + SETTLE) / dt)) :]
        assert np.all(_rms(held) < QUIET * ref) and np.all(_rms(after) < QUIET * ref)
        # and no alarm of the decision's detector after either re-base
        dets = _primary(run, s.diagnosis.primary)
        assert not [t for t in dets if first["time"] < t < 7.0 or t > second["time"]]
        assert m["false_alarms"]["count"] == 0
        # the put-down's alarms are late alarms of the payload, in its release window
        e = m["diagnosis"][0]
        assert e["release_end"] is not None and e["release_end"] > second["time"]
        assert m["late_alarms"]["count"] >= 1
        assert all(7.0 <= t < e["release_end"] for t in m["late_alarms"]["times"])
        # blind time: in alarm from each detection to its re-base, about 0.2 s each
        blind = (first["time"] - first["detection_time"]) + (
            second["time"] - second["detection_time"]
        )
        assert e["blind_s"] == pytest.approx(blind, abs=0.01)
        assert m["blind_s"] == pytest.approx(e["blind_s"], abs=1e-9)


@pytest.mark.parametrize("joint", [1, 2])
def test_a_3_percent_bias_3_s_after_a_payload_is_found_within_200_ms(rebased, joint) -> None:
    s = rebased
    size = 0.03 * EFFORT[joint - 1]
    faults = (
        FaultSpec(type=FaultType.PAYLOAD, t=3.0, size=0.5),
        FaultSpec(type=FaultType.ACTUATOR_BIAS, t=6.0, joint=joint, size=size),
    )
    runs = fdi.simulate(
        [s.replace(name=f"b{i}", seed=700 + 10 * joint + i, faults=faults) for i in range(4)]
    )
    for run in runs:
        pay, bias = run.metrics["diagnosis"]
        assert pay["detected"] and pay["active_end"] < 3.4  # re-based on
        # the scored decision finds the bias within the deadline
        assert bias["detected"] and bias["in_time"] and bias["delay"] <= 0.2
        # and re-bases on it as a torque of about its size on its joint
        later = [r for r in run.metrics["rebases"] if r["detection_time"] >= 6.0]
        assert later, "no re-base on the bias"
        after = later[0]
        assert after["joint"] == ("shoulder", "elbow")[joint - 1]
        assert after["estimate"] == pytest.approx(size, rel=0.1)


def test_a_friction_change_is_re_based_on_in_the_friction_form(rebased) -> None:
    # 20 N·m·s/rad of viscous friction added on the elbow at 2 s, kept: isolated as an
    # actuator torque on the elbow, whose window the friction form explains (FRICTION_Z),
    # so re-based on as a friction change of about its size; what the residual keeps of
    # the fault's torque 20 v afterwards (the elbow moving at up to 0.42 rad/s) is below
    # 5 % of it, where a constant would keep 20 (v - v_window), above half of it
    s = rebased
    fric = FaultSpec(type=FaultType.FRICTION, t=2.0, joint=2, viscous=20.0)
    runs = fdi.simulate([s.replace(name=f"f{i}", seed=900 + i, faults=(fric,)) for i in range(3)])
    for run in runs:
        first = run.metrics["rebases"][0]
        assert (first["class"], first["joint"], first["unit"]) == (
            "model_change", "elbow", "N·m·s/rad",
        )  # fmt: skip
        assert first["estimate"] == pytest.approx(20.0, rel=0.05)
        assert abs(first["coulomb"]) < 0.5  # none injected
        assert 2.0 < first["time"] < 2.3
        event = next(e for e in run.events if e.kind == "rebase")
        assert "friction change (viscous" in event.message
        dt = s.dt
        k0, k_det = int(round((first["time"] + SETTLE) / dt)), int(first["detection_time"] / dt)
        after = np.asarray(run.residual)[k0:, 1]
        v = np.asarray(run.v_meas)[:, 1]
        fault = 20.0 * v[k0:]
        window = 20.0 * (v[k0:] - np.mean(v[k_det + 100 : k0]))  # a constant's leftover
        assert float(_rms(after)) < 0.05 * float(_rms(fault)) < 0.05 * 2.0 * float(_rms(window))
