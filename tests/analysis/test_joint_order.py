"""Tables list joints in the robot's order (arm2dof: shoulder, elbow), ``"none"`` last.

Alphabetically ``"elbow"`` sorts before ``"shoulder"``; these tables must not.
"""

from __future__ import annotations

import io

import pandas as pd
import pytest

from fdi.analysis import evaluation as ev
from fdi.analysis.joint_order import joint_order, joints_in_order, sort_by_joint

NAMES = ("shoulder", "elbow")


def test_joint_order_puts_the_robots_joints_first_and_none_last() -> None:
    assert joint_order(NAMES) == ("shoulder", "elbow", "none")
    assert joint_order(NAMES, ["none", "wrist", "elbow", "base"]) == (
        "shoulder", "elbow", "base", "wrist", "none",
    )  # fmt: skip
    assert joints_in_order(["none", "elbow", "shoulder", "elbow"], NAMES) == [
        "shoulder", "elbow", "none",
    ]  # fmt: skip
    # without names: the order of first appearance, "none" last
    assert joints_in_order(["elbow", "none", "shoulder"]) == ["elbow", "shoulder", "none"]


def _faults() -> pd.DataFrame:
    """Score rows of two detectors, faults on none, elbow and shoulder (alphabetical order)."""
    rows = []
    for det in ("glr", "cusum"):
        for joint, kind in (("none", "payload"), ("elbow", "actuator_bias"),
                            ("shoulder", "actuator_bias")):  # fmt: skip
            for size, hit in ((1.0, False), (2.0, True)):
                rows.append(
                    dict(detector=det, factor=1.0, run=f"{joint}-{size}", type=kind,
                         fault_class="actuator", joint=joint, size=size, detected=hit,
                         in_time=hit, delay=0.01 if hit else float("nan"), n_detections=int(hit),
                         blind_s=0.0)
                )  # fmt: skip
    return pd.DataFrame(rows, columns=list(ev.FAULT_COLUMNS))


def test_detection_table_follows_the_joint_order_and_keeps_it_through_csv() -> None:
    det = ev.detection_probability(_faults(), by=("detector", "joint", "size"), joint_names=NAMES)
    want = [(d, j, s) for d in ("cusum", "glr") for j in ("shoulder", "elbow", "none")
            for s in (1.0, 2.0)]  # fmt: skip
    assert list(zip(det["detector"], det["joint"], det["size"], strict=True)) == want
    assert det["probability"].tolist() == [0.0, 1.0] * 6
    back = pd.read_csv(io.StringIO(det.to_csv(index=False)))
    assert list(zip(back["detector"], back["joint"], back["size"], strict=True)) == want
    # without the robot's order: names as strings, "none" still last
    alone = ev.detection_probability(_faults(), by=("joint",))
    assert alone["joint"].tolist() == ["elbow", "shoulder", "none"]
    # the default grouping (detector, type, joint, size): joints ordered inside each type
    full = ev.detection_probability(_faults(), joint_names=NAMES)
    cusum = full[full["detector"] == "cusum"]
    assert list(zip(cusum["type"], cusum["joint"], strict=True)) == [
        ("actuator_bias", "shoulder"), ("actuator_bias", "shoulder"),
        ("actuator_bias", "elbow"), ("actuator_bias", "elbow"), ("payload", "none"),
        ("payload", "none"),
    ]  # fmt: skip


def test_mdf_and_delays_follow_the_joint_order() -> None:
    faults = _faults()
    det = ev.detection_probability(faults, by=("detector", "type", "joint", "size"),
                                   joint_names=NAMES)  # fmt: skip
    mdf = ev.minimum_detectable_fault(det, joint_names=NAMES)
    assert list(zip(mdf["detector"], mdf["joint"], strict=True)) == [
        ("cusum", "shoulder"), ("cusum", "elbow"), ("cusum", "none"),
        ("glr", "shoulder"), ("glr", "elbow"), ("glr", "none"),
    ]  # fmt: skip
    # p goes 0 -> 1 from size 1 to 2: 50 % at the geometric mean, interpolated in log size
    assert mdf["size_50"].tolist() == pytest.approx([2.0**0.5] * 6)
    d = ev.delays(faults, by=("joint",), joint_names=NAMES)
    assert d["joint"].tolist() == ["shoulder", "elbow", "none"] and d["n"].tolist() == [2, 2, 2]
    cdf = ev.delay_cdf(faults, by=("joint",), joint_names=NAMES)
    assert list(dict.fromkeys(cdf["joint"])) == ["shoulder", "elbow", "none"]


def test_sort_by_joint_orders_every_joint_column_and_leaves_others_as_pandas_does() -> None:
    df = pd.DataFrame(
        {"true": ["none", "elbow", "shoulder", "elbow", "shoulder"],
         "isolated": ["none", "none", "elbow", "elbow", "shoulder"], "count": [1, 2, 3, 4, 5]}
    )  # fmt: skip
    out = sort_by_joint(df, ("true", "isolated"), NAMES)
    assert list(zip(out["true"], out["isolated"], strict=True)) == [
        ("shoulder", "shoulder"), ("shoulder", "elbow"), ("elbow", "elbow"), ("elbow", "none"),
        ("none", "none"),
    ]  # fmt: skip
    assert out.index.tolist() == list(range(5))
