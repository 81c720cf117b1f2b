"""Campaigns fitted on one scenario and run on motion families (fdi.campaign.families)."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from fdi.campaign import load_campaign, make_plan
from fdi.campaign.fits import fit_campaign
from fdi.campaign.seeds import run_seed
from fdi.errors import ConfigError
from fdi.faults import format_fault
from fdi.scenario import Scenario

SPEC = """
name = "fam"
scenario = "arm2dof-nominal"
fit = "arm2dof-nominal"
duration = 2.0
seed = 5

[nominal]
runs = 2

[faults]
types = ["actuator_bias"]
joints = [1]
sizes = [0.05]
onset = [1.0, 1.0]
onsets = 1

[families.slow]
trajectory = {{ omega = 0.6283185307179586 }}

[families.light]
plant = {{ mismatch = {{ viscous = [15.485, 4.94] }} }}
nominal = {{ runs = 1 }}
faults = {{ types = ["payload"], unit = "natural", sizes = [0.5], onset = [0.5, 0.5] }}
{extra}
"""


def _spec(tmp_path: Path, extra: str = "", text: str | None = None) -> Path:
    path = tmp_path / "fam.toml"
    path.write_text(text if text is not None else SPEC.format(extra=extra))
    return path


def test_families_plan_their_runs_on_their_own_motion_and_seeds(tmp_path: Path) -> None:
    plan = make_plan(load_campaign(_spec(tmp_path)))
    base = Scenario.load("arm2dof-nominal")
    ids = [r.run_id for r in plan.runs]
    assert ids == [
        "00000-slow-nominal",
        "00001-slow-nominal",
        "00002-slow-actuator_bias-j1-5pct",
        "00003-light-nominal",
        "00004-light-payload-j1-0p5",
    ]
    slow = [r for r in plan.runs if r.facts["family"] == "slow"]
    assert {r.scenario.trajectory.omega for r in slow} == {0.6283185307179586}
    # the slow family keeps the base's friction; the light one has its own viscous, the
    # base's Coulomb (merged key by key)
    light = [r for r in plan.runs if r.facts["family"] == "light"]
    mm = [r.scenario.plant.mismatch for r in light]
    assert {m.viscous for m in mm} == {(15.485, 4.94)}
    assert {m.coulomb for m in mm} == {base.plant.mismatch.coulomb}
    assert {r.scenario.plant.mismatch.viscous for r in slow} == {base.plant.mismatch.viscous}
    # the actuator bias is 5 % of the shoulder's effort limit (286.2 N·m)
    assert slow[2].scenario.faults[0].size == pytest.approx(0.05 * 286.2)
    # seeds: each run's identity with its family's name in it (fdi.campaign.seeds)
    kind = slow[0].scenario.controller.kind.value
    fault = format_fault(slow[2].scenario.faults[0])
    want = [run_seed(5, f"slow/{kind}|nominal||{r}|0") for r in (0, 1)]
    want += [run_seed(5, f"slow/{kind}|fault|{fault}|0|0")]
    assert [r.scenario.seed for r in slow] == want
    assert light[0].scenario.seed == run_seed(5, f"light/{kind}|nominal||0|0")
    seeds = [r.scenario.seed for r in plan.runs]
    assert len(set(seeds)) == 5 and all(0 <= x < 2**63 for x in seeds)
    # the fitting scenario is the task motion and arm, with the campaign's tables
    assert plan.fit is not None
    assert plan.fit.trajectory == base.trajectory
    assert plan.fit.plant.mismatch == base.plant.mismatch
    assert plan.fit.duration == base.duration == 10.0  # its own length, not the runs' 2 s


@pytest.mark.parametrize(
    ("extra", "key", "words"),
    [
        ("[families.odd]\ntrajectroy = {}\n", "families.odd.trajectroy", "unknown key"),
        ("[families.far]\ntrajectory = { center = [1.5, 0.0, 0.0] }\n", None, "family far"),
        ("[families.short]\nduration = -1.0\n", "families.short.duration", "> 0 s"),
    ],
)
def test_a_bad_family_is_an_error_naming_it(
    tmp_path: Path, extra: str, key: str | None, words: str
) -> None:
    with pytest.raises(ConfigError, match=words) as info:
        make_plan(load_campaign(_spec(tmp_path, extra)))
    if key is not None:
        assert info.value.key == key


def test_a_fit_scenario_of_another_robot_is_refused(tmp_path: Path) -> None:
    text = SPEC.format(extra="").replace('fit = "arm2dof-nominal"', 'fit = "ur5-nominal"')
    with pytest.raises(ConfigError, match="has robot 'ur5'") as info:
        make_plan(load_campaign(_spec(tmp_path, text=text)))
    assert info.value.key == "fit"


def test_a_campaign_of_families_without_runs_is_an_error(tmp_path: Path) -> None:
    text = (
        'name = "empty"\nscenario = "arm2dof-nominal"\n[families.a]\ntrajectory = { omega = 0.5 }\n'
    )
    with pytest.raises(ConfigError, match="no family") as info:
        load_campaign(_spec(tmp_path, text=text))
    assert info.value.key == "families"


@pytest.mark.parametrize("name", ["arm2dof-operation", "ur5-operation"])
def test_the_operation_campaigns_plan(name: str) -> None:
    spec = load_campaign(name)
    plan = make_plan(spec)
    base = Scenario.load(spec.scenario)
    assert plan.fit is not None and plan.fit.trajectory == base.trajectory
    families = {r.facts["family"] for r in plan.runs}
    assert families == set(spec.families or {}) and len(families) == 8
    # no run of a family that moves otherwise rides the fitted motion
    for r in plan.runs:
        fam = r.facts["family"]
        if fam in ("region", "slow", "fast", "line", "lap"):
            assert r.scenario.trajectory != plan.fit.trajectory, r.run_id
        else:
            assert r.scenario.trajectory == plan.fit.trajectory, r.run_id
    # friction 5 % below and above the fitted arm's, on every joint
    nominal = base.plant.mismatch
    for fam, k in (("friction-low", 0.95), ("friction-high", 1.05)):
        (m,) = {r.scenario.plant.mismatch for r in plan.runs if r.facts["family"] == fam}
        np.testing.assert_allclose(m.viscous, k * np.asarray(nominal.viscous), rtol=1e-12)
        np.testing.assert_allclose(m.coulomb, k * np.asarray(nominal.coulomb), rtol=1e-12)
    payload = [r for r in plan.runs if r.facts["family"] == "payload"]
    assert len(payload) == 20
    kept = {(f.type, f.size, f.t, f.duration) for r in payload for f in r.scenario.faults}
    assert kept == {("payload", 0.5, 3.0, 4.0)}
    # every run, fault-free or faulty, has its own noise seed
    seeds = [r.scenario.seed for r in plan.runs]
    assert len(set(seeds)) == len(seeds)


@pytest.mark.slow
def test_the_fit_is_made_once_on_the_fit_scenario_and_handed_to_every_run(
    tmp_path: Path,
) -> None:
    from fdi._toml import dumps
    from fdi.sim.fitted import fit_fingerprint, fit_record

    # a fit scenario of its own: the task ellipse started 45 deg later, 2 s long
    data = Scenario.load("arm2dof-nominal").to_dict()
    data |= {"duration": 2.0, "name": "fit"}
    data["trajectory"]["phase_deg"] = 45.0
    fit = tmp_path / "fit.toml"
    fit.write_text(dumps(data, skip_none=True))
    text = SPEC.format(extra="").replace('fit = "arm2dof-nominal"', f'fit = "{fit}"')
    text += "\n[diagnosis]\nidentification_runs = 1\ncalibration_runs = 2\n"
    root = tmp_path / "out"
    root.mkdir()
    plan = make_plan(load_campaign(_spec(tmp_path, text=text)))
    fits = fit_campaign(plan, root, cache=False)
    # one fit (one controller), on the fit scenario, written into the folder
    assert [p.name for p in (root / "fits").iterdir()] == [f"{fits.files[0].stem}.json"]
    assert (fits.made, fits.cached) == (1, 0)
    (fitted,) = {id(f): f for f in fits.fitted.values()}.values()
    assert fitted.model is not None and fitted.calibration is not None
    assert plan.fit is not None and fitted.fingerprint == fit_fingerprint(fit_record(plan.fit))
    # fitted on the fit scenario's copies, not on those of a run's motion
    assert fitted.provenance["scenario"] == plan.fit.name == "fam-fit"
    assert fitted.provenance["seed"] == plan.fit.seed
    assert fitted.fingerprint != fit_fingerprint(fit_record(plan.runs[0].scenario))
    # every run's motion or arm differs from the fit's: each takes the fit on purpose
    assert {r.scenario.diagnosis.calibration_check for r in fits.plan.runs} == {False}
    for r in fits.plan.runs:
        fitted.check(r.scenario)  # accepted: same robot, period and detectors
    # ... and a run the fit cannot serve (another period) is still refused
    other = fits.plan.runs[0].scenario.replace(dt=0.002)
    with pytest.raises(ConfigError, match=r"dt is 0\.002 in the scenario, 0\.001 in the fit"):
        fitted.check(other)
