"""A campaign identifies its arm once, in the parent, and points every run at the model file."""

from __future__ import annotations

from pathlib import Path

from fdi.campaign.identify import identified
from fdi.campaign.plan import make_plan
from fdi.campaign.spec import load_campaign
from fdi.identify import IdentifiedModel
from fdi.sim import calibration

SPEC = """
name = "ident"
scenario = "arm2dof-nominal"
duration = 4.0

[nominal]
runs = 2

[faults]
types = ["actuator_bias"]
joints = [1]
sizes = [0.05]
onset = [1.0, 1.0]
onsets = 1

[diagnosis]
model = "{model}"
identification_runs = 1
"""


def _plan(tmp_path: Path, model: str):  # noqa: ANN202
    path = tmp_path / f"{model}.toml"
    path.write_text(SPEC.format(model=model))
    return make_plan(load_campaign(path))


def test_campaign_identifies_once_and_points_every_run_at_the_file(tmp_path: Path) -> None:
    root = tmp_path / "out"
    root.mkdir()
    plan = identified(_plan(tmp_path, "identified"), root)
    model = root / "model.toml"
    assert sorted(p.name for p in root.iterdir()) == ["model.toml"]
    assert {r.scenario.diagnosis.model for r in plan.runs} == {str(model.resolve())}
    assert plan.base.diagnosis.model == str(model.resolve())
    assert len(plan.runs) == 3 and IdentifiedModel.load(model).robot == "arm2dof"
    # the calibration then fits on that model: its fingerprint holds the file's content
    assert calibration.fingerprint(plan.base) != calibration.fingerprint(
        plan.base.replace(diagnosis=_plan(tmp_path, "nominal").base.diagnosis)
    )
    # a later invocation reuses the folder's file
    stamp = model.stat().st_mtime_ns
    again = identified(_plan(tmp_path, "identified"), root)
    assert model.stat().st_mtime_ns == stamp and again.runs == plan.runs


def test_a_nominal_campaign_is_left_as_it_is(tmp_path: Path) -> None:
    plan = _plan(tmp_path, "nominal")
    assert identified(plan, tmp_path) is plan
    assert not (tmp_path / "model.toml").exists()
