"""The isolation benchmarks: grouped scores on hand-made rows, a recording of an independent arm."""

from __future__ import annotations

import importlib
import sys
from pathlib import Path
from typing import Any

import pytest

_BENCH = Path(__file__).resolve().parents[2] / "benchmarks"


@pytest.fixture(scope="module")
def bench():  # noqa: ANN201
    sys.path.insert(0, str(_BENCH))  # the benchmarks import each other by module name
    try:
        yield importlib.import_module("isolation"), importlib.import_module("isolation_recording")
    finally:
        sys.path.remove(str(_BENCH))


def _row(
    true: str, isolated: str | None, low: bool = False, joint_ok: bool = True
) -> dict[str, Any]:
    return dict(
        family="f", type="t", fault_class=true, joint="elbow", size=1.0, detected=True,
        isolated_class=isolated, isolated_joint="elbow", confidence=0.5, low_confidence=low,
        margin=0.1 if low else 0.4, joint_correct=joint_ok,
    )  # fmt: skip


def test_scores_count_the_tied_pair_as_right(bench) -> None:
    iso, _ = bench
    rows = [
        _row("external", "actuator"),  # the tied pair: right when grouped
        _row("actuator", "actuator"),
        _row("sensor", "actuator", joint_ok=False),  # wrong either way
        _row("external", "sensor", low=True),  # wrong, and flagged
        {**_row("actuator", None), "detected": False},  # not detected: not scored
    ]
    s = iso.score(rows)
    assert s["detected"] == 4
    assert (s["class"]["k"], s["grouped"]["k"], s["joint"]["k"]) == (1, 2, 3)
    assert s["grouped"]["share"] == 0.5
    # the low-confidence isolation is left out of the confident share: 2 of 3
    assert (s["low_confidence"]["k"], s["confident_grouped"]["k"]) == (1, 2)
    assert s["confident_grouped"]["n"] == 3
    assert s["isolated_as"] == {"actuator": 3, "sensor": 1}


@pytest.mark.slow
def test_independent_arms_elbow_step_is_not_a_sensor_fault(bench, tmp_path: Path) -> None:
    # a 4 N·m external step on the elbow of an arm simulated in continuous time outside
    # the toolkit, diagnosed from a jittered 500 Hz recording: a torque on the elbow (the
    # Euler inconsistency, w = 1, would read its acceleration as a sensor fault)
    import numpy as np

    import fdi
    from fdi.faults import FaultClass
    from fdi.ros2.diagnose import diagnose

    _, rec = bench
    arm = rec.Independent()
    rng = np.random.default_rng(21)
    t = rec.stamps(30.0, rng)
    nominal = rec.write(tmp_path / "n", arm.names, t, arm.run(30.0, None, 21, t), rng)
    fault = fdi.parse_fault("external_step:t=5.0,size=4.0,joint=2,duration=1.0")
    rng = np.random.default_rng(100)
    t = rec.stamps(10.0, rng)
    path = rec.write(tmp_path / "f", arm.names, t, arm.run(10.0, fault, 100, t), rng)
    res = diagnose(path, "arm2dof", nominal=nominal)
    iso = next(x for x in res.isolations if x.time >= 5.0)
    assert iso.joint == 2
    assert iso.fault_class in (FaultClass.ACTUATOR, FaultClass.EXTERNAL), iso
