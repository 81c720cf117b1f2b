"""`fdi campaign plan` on every shipped campaign: the runs and fitting copies the spec
implies (counted by hand), and a time estimate from a cost model (nothing runs)."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from fdi.campaign import available_campaigns
from fdi.campaign.estimate import (
    UNCERTAINTY,
    StepCost,
    estimate,
    fit_cost,
    fitting_copies,
    fitting_steps,
    record_cost,
    step_cost,
)
from fdi.campaign.plan import make_plan
from fdi.campaign.spec import load_campaign
from fdi.cli import main

# Fault types of ``types = ["all"]`` by how a grid expands them: on a joint with a size,
# on a joint without one, on the tool link with a size, and sensor faults sized in σ of
# the measurement noise (5 levels by default: 1 to 100 σ).
JOINT_SIZED = (
    "actuator_bias",
    "actuator_saturation",
    "external_impulse",
    "external_sine",
    "external_step",
    "friction",
    "loss_of_effectiveness",
    "sensor_gain",
)
JOINT_UNSIZED = ("actuator_stuck", "sensor_dropout", "sensor_freeze")
LINK_SIZED = ("collision", "payload")
NOISE_SIZED = ("sensor_bias", "sensor_drift", "sensor_noise")


def _all_types(joints: int, sizes: int, onsets: int, noise_sizes: int, repeats: int = 1) -> dict:
    per = {t: joints * sizes * onsets * repeats for t in JOINT_SIZED}
    per |= {t: joints * onsets * repeats for t in JOINT_UNSIZED}
    per |= {t: sizes * onsets * repeats for t in LINK_SIZED}
    per |= {t: joints * noise_sizes * onsets * repeats for t in NOISE_SIZED}
    return per


def _operation(joints: int) -> dict:
    # 7 motion families of 360 fault-free runs and 4 joint faults (6 sizes x 3 onsets on
    # every joint) and collisions (6 x 3), plus a payload family of 20 repeats
    per = {t: 7 * joints * 6 * 3 for t in ("actuator_bias", "external_step", "sensor_bias")}
    per["loss_of_effectiveness"] = 7 * joints * 6 * 3
    per["collision"] = 7 * 6 * 3
    per["payload"] = 20
    per["healthy"] = 7 * 360
    return per


# campaign: (runs per label, fitting copies as (what, copies, steps, fits))
EXPECTED = {
    # 2 joints, 3 sizes, 2 onsets; 20 fault-free runs of 10 s
    "arm2dof-faults": (
        {**_all_types(2, 3, 2, 5), "healthy": 20},
        # identified: 2 excitation + 2 held-out runs of 5 s x 2 periods; thresholds on
        # 4 training motions x 15 fault-free runs of 10 s
        [("identification", 4, 10_000, 1), ("training motions", 60, 10_000, 1)],
    ),
    # 10 sizes, 5 onsets, 2 repeats, no fault-free run; σ-sized sensor faults take the
    # 10 sizes of the grid
    "arm2dof-mdf": (
        _all_types(2, 10, 5, 10, repeats=2),
        [("identification", 4, 10_000, 1), ("training motions", 60, 10_000, 1)],
    ),
    "arm2dof-operation": (
        _operation(2),
        [("identification", 4, 10_000, 1), ("training motions", 60, 10_000, 1)],
    ),
    # joints 2 and 4, 2 sizes, one onset; the nominal model: nothing identified
    "panda-faults": (
        {"actuator_bias": 4, "loss_of_effectiveness": 4, "external_step": 4, "collision": 2}
        | {"healthy": 6},
        [("calibration", 4, 6_000, 1)],
    ),
    # 2 controllers x 8 fault-free runs of 8 s; one fit per controller (fdi.fit: the
    # model identified under it, then the Kalman intensity and the thresholds)
    "paper": (
        {"healthy": 16},
        [
            ("identification", 4, 10_000, 2),
            ("kalman intensity", 4, 8_000, 2),
            ("calibration", 4, 8_000, 2),
        ],
    ),
    # every type once on joint 2 (sensor faults at 10 σ), 4 fault-free runs of 4 s;
    # thresholds on 4 training motions x 15 runs of the runs' 4 s
    "small": (
        {**_all_types(1, 1, 1, 1), "healthy": 4},
        [("identification", 4, 10_000, 1), ("training motions", 60, 4_000, 1)],
    ),
    # the UR5 base calibrates on 3 task-derived motions x 7 runs of 10 s
    "ur5-faults": (
        {**_all_types(6, 3, 2, 5), "healthy": 20},
        [("identification", 4, 10_000, 1), ("training motions", 21, 10_000, 1)],
    ),
    "ur5-operation": (
        _operation(6),
        [("identification", 4, 10_000, 1), ("training motions", 21, 10_000, 1)],
    ),
}
# planning these solves a UR5 or Panda reference by numeric IK, or calibrates on
# full-length copies for σ sizes, in the tests' empty cache: tens of seconds each
SLOW = {"arm2dof-mdf", "arm2dof-operation", "panda-faults", "ur5-faults", "ur5-operation"}


def test_every_shipped_campaign_is_counted_here() -> None:
    assert set(available_campaigns()) == set(EXPECTED)


@pytest.mark.parametrize(
    "name",
    [pytest.param(n, marks=pytest.mark.slow) if n in SLOW else n for n in sorted(EXPECTED)],
)
def test_a_shipped_campaign_plans_the_runs_and_fits_its_spec_implies(name: str) -> None:
    labels, fits = EXPECTED[name]
    plan = make_plan(load_campaign(name))
    assert plan.counts() == labels
    assert len(plan) == sum(labels.values())
    assert plan.run_steps == sum(r.scenario.n_steps for r in plan.runs)
    assert [(f.what, f.copies, f.steps, f.fits) for f in fitting_copies(plan)] == fits
    assert fitting_steps(plan) == sum(c * s * k for _, c, s, k in fits)
    # and the time estimate `fdi campaign plan` prints, from the cost model alone
    est = estimate(plan, 2)
    assert 0 < est.low_s < est.seconds < est.high_s
    assert est.fitting_steps == fitting_steps(plan) and est.workers == 2


def _cost(monkeypatch, tmp_path: Path, robot: str, figures: tuple[float, float, float]) -> None:
    monkeypatch.setenv("FDI_CACHE_DIR", str(tmp_path / "cache"))
    record_cost(robot, figures, "campaign", "a test")


def test_the_estimate_deals_the_runners_batches_to_the_workers(monkeypatch, tmp_path) -> None:
    # c0 = 400 us, c1 = 10 us, c2 = 20 ms. small: 20 runs of 4,000 steps on 2 workers are
    # 2 batches of 10: 4000 (400 + 10 x 10) us + 10 x 20 ms = 2.2 s each, one per worker.
    # Fits: 4 identification copies of 10,000 steps, 10000 x 440 us + 80 ms = 4.48 s;
    # 60 training-motion copies of 4,000 (the thresholds): 4000 x 1000 us + 1.2 s = 5.2 s.
    _cost(monkeypatch, tmp_path, "arm2dof", (400e-6, 10e-6, 0.02))
    plan = make_plan(load_campaign("small"))
    est = estimate(plan, 2)
    assert (est.batches, est.workers, est.runs) == (2, 2, 20)
    assert est.fitting_s == pytest.approx(4.48 + 5.2)
    assert est.seconds == pytest.approx(2.2 + 9.68)
    assert est.cost.source == "campaign" and est.cost.uncertainty == UNCERTAINTY["campaign"]
    assert (est.low_s, est.high_s) == pytest.approx((11.88 / 1.3, 11.88 * 1.3))
    # one worker: one batch of 20, 4000 (400 + 20 x 10) us + 20 x 20 ms = 2.8 s;
    # batch_size 3: 7 batches (6 of 3 and 1 of 2)
    assert estimate(plan, 1).seconds == pytest.approx(2.8 + 9.68)
    seven = estimate(plan, 2, batch_size=3)
    assert seven.batches == 7
    b3, b2 = 4000 * (400e-6 + 3 * 10e-6) + 3 * 0.02, 4000 * (400e-6 + 2 * 10e-6) + 2 * 0.02
    # longest first: 3 batches of 3 on each worker, then the batch of 2 on one of them
    assert seven.seconds == pytest.approx(3 * b3 + b2 + 9.68)


def test_without_figures_of_this_machine_the_shipped_ones_say_so(monkeypatch, tmp_path) -> None:
    monkeypatch.setenv("FDI_CACHE_DIR", str(tmp_path / "cache"))
    cost = step_cost("ur5", 6)
    assert cost.source == "shipped" and cost.uncertainty == 1.0
    assert cost.detail.startswith("shipped figures for 6 joint(s)")
    # between two joint counts: linear in the joint count
    lo, hi, mid = step_cost("x", 2), step_cost("x", 6), step_cost("x", 4)
    assert mid.c1 == pytest.approx((lo.c1 + hi.c1) / 2) and mid.c0 > lo.c0
    # an unreadable cache entry falls back to them
    (tmp_path / "cache").mkdir()
    (tmp_path / "cache" / "step_costs.json").write_text('{"ur5": {"c0": "x"}}')
    assert step_cost("ur5", 6).source == "shipped"


def test_fit_cost_recovers_the_figures_or_scales_the_prior() -> None:
    c = StepCost(300e-6, 8e-6, 0.03, "campaign", "", 0.3)
    shapes = [(1, 200), (12, 200), (12, 600), (40, 1000)]
    samples = [(r, n, c.batch_s(r, n)) for r, n in shapes]
    assert fit_cost(samples, StepCost(1, 1, 1, "shipped", "", 1.0)) == pytest.approx(
        (c.c0, c.c1, c.c2), rel=1e-9
    )
    # one shape cannot separate them: the prior's figures times 2, the measured ratio
    prior = StepCost(100e-6, 4e-6, 0.01, "shipped", "", 1.0)
    one = [(30, 10_000, 2 * prior.batch_s(30, 10_000))]
    assert fit_cost(one, prior) == pytest.approx((200e-6, 8e-6, 0.02))


def test_plan_cli_prints_an_estimate_and_fits_nothing(capsys, tmp_path, monkeypatch) -> None:
    monkeypatch.setenv("FDI_CACHE_DIR", str(tmp_path / "cache"))
    assert main(["campaign", "plan", "small", "--json", "--workers", "1"]) == 0
    out = json.loads(capsys.readouterr().out)
    assert out["runs"] == 20 and out["estimate"]["seconds"] > 0
    e = out["estimate"]
    assert e["source"] == "shipped" and e["low_s"] < e["seconds"] < e["high_s"]
    assert (e["workers"], e["batches"]) == (1, 1)
    # 4 identification copies of 10 s and 60 training-motion copies of 4 s
    assert e["fitting_steps"] == 4 * 10_000 + 60 * 4_000
    # 4 healthy runs of 4 s cannot show 1 false alarm/h
    assert out["warning"].startswith("campaign small: its healthy runs (4 x 4 s = 16 s")
    cache = tmp_path / "cache"
    assert not any(cache.rglob("*.toml")), "no model, intensity or calibration fitted"
    assert main(["campaign", "plan", "small"]) == 0
    text = capsys.readouterr().out
    assert "from the shipped figures for 2 joint(s)" in text and "within a factor 2" in text


@pytest.mark.slow
def test_plan_measure_keeps_this_machines_figures(capsys, tmp_path, monkeypatch) -> None:
    monkeypatch.setenv("FDI_CACHE_DIR", str(tmp_path / "cache"))
    assert main(["campaign", "plan", "small", "--json", "--measure"]) == 0
    e = json.loads(capsys.readouterr().out)["estimate"]
    assert e["source"] == "probe" and e["uncertainty"] == 0.5
    assert e["figures"].startswith("measured on this machine by a probe (1 x 200 steps, 12 x 200")
    stored = json.loads((tmp_path / "cache" / "step_costs.json").read_text())
    assert stored["arm2dof"]["source"] == "probe" and stored["arm2dof"]["c1"] > 0
    assert not any((tmp_path / "cache").rglob("*.toml")), "the probe fitted nothing"
