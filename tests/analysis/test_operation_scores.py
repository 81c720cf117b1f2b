"""The operation benchmark's scores on hand-made runs (benchmarks/operation.py)."""

from __future__ import annotations

import importlib.util
import math
import sys
from pathlib import Path
from typing import Any

import pytest

_PATH = Path(__file__).resolve().parents[2] / "benchmarks" / "operation.py"


@pytest.fixture(scope="module")
def op():  # noqa: ANN201
    spec = importlib.util.spec_from_file_location("operation_benchmark", _PATH)
    assert spec is not None and spec.loader is not None
    module = importlib.util.module_from_spec(spec)
    sys.modules[spec.name] = module
    spec.loader.exec_module(module)
    return module


def _free(run: str, seconds: float, primary: int, **others: int) -> dict[str, Any]:
    return {
        "run": run,
        "family": "f",
        "status": "ok",
        "fault": None,
        "fault_free_s": seconds,
        "false_alarms": {"primary": primary, **others},
        "entry": None,
    }


def _faulty(
    run: str,
    kind: str,
    size: float,
    delay: float | None,
    *,
    joint: int | None = 1,
    fclass: str = "actuator",
    isolated: str | None = None,
    seconds: float = 9.5,
    primary: int = 0,
    low: bool = False,
    margin: float | None = None,
    joint_ok: bool | None = None,
) -> dict[str, Any]:
    return {
        "run": run,
        "family": "f",
        "status": "ok",
        "fault": {"type": kind, "class": fclass, "joint": joint, "size": size, "size_level": size},
        "fault_free_s": seconds,
        "false_alarms": {"primary": primary},
        "entry": {
            "detected": delay is not None,
            "delay": delay,
            "isolated_class": isolated,
            "fault_class": fclass,
            "class_correct": None,
            "joint_correct": joint_ok,
            "low_confidence": low,
            "margin": margin,
        },
    }


def test_no_false_alarm_in_one_hour_has_the_exact_upper_bound(op) -> None:  # noqa: ANN001
    table = op.false_alarm_table([_free("a", 3600.0, 0, cusum=0)], ["cusum"])
    # k = 0: upper = chi2_0.975(2) / 2 / T = -ln(0.025) / 1 h = 3.689 / h
    assert table["primary"]["per_hour_95"] == [0.0, pytest.approx(-math.log(0.025), rel=1e-3)]
    assert table["primary"]["per_hour_95"][1] == 3.689
    assert table["primary"]["per_hour"] == 0.0 and table["primary"]["hours"] == 1.0


def test_false_alarms_pool_the_fault_free_runs_only(op) -> None:  # noqa: ANN001
    from scipy import stats

    rows = [
        _free("a", 1800.0, 1, cusum=1, glr=4),
        _free("b", 1800.0, 2, cusum=0, glr=4),
        _faulty("c", "actuator_bias", 0.01, 0.01, primary=7),  # not fault-free operation
    ]
    table = op.false_alarm_table(rows, ["cusum", "glr"])
    p = table["primary"]
    assert (p["runs"], p["false_alarms"], p["per_hour"]) == (2, 3, 3.0)
    lo = stats.chi2.ppf(0.025, 6) / 2.0  # 3 alarms in 1 h: [chi2(2k)/2, chi2(2k+2)/2]
    hi = stats.chi2.ppf(0.975, 8) / 2.0
    assert p["per_hour_95"] == [pytest.approx(lo, rel=1e-3), pytest.approx(hi, rel=1e-3)]
    assert table["cusum"]["false_alarms"] == 1 and table["glr"]["per_hour"] == 8.0
    # a family of faulty runs only: their fault-free time counts (7 alarms in 19 s)
    only = op.false_alarm_table(rows[2:] + [_faulty("d", "payload", 0.5, 0.01)], [])
    assert only["primary"]["false_alarms"] == 7
    assert only["primary"]["per_hour"] == pytest.approx(7 / (19.0 / 3600.0), rel=1e-3)


def test_detection_within_the_deadline_and_at_all(op) -> None:  # noqa: ANN001
    rows = [
        _faulty("a", "actuator_bias", 0.01, 0.1),
        _faulty("b", "actuator_bias", 0.01, 0.3),  # found, but 100 ms late
        _faulty("c", "actuator_bias", 0.01, None),
        _faulty("d", "actuator_bias", 0.01, 0.2),  # at the deadline: within
    ]
    d = op.detection_table(op.fault_frame(rows))["actuator_bias"]
    assert (d["runs"], d["within_deadline"], d["rate"], d["detected_at_all"]) == (4, 2, 0.5, 0.75)
    # Wilson interval of 2/4: centre (p + z²/2n) / (1 + z²/n), half-width as in intervals.py
    z, n, p = 1.959963984540054, 4, 0.5
    denom = 1 + z * z / n
    half = z * math.sqrt(p * (1 - p) / n + z * z / (4 * n * n)) / denom
    centre = (p + z * z / (2 * n)) / denom
    lo, hi = centre - half, centre + half
    assert d["rate_95"] == [pytest.approx(lo, rel=1e-3), pytest.approx(hi, rel=1e-3)]
    assert d["median_delay_ms"] == 200.0  # median of 100, 300, 200 ms


def test_the_mdf_stays_above_the_level_interpolated_in_log_size(op) -> None:  # noqa: ANN001
    rows = []
    # actuator bias on joint 1: 0/2 at 0.1 %, 2/2 at 1 % and 10 % of effort
    for i, (size, delay) in enumerate(
        [(0.001, None), (0.001, None), (0.01, 0.05), (0.01, 0.05), (0.1, 0.01), (0.1, 0.01)]
    ):
        rows.append(_faulty(f"b{i}", "actuator_bias", size, delay, isolated="external"))
    # sensor bias on joint 2: every size found (≤ the smallest), one isolated as actuator
    for i, size in enumerate([2e-5, 2e-4]):
        rows.append(
            _faulty(f"s{i}", "sensor_bias", size, 0.0, joint=2, fclass="sensor",
                    isolated="sensor" if i else "actuator")
        )  # fmt: skip
    # collision (the facts name its sizing joint): 1 of 2 at the largest size only
    for i, (size, delay) in enumerate([(1.0, None), (10.0, 0.05), (10.0, None)]):
        rows.append(_faulty(f"c{i}", "collision", size, delay, joint=2, fclass="external"))
    table = {(m["type"], m["joint"]): m for m in op.mdf_table(op.fault_frame(rows))}
    bias = table["actuator_bias", 1]
    assert bias["unit"] == "% effort" and bias["sizes"] == [0.1, 1.0, 10.0]
    # log s95 = log 0.1 % + 0.95 (log 1 % - log 0.1 %): 10^-0.05 % of effort
    assert bias["mdf_95"] == pytest.approx(10**-0.05, rel=1e-3)
    assert bias["mdf_50"] == pytest.approx(10**-0.5, rel=1e-3)
    assert bias["mdf_95_where"] == "interpolated"
    # twice 0.89 % is 1.78 %: the grid size above is 10 %, isolated as external: one group
    assert bias["isolation_at_2x_mdf_95"] == {
        "size": 10.0, "n_detected": 2, "class_accuracy": 1.0, "low_confidence": 0,
    }  # fmt: skip
    sensor = table["sensor_bias", 2]
    assert sensor["unit"] == "mrad" and sensor["mdf_95"] == 0.02
    assert sensor["mdf_95_where"] == "below_grid" and op._size(0.02, "below_grid") == "≤ 0.02"
    hit = table["collision", None]
    assert hit["mdf_95"] is None and hit["mdf_95_where"] == "above_grid"
    assert op._size(None, "above_grid") == "—"
    assert hit["mdf_50"] == 10.0  # 0 at 1 N, 1/2 at 10 N: the level reached at 10 N
    # isolation over every detection: 2 bias (external: one group with actuator), 2 sensor
    # (one right), 1 collision (not isolated)
    iso = op.isolation_table(op.fault_frame(rows))
    assert (iso["n_detected"], iso["class_accuracy"]) == (7, round(5 / 7, 4))


def test_the_page_gets_the_tables_between_its_markers(op, tmp_path: Path) -> None:  # noqa: ANN001
    page = tmp_path / "page.md"
    page.write_text(f"# Title\n\ntext\n\n{op.BEGIN}\nold table\n{op.END}\n\nafter\n")
    report = {
        "robot": "arm2dof",
        "commit": "abc1234",
        "command": "python benchmarks/operation.py --quick",
        "fit": {"scenario": "arm2dof-nominal"},
        "primary": "cusum",
        "deadline_s": 0.2,
        "hours_per_family": 0.25,
        "quick": True,
        "detectors": ["cusum"],
        "families": {
            "slow": op.family_report(
                [_free("a", 3600.0, 0, cusum=0), _faulty("b", "actuator_bias", 0.01, 0.1)],
                ["cusum"],
            )
        },
    }
    op.write_page(page, [report])
    text = page.read_text()
    assert text.startswith("# Title\n\ntext\n\n") and text.endswith(f"{op.END}\n\nafter\n")
    assert "old table" not in text and "commit abc1234" in text
    assert "| slow | 0 [0, 3.69] (0 in 1 h) |" in text
    (tmp_path / "bare.md").write_text("# no markers\n")
    with pytest.raises(SystemExit, match="needs the markers"):
        op.write_page(tmp_path / "bare.md", [report])


def test_the_page_names_the_kalman_intensity_the_runs_used(op) -> None:  # noqa: ANN001
    with_term = {"disturbance_intensity": 0.001, "input_noise": True}
    assert op._kalman_note(with_term) == (
        "; Kalman intensity 0.001 (N·m)²/s, with the torque noise as an input noise"
    )
    without = {"disturbance_intensity": [142.0, 3.5], "input_noise": False}
    assert op._kalman_note(without) == (
        "; Kalman intensity 142, 3.5 (N·m)²/s, without the torque noise as an input noise"
    )
    assert op._kalman_note(None) == ""  # a report without the Kalman settings


def test_the_operation_spec_sets_hours_quick_and_families(op) -> None:  # noqa: ANN001
    spec = op.operation_spec("arm2dof", 0.01, 3, True, ["slow", "payload"])
    assert list(spec.families) == ["slow", "payload"] and spec.seed == 3
    slow, payload = spec.families["slow"], spec.families["payload"]
    assert slow.nominal.runs == 4  # ceil(0.01 h / 10 s)
    assert payload.nominal.runs == 0 and payload.faults.repeats == op.QUICK_PAYLOAD_RUNS
    assert spec.faults.onsets == 1  # quick: one onset per size
    with pytest.raises(SystemExit, match="no family 'warm'"):
        op.operation_spec("arm2dof", 0.01, None, False, ["warm"])


def test_fault_free_only_drops_every_fault_and_the_payload_family(op) -> None:  # noqa: ANN001
    from fdi.campaign import make_plan

    spec = op.operation_spec("arm2dof", 0.01, None, False, None, None, True)
    assert "payload" not in spec.families and len(spec.families) == 7
    assert spec.faults is None and all(f.faults is None for f in spec.families.values())
    runs = list(make_plan(spec).runs)
    # 7 families x ceil(0.01 h / 10 s) = 7 x 4 fault-free runs, no faulty one
    assert len(runs) == 28 and all(r.facts["fault"] is None for r in runs)
    # the fault-free runs of the campaign with its faults, seed for seed
    with_faults = make_plan(op.operation_spec("arm2dof", 0.01, None, True, ["slow"])).runs
    seeds = [r.scenario.seed for r in with_faults if r.facts["fault"] is None]
    slow = [r.scenario.seed for r in runs if r.facts["family"] == "slow"]
    assert len(set(slow)) == 4 and slow == seeds


def _fault_free_report(op, families: dict[str, list[dict[str, Any]]], command: str):  # noqa: ANN001, ANN202
    rows = [r for fam in families.values() for r in fam]
    return {
        "robot": "arm2dof",
        "commit": "abc1234",
        "command": command,
        "fit": {"scenario": "arm2dof-nominal"},
        "primary": "cusum",
        "seed": 1800,
        "run_s": 10.0,
        "hours_per_family": 1.0,
        "quick": False,
        "fault_free_only": True,
        "diagnosis_overrides": {"rebase": {"enabled": True}},
        "detectors": ["cusum"],
        "wall_s": 60.0,
        "families": {n: op.family_report(f, ["cusum"]) for n, f in families.items()},
        "fault_free_pooled": op.false_alarm_table(rows, ["cusum"]),
    }


def test_fault_free_reports_split_by_family_join_into_one(op) -> None:  # noqa: ANN001
    from scipy import stats

    a = _fault_free_report(op, {"slow": [_free("a", 3600.0, 2, cusum=2)]}, "cmd --families slow")
    b = _fault_free_report(
        op, {"fast": [_free("b", 1800.0, 1, cusum=0), _free("c", 1800.0, 0, cusum=0)]}, "cmd fast"
    )
    b["hours_per_family"] = 0.5  # a report of the set run for fewer hours
    other = {**a, "fault_free_only": False}
    out = op.combined([a, other, b])
    assert len(out) == 2 and out[1] is other
    joined = out[0]
    assert list(joined["families"]) == ["slow", "fast"] and joined["wall_s"] == 120.0
    assert joined["command"] == "cmd --families slow; cmd fast"
    p = joined["fault_free_pooled"]["primary"]
    # 3 alarms in 3 runs, 2 h: [chi2_0.025(6) / 2, chi2_0.975(8) / 2] / 2 h
    assert (p["runs"], p["hours"], p["false_alarms"], p["per_hour"]) == (3, 2.0, 3, 1.5)
    lo, hi = stats.chi2.ppf(0.025, 6) / 4.0, stats.chi2.ppf(0.975, 8) / 4.0
    assert p["per_hour_95"] == [pytest.approx(lo, rel=1e-3), pytest.approx(hi, rel=1e-3)]
    assert joined["fault_free_pooled"]["cusum"]["false_alarms"] == 2
    text = op.markdown(out[:1])
    assert "### arm2dof: 2 h of fault-free operation (commit abc1234, cmd --families" in text
    pooled = "| **pooled** | 3 | 2 | 1.5 [0.309, 4.38] (3 in 2 h) | 1 [0.121, 3.61] (2 in 2 h) |"
    assert pooled in text
    assert "`[diagnosis.rebase]`" in text and joined["hours_per_family"] == [1.0, 0.5]
    keyed = {**a, "diagnosis_overrides": {"calibration_runs": 21, "rebase": {}}}
    assert "overrides: `calibration_runs = 21`, `[diagnosis.rebase]`;" in op.markdown([keyed])
    assert "; 1 or 0.5 h of fault-free 10 s runs per family, 2 families;" in text
    with pytest.raises(SystemExit, match="family 'slow' is in two reports"):
        op.combined([a, a])
    # another commit that git cannot show to hold the same fdi/ and datasets/: kept apart
    apart = op.combined([a, {**b, "commit": "0000000"}])
    assert [list(r["families"]) for r in apart] == [["slow"], ["fast"]]
    assert apart[1]["fault_free_pooled"]["primary"]["false_alarms"] == 1


def _alarmed(run: str, joints: list[str], times: list[float]) -> dict[str, Any]:
    row = _free(run, 10.0, len(times))
    row["alarms"] = {"joints": joints, "times": times}
    return row


def test_the_alarms_are_broken_down_by_joint_and_second(op) -> None:  # noqa: ANN001
    rows = [
        _alarmed("a", ["elbow", "elbow"], [1.2, 3.7]),
        _alarmed("b", ["shoulder"], [3.0]),
        _alarmed("c", [], []),
        {**_faulty("d", "actuator_bias", 0.01, 0.05), "alarms": {"joints": ["x"], "times": [5.0]}},
    ]
    b = op.alarm_breakdown(rows)
    # the faulty run is not fault-free operation: its alarm is left out
    assert b == {
        "runs": 3,
        "runs_with_alarms": 2,
        "most_in_one_run": 2,
        "by_joint": {"elbow": 2, "shoulder": 1},
        "by_second": [0, 1, 0, 2],
    }
    assert op.alarm_breakdown([_free("old", 10.0, 1)]) == {}  # a report without joints
    other = op.alarm_breakdown([_alarmed("e", ["shoulder", "shoulder"], [0.5, 0.6])])
    both = op.pooled_breakdown([b, {}, other])
    assert both["by_joint"] == {"shoulder": 3, "elbow": 2}  # most first
    assert both["by_second"] == [2, 1, 0, 2] and both["runs"] == 4
    assert (both["runs_with_alarms"], both["most_in_one_run"]) == (3, 2)
    rep = _fault_free_report(op, {"slow": rows[:3]}, "cmd")
    text = op.markdown(op.combined([rep]))
    assert "| elbow 2, shoulder 1; 2 of 3 runs, ≤ 2 in one |" in text
    # MDF columns: URDF names as they are, the 1-based indices of older reports as j1, j2
    assert (op._joint("elbow"), op._joint(2)) == ("elbow", "j2")


def test_the_training_seed_is_merged_after_the_diagnosis_files(op, tmp_path: Path) -> None:  # noqa: ANN001
    first = tmp_path / "a.toml"
    first.write_text(
        "[diagnosis]\ncalibration_runs = 21\n[diagnosis.training]\nseed = 5\nruns = 3\n"
    )
    got = op.diagnosis_overrides([first], 2)
    # the option wins over the file's seed; the file's other keys stay
    assert got == {"calibration_runs": 21, "training": {"seed": 2, "runs": 3}}
    assert op.diagnosis_overrides([first]) == {
        "calibration_runs": 21,
        "training": {"seed": 5, "runs": 3},
    }
    assert op.diagnosis_overrides([]) is None
    with pytest.raises(SystemExit, match="--training-seed must be >= 0, got -1"):
        op.diagnosis_overrides([], -1)


def test_a_training_seed_reaches_the_fit_and_keeps_its_other_settings(op) -> None:  # noqa: ANN001
    from fdi.campaign import make_plan

    base = make_plan(op.operation_spec("arm2dof", 0.01, None, False, ["slow"], None, True)).fit
    extra = op.diagnosis_overrides([], 3)
    plan = make_plan(op.operation_spec("arm2dof", 0.01, None, False, ["slow"], extra, True))
    assert plan.fit is not None and base is not None
    assert base.diagnosis.training.seed == 0 and plan.fit.diagnosis.training.seed == 3
    # arm2dof-nominal's 4 motions x 15 runs and its tail fit are kept
    assert plan.fit.diagnosis.training.runs == base.diagnosis.training.runs == 15
    assert plan.fit.diagnosis.tail == base.diagnosis.tail
    # the evaluation runs are those of the shipped fit, seed for seed
    runs = [
        r.scenario.seed
        for r in make_plan(
            op.operation_spec("arm2dof", 0.01, None, False, ["slow"], None, True)
        ).runs
    ]
    assert [r.scenario.seed for r in plan.runs] == runs


def test_each_false_alarm_gets_its_primary_channel(op) -> None:  # noqa: ANN001
    from fdi.records import Event

    facts = {"run_id": "r", "family": "slow", "fault": None}
    metrics = {
        "false_alarms": {
            "fault_free_s": 10.0,
            "count": 3,
            "times": [2.5, 7.125, 9.0],
            "joints": ["elbow", "shoulder", "elbow"],
        }
    }
    events = [
        Event(2.5, "detection", "elbow", detector="glr", channel="residual:elbow"),
        Event(2.5, "detection", "elbow", detector="cusum", channel="consistency:elbow"),
        Event(7.125, "detection", "shoulder", detector="cusum", channel="residual:shoulder"),
        Event(8.0, "detection", "elbow", detector="cusum", channel="residual:elbow"),
        Event(9.0, "validity", "elbow"),
    ]
    row = op.row_of(facts, "ok", metrics, events, "cusum")
    # the primary detector's event at each alarm's time; none at 9 s (not a cusum detection)
    assert row["alarms"]["channels"] == ["consistency:elbow", "residual:shoulder", ""]
    assert "channels" not in op.row_of(facts, "ok", metrics)["alarms"]
    other = op.row_of(
        facts,
        "ok",
        {
            **metrics,
            "false_alarms": {
                **metrics["false_alarms"],
                "count": 1,
                "times": [7.125],
                "joints": ["shoulder"],
            },
        },
        events,
        "cusum",
    )
    b = op.alarm_breakdown([row])
    assert b["by_channel"] == {"": 1, "consistency:elbow": 1, "residual:shoulder": 1}
    both = op.pooled_breakdown([b, op.alarm_breakdown([other])])
    assert both["by_channel"] == {"residual:shoulder": 2, "": 1, "consistency:elbow": 1}
    # a part without channels (an older report) leaves the pooled count out
    assert "by_channel" not in op.pooled_breakdown([b, op.alarm_breakdown([_alarmed("x", [], [])])])


def _wilson(k: int, n: int) -> list[float]:
    # centre (p + z²/2n) / (1 + z²/n), half z √(p(1 - p)/n + z²/4n²) / (1 + z²/n)
    z, p = 1.959963984540054, k / n
    denom = 1 + z * z / n
    half = z * math.sqrt(p * (1 - p) / n + z * z / (4 * n * n)) / denom
    centre = (p + z * z / (2 * n)) / denom
    return [pytest.approx(centre - half, rel=1e-3), pytest.approx(centre + half, rel=1e-3)]


def _grid(op, family: str = "f") -> list[dict[str, Any]]:  # noqa: ANN001
    """A made-up grid whose runs at twice the MDF are known by hand."""
    a = "actuator_bias"
    rows = [
        # actuator bias, joint 1: 1/2 within the deadline at 1 % (one late), 2/2 from 2 %:
        # s95 = 1 % · 2^((0.95 - 0.5) / 0.5) = 1.866 %; twice 3.73 %: 4 % and 8 % count
        _faulty("a1", a, 0.01, 0.1, isolated="external", joint_ok=True),
        _faulty("a2", a, 0.01, 0.5, isolated="external", joint_ok=True),  # late
        _faulty("a3", a, 0.02, 0.1, isolated="sensor", joint_ok=True),
        _faulty("a4", a, 0.02, 0.1, isolated="actuator", joint_ok=True),
        _faulty("a5", a, 0.04, 0.1, isolated="sensor", joint_ok=False, margin=0.6),
        _faulty("a6", a, 0.04, 0.1, isolated="actuator", joint_ok=True, low=True, margin=0.1),
        _faulty("a7", a, 0.08, 0.1, isolated="external", joint_ok=True),
        _faulty("a8", a, 0.08, 0.1, isolated="actuator", joint_ok=True),
        # sensor bias, joint 2: found at every size, s95 ≤ 0.1 mrad: 0.2 mrad (= 2 s95) counts
        _faulty("s1", "sensor_bias", 1e-4, 0.0, joint=2, fclass="sensor", isolated="actuator"),
        _faulty("s2", "sensor_bias", 2e-4, 0.0, joint=2, fclass="sensor", isolated="sensor",
                joint_ok=True),
        # external step: found at 1 %, not at 10 %: the curve never stays at 95 %, none count
        _faulty("e1", "external_step", 0.01, 0.1, fclass="external", isolated="actuator"),
        _faulty("e2", "external_step", 0.1, None, fclass="external"),
        # collision: s95 ≤ 1 N, 4 N counts (model change: one group with external)
        _faulty("c1", "collision", 1.0, 0.1, joint=2, fclass="external"),  # not isolated
        _faulty("c2", "collision", 4.0, 0.1, joint=2, fclass="external",
                isolated="model_change"),
        # the payload: no size grid, scored over every size only
        _faulty("p1", "payload", 0.5, 0.1, joint=2, fclass="model_change",
                isolated="model_change"),
    ]  # fmt: skip
    for r in rows:
        r["family"] = family
    return rows


def test_isolation_at_twice_the_mdf_counts_the_sizes_the_rule_names(op) -> None:  # noqa: ANN001
    faults = op.fault_frame(_grid(op))
    rule = sys.modules["operation_isolation"].twice_mdf_mask  # imported by operation.py
    kept = faults.loc[rule(faults), "run"]
    assert sorted(kept) == ["a5", "a6", "a7", "a8", "c2", "s2"]
    iso = op.isolation_table(faults)
    # every detected size: 8 bias (a3, a5 wrong), 2 sensor (s1 wrong), e1, c1 (not isolated),
    # c2, p1: 10 of 14
    every = iso["all_sizes"]
    assert (every["runs"], every["detected"], every["grouped"]["k"]) == (15, 14, 10)
    assert iso["class_accuracy"] == round(10 / 14, 4) and iso["n_detected"] == 14
    assert iso["class_accuracy_95"] == _wilson(10, 14)
    at = iso["at_twice_mdf_95"]
    # a5 (sensor) wrong; a6 right but low confidence; a7, a8, s2, c2 right
    assert (at["runs"], at["detected"], at["grouped"]["k"]) == (6, 6, 5)
    assert at["grouped"]["share_95"] == _wilson(5, 6)
    assert (at["low_confidence"], at["low_confidence_right"]) == (1, 1)
    assert every["isolated_as"]["external"] == {"actuator": 1, "model_change": 1, "none": 1}
    not_isolated = sys.modules["operation_isolation"].not_isolated
    assert (not_isolated(at), not_isolated(every)) == (0, 1)  # c1
    assert (at["confident_grouped"]["k"], at["confident_grouped"]["n"]) == (4, 5)
    # joint: the five one-joint faults (the collision has none), a5 named the wrong one
    assert (at["joint"]["k"], at["joint"]["n"]) == (4, 5)
    assert at["by_type"]["actuator_bias"]["grouped"]["k"] == 3
    # the first grid size of the rule per type and joint: 4 % (a5, a6), 0.2 mrad, 4 N
    first = iso["at_first_size"]
    assert (first["detected"], first["grouped"]["k"], first["low_confidence"]) == (4, 3, 1)
    assert first["by_type"]["actuator_bias"]["grouped"] == {
        "k": 1, "n": 2, "share": 0.5, "share_95": _wilson(1, 2),
    }  # fmt: skip
    assert set(at["by_type"]) == {"actuator_bias", "collision", "sensor_bias"}
    assert at["isolated_as"] == {
        "actuator": {"actuator": 2, "external": 1, "sensor": 1},
        "external": {"model_change": 1},
        "sensor": {"sensor": 1},
    }
    # the misses: detected outside the group or low confidence, with size / MDF
    miss = {m["run"]: m for m in iso["misses"]}
    assert sorted(miss) == ["a3", "a5", "a6", "c1", "s1"]
    assert miss["a5"]["x_mdf"] == 2.14  # 4 % / 1.866 %, to 3 digits
    assert miss["a6"]["low_confidence"] and miss["a6"]["class_ok"] and miss["a6"]["margin"] == 0.1
    assert miss["c1"]["isolated_class"] is None and miss["s1"]["x_mdf"] == 1.0


def test_the_isolation_pools_over_families_and_reaches_the_page(op) -> None:  # noqa: ANN001
    one = op.family_report(_grid(op, "f"), [])
    # a second family: one actuator bias found at each of 1 % and 2 %, s95 ≤ 1 %: 2 % counts
    two = op.family_report(
        [
            {**_faulty("b1", "actuator_bias", 0.01, 0.1, isolated="sensor"), "family": "g"},
            {
                **_faulty("b2", "actuator_bias", 0.02, 0.1, isolated="external", joint_ok=True),
                "family": "g",
            },
        ],  # fmt: skip
        [],
    )
    pool = op.pooled([one["isolation"], two["isolation"], {"n_detected": 3}])  # and an old one
    assert pool["families"] == 2
    at = pool["at_twice_mdf_95"]
    assert (at["detected"], at["grouped"]["k"], at["grouped"]["n"]) == (7, 6, 7)
    assert at["grouped"]["share_95"] == _wilson(6, 7)
    assert (at["confident_grouped"]["k"], at["confident_grouped"]["n"]) == (5, 6)
    assert at["by_type"]["actuator_bias"]["grouped"] == {
        "k": 4, "n": 5, "share": 0.8, "share_95": _wilson(4, 5),
    }  # fmt: skip
    assert pool["all_sizes"]["grouped"]["k"] == 11 and pool["all_sizes"]["detected"] == 16
    # first sizes: f's a5, a6, s2, c2 and g's b2
    assert pool["at_first_size"]["grouped"] == {
        "k": 4, "n": 5, "share": 0.8, "share_95": _wilson(4, 5),
    }  # fmt: skip
    assert pool["all_sizes"]["isolated_as"]["actuator"] == {
        "actuator": 3, "external": 4, "sensor": 3,
    }  # fmt: skip
    report = {
        "robot": "arm2dof",
        "commit": "abc1234",
        "command": "cmd",
        "fit": {"scenario": "arm2dof-nominal"},
        "primary": "cusum",
        "deadline_s": 0.2,
        "hours_per_family": 0.25,
        "quick": True,
        "detectors": [],
        "families": {"f": one, "g": two},
        "isolation_pooled": pool,
    }
    text = op.markdown([report])
    lo, hi = (float(x.expected) for x in _wilson(6, 7))
    assert "| **pooled** | 0.69 [" in text
    assert f"0.86 [{lo:.2f}, {hi:.2f}] (6 of 7; 1 low)" in text
    # over every size: f's 10 of 14 and g's b2, c1 detected but named no class
    assert "0.69 [0.44, 0.86] (11 of 16; 1 low; 1 not isolated)" in text
    assert "f actuator_bias 1 at 2.14× MDF → wrong: sensor (margin 0.60)" in text
    assert "f actuator_bias 1 at 2.14× MDF → low confidence, actuator (margin 0.10)" in text
    # an older report without the counts renders without the section
    old = dict(report)
    old["families"] = {"f": {**one, "isolation": {"n_detected": 14, "class_accuracy": 0.71}}}
    assert "every detected size" not in op.markdown([old])
