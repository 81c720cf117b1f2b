"""No false alarms after a transient fault, a collision told from a payload: closed loop.

The small campaign (``datasets/campaigns/small.toml``: arm2dof's shipped robust
diagnosis, adaptation and re-basing on, faults on the elbow at 5 % from 1.5 s): a
15.1 N tip collision pushing down for 0.1 s, a 1.82 kg payload held 1.5 s, a sensor
dropout and a frozen sensor for 1.5 s.
"""

from __future__ import annotations

from collections.abc import Iterator

import pytest

import fdi
from fdi.campaign import load_campaign, make_plan
from fdi.campaign.fits import fit_campaign

pytestmark = pytest.mark.slow


@pytest.fixture(scope="module")
def runs() -> Iterator[dict[str, fdi.Run]]:
    fits = fit_campaign(make_plan(load_campaign("small")))
    names = ("collision", "payload", "sensor_dropout", "sensor_freeze")
    chosen = [r for r in fits.plan.runs if r.facts.get("label") in names]
    got = fdi.simulate([r.scenario for r in chosen], fitted=[fits.fitted[r.run_id] for r in chosen])
    yield {r.facts["label"]: run for r, run in zip(chosen, got, strict=True)}


def test_a_collision_that_ends_is_a_collision_not_re_based_on(runs) -> None:
    run = runs["collision"]
    (score,) = run.metrics["diagnosis"]
    # the force pushes down like a 1.5 kg payload, and ends 0.1 s after its onset
    assert (score["isolated_class"], score["isolated_joint"]) == ("external", "elbow")
    assert score["class_correct"] and score["joint_correct"]
    assert run.metrics.get("rebases", []) == []
    # the adaptation, rolled back to before the onset, leaves no correction of it: 0
    # false alarms (10 without the roll-back, its offset 0.3-1.4 N·m for a second)
    assert run.metrics["false_alarms"]["count"] == 0


def test_a_payload_that_stays_is_re_based_on_its_mass(runs) -> None:
    run = runs["payload"]
    first = run.metrics["rebases"][0]
    assert (first["class"], first["joint"], first["unit"]) == ("model_change", "none", "kg")
    # 1.8234 kg (5 % of the shoulder's effort at the tool), estimated within 3 %
    assert first["estimate"] == pytest.approx(1.8234, rel=0.03)
    assert run.metrics["diagnosis"][0]["isolated_class"] == "model_change"


@pytest.mark.parametrize("fault", ["sensor_dropout", "sensor_freeze"])
def test_a_sensor_fault_that_ends_leaves_no_false_alarm(runs, fault: str) -> None:
    # 3 each without the roll-back: the adaptation learnt the faulty readings
    assert runs[fault].metrics["false_alarms"]["count"] == 0
