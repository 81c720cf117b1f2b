"""The per-robot benchmark's scores on hand-made rows and reports (benchmarks/robots.py)."""

from __future__ import annotations

import importlib.util
import sys
from pathlib import Path
from typing import Any

import pytest

_PATH = Path(__file__).resolve().parents[2] / "benchmarks" / "robots.py"


@pytest.fixture(scope="module")
def rb():  # noqa: ANN201
    spec = importlib.util.spec_from_file_location("robots_benchmark", _PATH)
    assert spec is not None and spec.loader is not None
    module = importlib.util.module_from_spec(spec)
    sys.modules[spec.name] = module
    spec.loader.exec_module(module)
    return module


def _row(run: str, primary: int, fault: Any = None, **others: int) -> dict[str, Any]:
    joints = ["j1"] * primary
    return {
        "run": run,
        "fault": fault,
        "false_alarms": {"primary": primary, **others},
        "alarms": {"joints": joints, "times": [1.5] * primary},
    }


def _arm(name: str, per_hour_95: tuple[float, float], mdf: float | None) -> dict[str, Any]:
    entry = None if mdf is None else {"mdf_95": mdf, "mdf_95_where": "interpolated"}
    return {
        "robot": name,
        "fault_free": {"saturation_share_max": [0.0], "chatter_hz_max": [0.0]},
        "identification": {"condition_number": 10.0, "better_than_urdf": [True]},
        "false_alarms": {
            "primary": {"per_hour_95": list(per_hour_95), "false_alarms": 5, "hours": 0.5}
            | {"per_hour": 10.0}
        },
        "mdf_actuator_bias": [entry],
        "mdf_sensor_bias": [entry],
        "warnings": [],
    }


def test_alarm_runs_lists_fault_free_runs_with_any_detector_alarm(rb) -> None:  # noqa: ANN001
    rows = [
        _row("a", 1, cusum=1),
        _row("b", 0, threshold=1),  # a detector's alarm the decision did not raise
        _row("c", 0, cusum=0),
        _row("d", 2, fault={"type": "actuator_bias"}, cusum=2),  # a faulty run: not counted
    ]
    out = rb.alarm_runs(rows)
    assert [r["run"] for r in out] == ["a", "b"]
    assert out[0] == {"run": "a", "detectors": {"cusum": 1}, "joints": ["j1"], "times": [1.5]}
    assert out[1]["detectors"] == {"threshold": 1} and out[1]["joints"] == []


def test_the_false_alarm_target_is_met_missed_or_not_shown_by_the_interval(rb) -> None:  # noqa: ANN001
    # 0 alarms in 3.69 h bounds the rate at 0.81/h; 5 in 0.5 h is [3.25, 23.3]/h
    assert rb.targets(_arm("a", (0.0, 0.812), 1.0))["false_alarms_ok"] is True
    assert rb.targets(_arm("a", (3.25, 23.3), 1.0))["false_alarms_ok"] is False
    assert rb.targets(_arm("a", (0.0506, 11.1), 1.0))["false_alarms_ok"] is None
    report = {
        "commit": "abc",
        "command": "python benchmarks/robots.py",
        "quick": False,
        "deadline_s": 0.2,
        "settings": {"nominal_runs": 1, "run_s": 10.0, "calibration_runs": 1, "faults": False},
        "robots": [
            {**_arm("a", (3.25, 23.3), 1.0), "fault_free": _ff(), "identification": _ident()}
        ],
    }
    page = rb.markdown(report)
    assert "false alarms > 1/h" in page and "primary alarms" not in page
    assert "neither shown nor refuted" not in page
    arm = report["robots"][0]
    arm["false_alarms"]["cusum"] = arm["false_alarms"]["primary"]
    arm["false_alarm_runs"] = [{"run": "r", "detectors": {"cusum": 5}, "joints": ["j1", "j2"]}]
    arm["false_alarm_runs"][0]["times"] = [1.5, 6.25]
    assert "| a | 10 [3.25, 23.3] (5 in 0.5 h) | j1 @ 1.5, j2 @ 6.25 |" in rb.markdown(report)
    arm["false_alarms"]["primary"] = {**arm["false_alarms"]["primary"], "per_hour_95": [0.05, 11]}
    page = rb.markdown(report)
    assert "false alarms > 1/h" not in page and "neither shown nor refuted" in page


def _ff() -> dict[str, Any]:
    return {
        "statuses": {"ok": 1},
        "rmse_mm_mean": 1.0,
        "saturation_share_max": [0.0],
        "chatter_hz_max": [0.0],
    }


def _ident() -> dict[str, Any]:
    return {
        "condition_number": 10.0,
        "holdout_rms_urdf": [1.0],
        "holdout_rms_identified": [0.5],
        "better_than_urdf": [True],
    }


def test_with_faults_fills_only_the_arms_without_a_fault_grid(rb) -> None:  # noqa: ANN001
    settings = {"repeats": 1, "onset_s": 1.5, "fault_s": 1.0}
    quick = {
        "commit": "q1",
        "quick": True,
        "settings": settings,
        "robots": [_arm("a", (0, 1), 0.3), _arm("b", (0, 1), 0.9)],
    }
    report = {"robots": [_arm("a", (0, 1), None), _arm("b", (0, 1), 2.0), _arm("c", (0, 1), None)]}
    out = rb.with_faults(report, quick)
    a, b, c = out["robots"]
    assert a["mdf_actuator_bias"][0]["mdf_95"] == 0.3 and a["faults_from"]["commit"] == "q1"
    assert a["faults_from"]["quick"] is True
    # an arm with its own fault grid keeps it; one the other report lacks stays unmeasured
    assert b["mdf_actuator_bias"][0]["mdf_95"] == 2.0 and "faults_from" not in b
    assert c["mdf_actuator_bias"] == [None] and "faults_from" not in c
    assert report["robots"][0]["mdf_actuator_bias"] == [None]  # the input is left as it is


def test_merge_takes_reports_of_other_fault_free_hours_and_no_other_difference(rb) -> None:  # noqa: ANN001
    def report(name: str, runs: int, commit: str) -> dict[str, Any]:
        settings = {"nominal_runs": runs, "run_s": 10.0, "calibration_runs": 20, "faults": False}
        arm = {**_arm(name, (0.0, 1.0), None), "fault_free": _ff(), "identification": _ident()}
        arm["fault_free"]["statuses"] = {"ok": runs}
        return {
            "commit": commit,
            "command": f"python benchmarks/robots.py --robot {name}",
            "quick": False,
            "deadline_s": 0.2,
            "settings": settings,
            "robots": [arm],
            "wall_s": 1.0,
        }

    merged = rb.merge([report("a", 360, "c1"), report("b", 1332, "c2")])
    assert merged["settings"]["nominal_runs"] == [360, 1332]
    assert [(a["robot"], a["nominal_runs"], a["commit"]) for a in merged["robots"]] == [
        ("a", 360, "c1"),
        ("b", 1332, "c2"),
    ]
    page = rb.markdown(merged)
    assert "per arm 360 or 1,332 fault-free runs of 10 s (1 or 3.7 h; the status column" in page
    assert "| b | c2 | ok 1332 |" in page
    assert rb.merge([report("a", 360, "c1")])["settings"]["nominal_runs"] == 360
    other = report("b", 360, "c2")
    other["settings"]["calibration_runs"] = 4
    with pytest.raises(SystemExit, match="different settings"):
        rb.merge([report("a", 360, "c1"), other])


def test_each_arm_has_its_own_campaign_seed(rb) -> None:  # noqa: ANN001
    from fdi._robot_names import available_robots
    from fdi.campaign.seeds import run_seed, run_seeds

    names = list(available_robots())
    seeds = {name: rb.arm_seed(1, name) for name in names}
    assert len(set(seeds.values())) == len(names) >= 9
    assert seeds["xarm7"] == run_seed(1, "robots/xarm7") != rb.arm_seed(2, "xarm7")
    assert rb.campaign_spec("panda", rb.QUICK, 1).seed == seeds["panda"]
    # run n of one arm and run n of another: 400 fault-free identities, no seed in common
    ids = [f"fuzzy|nominal||{n}|0" for n in range(400)]
    assert not set(run_seeds(seeds["xarm7"], ids)) & set(run_seeds(seeds["panda"], ids))


@pytest.mark.slow
def test_two_arms_plans_draw_different_noise_for_run_n(rb) -> None:  # noqa: ANN001
    plans = [rb.make_plan(rb.campaign_spec(arm, rb.QUICK, 1)) for arm in ("arm2dof", "so101")]
    nominal = [[r for r in p.runs if r.facts["fault"] is None] for p in plans]
    assert len(nominal[0]) == len(nominal[1]) == rb.QUICK.nominal_runs
    for a, b in zip(*nominal, strict=True):
        assert a.run_id == b.run_id and a.scenario.seed != b.scenario.seed
    assert plans[0].spec.seed == rb.arm_seed(1, "arm2dof")
