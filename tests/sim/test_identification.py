"""diagnosis.model: observers on an identified model, from a file or fitted and cached."""

from __future__ import annotations

import dataclasses
import shutil
from pathlib import Path
from typing import Any

import numpy as np
import pytest

import fdi
from fdi.errors import ConfigError
from fdi.identify import IdentifiedModel, identify
from fdi.monitor.spec import DiagnosisSpec
from fdi.monitor.wiring import warmup_steps
from fdi.sim import calibration
from fdi.sim.execute import group_key, run_group
from fdi.sim.identification import Identifier, fingerprint
from fdi.sim.prepare import RobotCache, prepare

# The true arm carries 0.5 kg the URDF lacks: a gravity torque of up to 3.4 N·m on the
# shoulder and 1.3 N·m on the elbow that the nominal model leaves in the residual.
PAYLOAD = 0.5


def _scenario(model: str = "nominal", **diagnosis: Any) -> fdi.Scenario:
    s = fdi.Scenario.load("arm2dof-nominal").ideal().replace(duration=4.0)
    # the fixed model's residual: the plain evaluation (the shipped adaptation would learn
    # the payload's and the friction's torque whatever the model)
    return s.replace(
        plant=dataclasses.replace(s.plant, payload_kg=PAYLOAD),
        diagnosis=dataclasses.replace(s.diagnosis.plain(), model=model, **diagnosis),
    )


def _outputs(scenario: fdi.Scenario, identifier: Identifier | None = None) -> dict[str, np.ndarray]:
    """The observer outputs (steps after the warm-up, nv) of one fault-free run, N·m.

    ``residual`` is the momentum observer's, ``d_hat`` the Kalman filter's estimate.
    """
    robots = RobotCache() if identifier is None else identifier.robots
    if identifier is not None:  # "identified" -> the model's file
        scenario = identifier(scenario)
    rows = prepare([scenario], robots)
    out = run_group(rows, robots).diagnosis
    assert out is not None
    k0 = warmup_steps(scenario.diagnosis, scenario.dt)
    return {name: out.outputs[name][k0:, 0] for name in ("residual", "d_hat")}


def _residual(scenario: fdi.Scenario) -> np.ndarray:
    return _outputs(scenario)["residual"]


def _rms(r: np.ndarray) -> np.ndarray:
    return np.sqrt(np.mean(r**2, axis=0))


@pytest.fixture(scope="module")
def identified() -> tuple[Identifier, dict[str, np.ndarray]]:
    identifier = Identifier(RobotCache())
    return identifier, _outputs(_scenario("identified"), identifier)


def test_identified_model_removes_the_payload_bias(identified) -> None:
    identifier, ident = identified
    nominal = _outputs(_scenario("nominal"))
    r_ident, r_nominal = ident["residual"], nominal["residual"]
    # the Kalman filter runs on the same model: its disturbance estimate loses the bias too
    d_nominal, d_ident = nominal["d_hat"].mean(axis=0), ident["d_hat"].mean(axis=0)
    assert np.all(np.abs(d_nominal) > [3.0, 1.1]) and np.all(np.abs(d_ident) < 0.02), (
        d_nominal,
        d_ident,
    )
    rms_nominal, rms_ident = _rms(r_nominal), _rms(r_ident)
    # measured: nominal 3.42 and 1.30 N·m, identified 0.196 and 0.025 N·m (17x and 52x)
    assert np.all(rms_nominal > [3.0, 1.1])
    assert np.all(rms_nominal >= 10.0 * rms_ident), (rms_nominal, rms_ident)
    # what is left is the velocity noise through M(q), not a bias
    assert np.all(np.abs(r_ident.mean(axis=0)) < 0.01)
    assert identifier.fits == 1


def test_a_family_shares_the_model_of_its_first_scenario(identified) -> None:
    first, _ = identified
    s = _scenario("identified")
    rows = prepare([first(s), first(s.replace(name="other-seed", seed=8))], first.robots)
    # both seeds of the family share the model and its file: no second fit
    path = Path(rows[0].scenario.diagnosis.model)
    assert path.is_file() and rows[1].scenario.diagnosis.model == str(path)
    assert rows[0].model == rows[1].model == IdentifiedModel.load(path)
    assert group_key(rows[0]) == group_key(rows[1])
    assert first.fits == 1


def test_nominal_is_the_default_and_prepares_no_model() -> None:
    assert DiagnosisSpec().model == "nominal"
    (p,) = prepare([fdi.Scenario.load("arm2dof-ideal")], RobotCache())
    assert p.model is None
    with pytest.raises(ConfigError, match="model") as info:
        DiagnosisSpec(model=" ")
    assert info.value.key == "model"
    with pytest.raises(ConfigError) as info:
        DiagnosisSpec(identification_runs=0)
    assert info.value.key == "identification_runs"


def test_identified_needs_an_identifier() -> None:
    with pytest.raises(ConfigError, match="fault-free runs") as info:
        prepare([_scenario("identified")], RobotCache())
    assert info.value.key == "diagnosis.model"


# -- a model file: friction and inertias round trip into the observers ------------------------

VISCOUS = (2.0, 0.5)  # N·m·s/rad
COULOMB = (3.0, 1.0)  # N·m


def _true_arm(s: fdi.Scenario) -> fdi.Scenario:
    """``s`` on an arm with friction (the plant's friction fault from t = 0) and the payload."""
    faults = tuple(
        fdi.parse_fault(f"friction:joint={j + 1},t=0,viscous={v},coulomb={c}")
        for j, (v, c) in enumerate(zip(VISCOUS, COULOMB, strict=True))
    )
    return s.replace(faults=faults)


@pytest.fixture(scope="module")
def model_file(tmp_path_factory: pytest.TempPathFactory) -> Path:
    data = _true_arm(_scenario()).replace(diagnosis=DiagnosisSpec(enabled=False))
    model = identify([fdi.simulate(data, cache=False)])
    return model.save(tmp_path_factory.mktemp("file") / "arm.toml")


def test_model_file_runs_the_observers_on_its_inertias_and_friction(
    model_file: Path, tmp_path: Path
) -> None:
    model = IdentifiedModel.load(model_file)
    np.testing.assert_allclose(model.viscous, VISCOUS, rtol=0.05)
    np.testing.assert_allclose(model.coulomb, COULOMB, rtol=0.05)
    (p,) = prepare([_true_arm(_scenario(str(model_file)))], RobotCache())
    assert p.model == model
    rms_file = _rms(_residual(_true_arm(_scenario(str(model_file)))))
    rms_nominal = _rms(_residual(_true_arm(_scenario())))
    # without friction in the model the residual keeps it: the file's friction is used
    frictionless = dataclasses.replace(model, viscous=(0.0, 0.0), coulomb=(0.0, 0.0))
    path = frictionless.save(tmp_path / "no-friction.toml")
    rms_no_friction = _rms(_residual(_true_arm(_scenario(str(path)))))
    # measured: file 0.196 and 0.024 N·m; nominal 29x and 10x that (on the elbow the
    # payload's and the friction's torques partly cancel), frictionless 17x and 45x
    assert np.all(rms_nominal >= 5.0 * rms_file), (rms_nominal, rms_file)
    assert np.all(rms_no_friction >= 8.0 * rms_file), (rms_no_friction, rms_file)


def test_a_model_of_another_robot_is_refused(model_file: Path, tmp_path: Path) -> None:
    ur5 = fdi.Scenario.load("ur5-nominal")
    ur5 = ur5.replace(diagnosis=dataclasses.replace(ur5.diagnosis, model=str(model_file)))
    with pytest.raises(ConfigError, match="robot 'arm2dof', the scenario's is 'ur5'") as info:
        prepare([ur5], RobotCache())
    assert str(model_file) in str(info.value) and info.value.key == "diagnosis.model"
    renamed = dataclasses.replace(IdentifiedModel.load(model_file), joint_names=("a", "b"))
    path = renamed.save(tmp_path / "renamed.toml")
    with pytest.raises(ConfigError, match=r"joints are \['a', 'b'\]") as info:
        prepare([_scenario(str(path))], RobotCache())
    assert str(path) in str(info.value)
    with pytest.raises(ConfigError, match="missing.toml") as info:
        prepare([_scenario(str(tmp_path / "missing.toml"))], RobotCache())
    assert info.value.key == "diagnosis.model"


def test_the_calibration_fingerprint_follows_the_file_content(
    model_file: Path, tmp_path: Path
) -> None:
    copy = Path(shutil.copyfile(model_file, tmp_path / "copy.toml"))
    fp = calibration.fingerprint(_scenario(str(model_file)))
    assert calibration.fingerprint(_scenario(str(copy))) == fp  # the content, not the path
    assert fp != calibration.fingerprint(_scenario())
    model = IdentifiedModel.load(copy)
    dataclasses.replace(model, viscous=(model.viscous[0] * 1.01, model.viscous[1])).save(copy)
    assert calibration.fingerprint(_scenario(str(copy))) != fp
    # the identification itself does not depend on the detectors or the seed
    s = _scenario("identified")
    assert fingerprint(s) == fingerprint(
        s.replace(seed=99, diagnosis=dataclasses.replace(s.diagnosis, detectors=("cusum",)))
    )
    assert fingerprint(s) != fingerprint(
        s.replace(plant=dataclasses.replace(s.plant, payload_kg=0.25))
    )


def test_simulate_identifies_then_calibrates_on_the_model(tmp_path: Path) -> None:
    s = _scenario("identified", identification_runs=1, calibration_runs=2).replace(duration=6.0)
    run = fdi.simulate(s)
    assert run.metadata["fit"]["provenance"]["model"]["source"] == "identified"
    fitted = fdi.fit(s)  # the simulation's fit, from the fit cache
    assert fitted.model is not None and fitted.model.robot == "arm2dof"
    path = fitted.model.save(tmp_path / "model.toml")
    # the calibration's fingerprint is that of the scenario on the model file
    assert run.metadata["diagnosis"]["calibration"] == calibration.fingerprint(
        s.replace(diagnosis=dataclasses.replace(s.diagnosis, model=str(path)))
    )
    assert run.status == "ok" and run.metrics["false_alarms"]["count"] == 0


def test_cli_run_model_names_a_missing_file(tmp_path: Path, capsys) -> None:
    from fdi.cli import main

    missing = tmp_path / "missing.toml"
    code = main(["run", "arm2dof-nominal", "--model", str(missing), "--out", str(tmp_path)])
    err = capsys.readouterr().err
    assert code == 2 and f"diagnosis.model: model file {missing}: file not found" in err


def test_every_error_rate_source_shares_one_fit() -> None:
    """The fit's copies read the measurement, so the loop's signal source is not in its key."""
    from fdi.control.pid_config import SignalSource

    paper = fdi.Scenario.load("paper")
    o = SignalSource.OBSERVER
    observer = paper.replace(
        controller=dataclasses.replace(paper.controller, error_rate=o, error=o)
    )
    measured = paper.replace(
        controller=dataclasses.replace(
            paper.controller, error_rate=SignalSource.MEASURED, error=SignalSource.MEASURED
        )
    )
    assert fingerprint(observer) == fingerprint(measured)
    # the gains are part of the arm's motion, hence of the key
    gains = {"kp": (300.0, 200.0), "ki": (10.0, 10.0), "kd": (20.0, 10.0)}
    stiffer = dataclasses.replace(paper.controller, **gains)
    assert fingerprint(paper.replace(controller=stiffer)) != fingerprint(paper)
