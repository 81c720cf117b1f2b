"""The held-out check: a fit worse than the URDF on motions it never saw is refused."""

from __future__ import annotations

import dataclasses
import json
import re

import numpy as np
import pytest

import fdi
from fdi.errors import ConfigError, IdentificationError
from fdi.identify import IdentifiedModel, format_report, identify, report_dict
from fdi.identify.holdout import holdout_errors
from fdi.monitor.identification_spec import IdentificationSpec
from fdi.monitor.spec import DiagnosisSpec
from fdi.records import Run
from fdi.sim.identification import (
    excitation_plan,
    fault_free_runs,
    fingerprint,
    identify_scenario,
)
from fdi.sim.prepare import RobotCache
from fdi.trajectory.excitation import ExcitationSpec, design_excitation

OFF = DiagnosisSpec(enabled=False)


@pytest.fixture(scope="module")
def ideal_runs() -> tuple[fdi.Robot, list[Run], list[Run]]:
    """arm2dof's ideal arm (the plant is the URDF): a 0.5 s task run and a Fourier run."""
    robots = RobotCache()
    s = fdi.Scenario.load("arm2dof-nominal").ideal()
    nominal = robots("arm2dof")
    motion = design_excitation(nominal, ExcitationSpec(period=3.5, seed=1, evaluations=1))
    plan = excitation_plan(motion, nominal, s.dt, 7.0)
    held = fault_free_runs(s, OFF, [5], robots, "held", duration=7.0, plan=plan)
    short = fault_free_runs(s, OFF, [3], robots, "short", duration=0.5)
    assert len(held) == len(short) == 1
    return nominal, short, held


def test_a_fit_on_too_little_data_is_refused_on_held_out_data(ideal_runs) -> None:
    nominal, short, held = ideal_runs
    # 0.5 s of one slow arc: 300 usable samples for 24 parameters (condition number 8e4);
    # on the ideal arm the URDF is the truth, and the fit only adds error elsewhere
    model = identify(short, nominal, v_s=None)
    assert model.report.condition_number > 1e4
    errors = holdout_errors(model, held, nominal)
    # measured: URDF 0.0235 / 0.00237 N·m (filtered noise), fit 0.69 / 0.0040 N·m
    assert errors.worse() == (0, 1)
    assert errors.identified[0] > 10 * errors.nominal[0]
    with pytest.raises(IdentificationError) as info:
        identify(short, nominal, v_s=None, holdout=held)
    text = str(info.value)
    assert "worse than the URDF on 2 joint(s)" in text
    shoulder = f"shoulder {errors.identified[0]:.4g} N·m against the URDF's {errors.nominal[0]:.4g}"
    assert shoulder in text
    assert re.search(r"elbow [0-9.e-]+ N·m against the URDF's", text)
    assert held[0].name in text


def test_scenario_identification_on_the_ideal_arm_is_refused() -> None:
    # nothing to identify: any fit is worse than the URDF on held-out motions
    s = fdi.Scenario.load("arm2dof-nominal").ideal().replace(duration=0.2)
    ident = IdentificationSpec(period=2.0, periods=1)
    s = s.replace(diagnosis=dataclasses.replace(s.diagnosis, identification=ident))
    with pytest.raises(ConfigError, match="worse than the URDF") as info:
        identify_scenario(s)
    assert info.value.key == "diagnosis.model"


@pytest.fixture(scope="module")
def true_arm_model() -> IdentifiedModel:
    """The model ``identified`` gives a 0.2 s copy of arm2dof-nominal's true arm, within the
    identified family (:meth:`fdi.Scenario.within_model_family`: its drawn inertias, viscous
    and Coulomb friction, the observers reading the command), so that the friction
    recovered is checked against the drawn numbers."""
    short = fdi.Scenario.load("arm2dof-nominal").within_model_family().replace(duration=0.2)
    return identify_scenario(short)


@pytest.mark.slow
def test_true_arm_model_beats_the_urdf_on_held_out_motions(true_arm_model) -> None:
    rep = true_arm_model.report
    assert rep.trajectory.startswith("excitation: Fourier series of 5 harmonics of 1/5 s")
    assert len(rep.holdout_runs) == 2
    assert rep.holdout_runs[0].endswith("holdout-task-0")
    nominal, fitted = np.asarray(rep.holdout_rms_nominal), np.asarray(rep.holdout_rms_identified)
    # measured: URDF 10.64 / 3.826 N·m, identified 0.0392 / 0.0163 N·m
    assert np.all(nominal > [5.0, 1.5]), nominal
    assert np.all(fitted < nominal / 50), (fitted, nominal)
    assert rep.condition_number < 1000
    # the true arm's friction (plant.mismatch of arm2dof-nominal): viscous 16.3 / 5.2, Coulomb
    # 11.4 / 3.6, tanh width 0.2 rad/s
    np.testing.assert_allclose(true_arm_model.viscous, [16.3, 5.2], rtol=0.02)
    np.testing.assert_allclose(true_arm_model.coulomb, [11.4, 3.6], rtol=0.02)
    text = format_report(true_arm_model)
    assert "held-out torque-prediction RMS on 2 run(s)" in text
    assert report_dict(true_arm_model)["holdout"]["rms_identified"] == list(fitted)


def test_the_fit_does_not_depend_on_the_runs_duration() -> None:
    s = fdi.Scenario.load("arm2dof-nominal")
    assert fingerprint(s) == fingerprint(s.replace(duration=0.2))
    longer = dataclasses.replace(s.diagnosis.identification, periods=3)
    other = s.replace(diagnosis=dataclasses.replace(s.diagnosis, identification=longer))
    assert fingerprint(other) != fingerprint(s)


def test_model_file_round_trips_the_held_out_fields(tmp_path) -> None:
    from tests.identify.test_identify_model import _model

    base = _model()
    report = dataclasses.replace(
        base.report,
        trajectory="excitation: test",
        holdout_runs=("a", "b"),
        holdout_rms_nominal=(1.5, 0.25),
        holdout_rms_identified=(0.125, 0.0625),
    )
    model = dataclasses.replace(base, report=report)
    path = model.save(tmp_path / "m.toml")
    back = IdentifiedModel.load(path)
    assert back == model
    assert back.report.holdout_rms_identified == (0.125, 0.0625)
    assert "holdout_rms_nominal = [1.5, 0.25]" in path.read_text()
    # a file without them (written before the check existed) still reads, unchecked
    plain = IdentifiedModel.from_dict(base.to_dict())
    assert plain.report.holdout_runs == () and "held-out check: none" in format_report(plain)
    with pytest.raises(ConfigError) as info:
        dataclasses.replace(base, report=dataclasses.replace(report, holdout_rms_nominal=(1.0,)))
    assert info.value.key == "fit.holdout_rms_nominal"


def test_identification_table_is_read_from_toml_and_checked() -> None:
    s = fdi.Scenario.load("arm2dof-nominal")
    data = s.to_dict()
    data["diagnosis"]["identification"] = {"trajectory": "task", "period": 4.0, "periods": 3}
    back = fdi.Scenario.from_dict(data)
    assert back.diagnosis.identification == IdentificationSpec(
        trajectory="task", period=4.0, periods=3
    )
    assert back.diagnosis.identification.duration == 12.0
    data["diagnosis"]["identification"] = {"trajectory": "random"}
    with pytest.raises(ConfigError, match="valid: excitation, task"):
        fdi.Scenario.from_dict(data)


def test_cli_identify_holdout_prints_stores_and_refuses(tmp_path, capsys) -> None:
    from fdi.cli import main

    base = fdi.Scenario.load("arm2dof-ideal").replace(diagnosis=DiagnosisSpec(enabled=False))
    other = base.replace(
        name="other-phase",
        seed=3,
        trajectory=dataclasses.replace(base.trajectory, phase_deg=90.0),
        duration=3.0,
    )
    friction = (fdi.parse_fault("friction:joint=1,t=0,viscous=1.0,coulomb=2.0"),)
    fit = fdi.simulate(base.replace(duration=4.0, faults=friction), tmp_path)
    held = fdi.simulate(other.replace(faults=friction), tmp_path)
    out = tmp_path / "model.toml"
    argv = ["identify", str(fit.path), "--out", str(out), "--holdout", str(held.path)]
    assert main([*argv, "--json"]) == 0
    report = json.loads(capsys.readouterr().out)["holdout"]
    assert report["runs"] == ["other-phase"]
    stored = IdentifiedModel.load(out).report
    assert list(stored.holdout_rms_identified) == report["rms_identified"]
    # the shoulder's 2 N·m Coulomb and 1 N·m·s/rad viscous friction are in the URDF's error
    assert report["rms_nominal"][0] > 1.0 > 10 * report["rms_identified"][0]
    assert main(argv) == 0
    assert "held-out torque-prediction RMS on 1 run(s)" in capsys.readouterr().out
    # without friction the URDF is the arm: a fit on 0.5 s is worse on the other phase
    short = fdi.simulate(base.replace(name="short", duration=0.5), tmp_path)
    plain = fdi.simulate(other.replace(name="plain"), tmp_path)
    refused = tmp_path / "refused.toml"
    argv = ["identify", str(short.path), "--out", str(refused), "--holdout", str(plain.path)]
    assert main(argv) == 2
    assert "worse than the URDF" in capsys.readouterr().err
    assert not refused.exists()


@pytest.mark.slow
def test_ur5_excitation_around_the_task_start_never_reaches_the_effort_limit() -> None:
    from fdi.sim.identification import excitation_centre, excitation_for, excitation_spec
    from fdi.sim.plan import plan_reference

    robots = RobotCache()
    s = fdi.Scenario.load("ur5-nominal")
    nominal = robots("ur5")
    ident = s.diagnosis.identification
    centre = excitation_centre(s, nominal)
    # the task's start is well inside every limit: the centre is that pose itself
    np.testing.assert_allclose(centre, plan_reference(s, nominal).q[0])
    design = excitation_for(s, nominal, excitation_spec(ident), ident)
    assert design.q0 == tuple(centre)
    plan = excitation_plan(design, nominal, s.dt, 3.0)
    (run,) = fault_free_runs(s, OFF, [1], robots, "sat", duration=3.0, plan=plan)
    at_limit = np.mean(np.abs(run.tau_cmd) >= 0.999 * nominal.effort_max, axis=0)
    # measured: 0 on every joint
    np.testing.assert_array_equal(at_limit, 0.0)
