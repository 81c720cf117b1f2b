"""The campaign summary's diagnosis columns, from a manifest."""

import math
from pathlib import Path

import pandas as pd

from fdi.campaign.result import CampaignResult, diagnosis_table


def _manifest() -> pd.DataFrame:
    nan = math.nan
    rows = [
        # label, kind, detected, delay, class_correct, false alarms, fault-free s
        ("healthy", "nominal", nan, nan, nan, 1, 10.0),
        ("healthy", "nominal", nan, nan, nan, 0, 10.0),
        ("actuator_bias", "fault", 1.0, 0.002, 1.0, 0, 8.0),
        ("actuator_bias", "fault", 1.0, 0.004, 0.0, 2, 8.0),
        ("sensor_freeze", "fault", 1.0, 0.05, nan, 0, 8.0),  # detected, never isolated
        ("friction", "fault", 0.0, nan, nan, 0, 8.0),  # never detected: nothing to isolate
    ]
    df = pd.DataFrame(
        rows,
        columns=[
            "label",
            "kind",
            "metric_diagnosis_detected",
            "metric_diagnosis_delay",
            "metric_diagnosis_class_correct",
            "metric_false_alarms_count",
            "metric_false_alarms_fault_free_s",
        ],
    )
    df["status"] = "ok"
    df["duration_s"] = 10.0
    return df


def test_not_isolated_is_told_apart_from_not_applicable_and_false_alarms_are_shown():
    table = diagnosis_table(_manifest())
    bias, freeze, fric, free = (
        table[k] for k in ("actuator_bias", "sensor_freeze", "friction", "healthy")
    )
    assert bias.detected == 1.0 and abs(bias.delay_s - 0.003) < 1e-15
    assert bias.class_ok == 0.5 and bias.class_text == "50 %"
    assert bias.false_alarms == 2 and bias.false_alarm_text == "2 (450/h)"  # 2 in 16 s
    assert freeze.n_detected == 1 and freeze.n_isolated == 0
    assert freeze.class_text == "not isolated"
    assert fric.n_detected == 0 and fric.class_text == "n/a" and math.isnan(fric.delay_s)
    assert free.class_text == "n/a" and math.isnan(free.detected)
    assert free.false_alarms == 1 and free.false_alarm_text == "1 (180/h)"  # 1 in 20 s

    result = CampaignResult(root=Path("ds"), diagnosis=table)
    result.counts = {(k, "ok"): v for k, v in _manifest().groupby("label").size().items()}
    text = result.summary()
    head, *lines = text.splitlines()
    assert head.split()[-4:] == ["detected", "delay_s", "class_ok", "false_alarms"]
    row = {line.split()[0]: line for line in lines}
    assert "not isolated" in row["sensor_freeze"] and row["friction"].split()[-4] == "n/a"
    assert row["healthy"].endswith("1 (180/h)")


def test_a_manifest_without_diagnosis_gives_no_columns():
    df = _manifest().drop(columns=["metric_false_alarms_count"])
    assert diagnosis_table(df) == {}
