"""One joint convention: every output names a joint by its URDF name, ``"none"`` for none.

On arm2dof (``urdf/arm2dof.urdf``: joints ``shoulder`` and ``elbow``).
"""

from __future__ import annotations

import io
import json

import numpy as np
import pandas as pd
import pytest

import fdi
from fdi.analysis import compare, format_table
from fdi.analysis.confusion import confusion
from fdi.analysis.scoring import diagnosis_metrics
from fdi.analysis.scoring_report import diagnosis_rows, format_diagnosis
from fdi.detect.base import DetectionEvent
from fdi.errors import ConfigError
from fdi.faults import FaultClass, parse_fault, validate_faults
from fdi.records import NO_JOINT, joint_label

NAMES = ("shoulder", "elbow")
_NOMINAL = fdi.Scenario.load("arm2dof-nominal").ideal()
# 1 s runs with faults at 0.5 s: the plain residual, since the shipped adaptation's
# detectors start watching only after its 1 s settle
BASE = _NOMINAL.replace(duration=1.0, diagnosis=_NOMINAL.diagnosis.plain())
DT = 1e-3


@pytest.fixture(scope="module")
def runs(tmp_path_factory: pytest.TempPathFactory) -> list[fdi.Run]:
    """An actuator bias on the elbow, and a payload (no single joint), logged."""
    out = tmp_path_factory.mktemp("joints")
    bias = BASE.replace(name="bias", faults=(parse_fault("actuator_bias:joint=2,t=0.5,size=5"),))
    load = BASE.replace(name="load", seed=8, faults=(parse_fault("payload:t=0.5,size=20"),))
    return fdi.simulate([bias, load], log_dir=out)


def test_the_metrics_name_the_joints(runs: list[fdi.Run]) -> None:
    bias, load = runs
    assert bias.joint_names == NAMES
    (e,) = bias.metrics["diagnosis"]
    assert (e["joint"], e["detection_joint"], e["isolated_joint"]) == ("elbow",) * 3
    assert e["joint_correct"] is True
    (p,) = load.metrics["diagnosis"]
    assert p["joint"] == NO_JOINT == "none" and p["joint_correct"] is None
    for run in runs:
        assert set(run.metrics["false_alarms"]["joints"]) <= {*NAMES, "none"}
        for r in run.metrics.get("rebases", []):
            assert r["joint"] in (*NAMES, "none")
    # the isolation event's text names the joint as its field does
    iso = next(x for x in bias.events if x.kind == "isolation")
    assert iso.joint == "elbow" and iso.message.startswith(f"{iso.channel} on joint elbow ")
    det = next(x for x in bias.events if x.kind == "detection" and x.joint == "elbow")
    assert det.message.endswith(" on joint elbow")


def test_tables_and_csvs_name_the_joints(runs: list[fdi.Run]) -> None:
    bias, load = runs
    labels = [r["label"] for r in compare({"bias": bias})]
    for name in NAMES:
        assert f"{name} RMSE" in labels and f"{name} torque RMS" in labels
    text = format_table(compare({"bias": bias}))
    assert "elbow RMSE (mrad)" in text and "Joint 2" not in text
    rows = diagnosis_rows({"bias": bias, "load": load})
    assert [(r["fault"], r["joint"]) for r in rows] == [("actuator_bias", "elbow"),
                                                       ("payload", "none")]  # fmt: skip
    assert rows[0]["isolated"].endswith(" elbow")
    assert "actuator_bias  elbow" in format_diagnosis({"bias": bias})
    table = pd.read_csv(io.StringIO(confusion(runs, "joint").to_csv(index=False)))
    pairs = set(zip(table["true"], table["isolated"], strict=True))
    assert ("elbow", "elbow") in pairs and {t for t, _ in pairs} == {"elbow", "none"}


def test_the_log_round_trip_keeps_the_names(runs: list[fdi.Run]) -> None:
    for run in runs:
        back = fdi.load_run(run.path)
        assert back.metrics == json.loads(json.dumps(run.metrics))
        assert back.metrics["diagnosis"][0]["joint"] in ("elbow", "none")
        assert [(e.kind, e.joint, e.message) for e in back.events] == [
            (e.kind, e.joint, e.message) for e in run.events
        ]
        # the tables read from the log are those of the run in memory
        assert diagnosis_rows({"r": back}) == diagnosis_rows({"r": run})
        pd.testing.assert_frame_equal(confusion([back], "joint"), confusion([run], "joint"))


# -- the scoring, on hand-made events -------------------------------------------------------


def _faults(arm2dof: fdi.Robot, *specs: str):  # noqa: ANN202
    return validate_faults(list(specs), arm2dof, duration=4.0, dt=DT)


def _det(time: float, joint: int) -> DetectionEvent:
    return DetectionEvent(time=time, joint=joint, statistic=9.0, threshold=5.0, detector="cusum")


def _score(faults, dets, isos=()):  # noqa: ANN001, ANN202
    t = np.arange(4000) * DT
    return diagnosis_metrics(faults, dets, isos, t=t, dt=DT, duration=4.0, joint_names=NAMES)


def test_not_detected_not_isolated_and_no_joint_read_none(arm2dof: fdi.Robot) -> None:
    fs = _faults(
        arm2dof,
        "actuator_bias:joint=2,t=1.0,duration=0.5,size=5",  # detected, never isolated
        "sensor_bias:joint=1,t=2.0,duration=0.5,size=0.01",  # never detected
        "payload:t=3.0,size=1",  # no single joint, isolated to a class only
    )
    isos = [{"time": 3.1, "joint": 0, "fault_class": "model_change"}]
    out = _score(fs, [_det(1.01, 2), _det(3.05, 0), _det(0.5, 0)], isos)
    a, s, p = out["diagnosis"]
    assert (a["joint"], a["detection_joint"], a["isolated_joint"]) == ("elbow", "elbow", "none")
    assert a["isolated_class"] is None and a["joint_correct"] is None
    assert (s["joint"], s["detection_joint"], s["isolated_joint"]) == ("shoulder", "none", "none")
    assert (p["joint"], p["detection_joint"], p["isolated_joint"]) == ("none", "none", "none")
    assert p["isolated_class"] == "model_change" and p["joint_correct"] is None
    # a χ² alarm (joint 0) before every onset: a false alarm of no single joint
    assert out["false_alarms"]["joints"] == ["none"]


def test_an_isolation_may_name_its_joint_and_a_wrong_one_is_refused(arm2dof: fdi.Robot) -> None:
    fs = _faults(arm2dof, "actuator_bias:joint=1,t=1.0,duration=0.5,size=5")
    by_name = [{"time": 1.05, "joint": "shoulder", "fault_class": FaultClass.ACTUATOR}]
    by_number = [{"time": 1.05, "joint": 1, "fault_class": FaultClass.ACTUATOR}]
    one, two = _score(fs, [_det(1.01, 1)], by_name), _score(fs, [_det(1.01, 1)], by_number)
    assert one == two and one["diagnosis"][0]["isolated_joint"] == "shoulder"
    assert one["diagnosis"][0]["joint_correct"] is True
    wrong = [{"time": 1.05, "joint": "wrist", "fault_class": "actuator"}]
    with pytest.raises(ConfigError, match=r"isolations\[0\].joint: no joint 'wrist'; valid: "
                       r"shoulder, elbow"):  # fmt: skip
        _score(fs, [_det(1.01, 1)], wrong)
    with pytest.raises(ConfigError, match=r"joint 3 is not one of 0..2 \(shoulder, elbow\)"):
        _score(fs, [_det(1.01, 3)])
    elbow = _faults(arm2dof, "actuator_bias:joint=2,t=1.0,duration=0.5,size=5")
    with pytest.raises(ConfigError, match=r"faults\[0\].joint: joint index 1 .* the 1 joint"):
        diagnosis_metrics(
            elbow, [], t=np.arange(4000) * DT, dt=DT, duration=4.0, joint_names=("shoulder",)
        )


def test_joint_label_reads_names_and_the_numbers_of_older_logs() -> None:
    assert [joint_label(NAMES, j) for j in ("elbow", "none", 2, 1, 0, None)] == [
        "elbow", "none", "elbow", "shoulder", "none", "none",
    ]  # fmt: skip
    with pytest.raises(ValueError, match=r"joint 3 is not one of 1..2 \(shoulder, elbow\)"):
        joint_label(NAMES, 3)
