"""The Stribeck family of the identified friction: its columns, its fit, its file."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

import fdi
from fdi.errors import ConfigError
from fdi.identify import IdentifiedModel, format_report
from fdi.identify.fit import fit, friction_velocities
from fdi.identify.model import DEFAULT_STRIBECK_VELOCITY
from fdi.identify.regressor import friction_columns, regressor
from fdi.identify.samples import Samples
from fdi.sim.identification import identify_scenario
from tests.identify.test_identify_model import _model

V_S, V_ST = 0.2, 0.05  # rad/s


def test_friction_columns_against_their_closed_form() -> None:
    v = np.array([0.0, 0.05, -0.1, 1.0])
    cols = friction_columns(v, V_S, V_ST)
    assert cols.shape == (4, 4)
    np.testing.assert_array_equal(cols[:, 0], v)
    np.testing.assert_array_equal(cols[:, 3], 1.0)
    # tanh(v / 0.2): 0, tanh(0.25) = 0.2449187, tanh(-0.5) = -0.4621172, tanh(5) = 0.9999092
    np.testing.assert_allclose(cols[:, 1], [0.0, 0.2449187, -0.4621172, 0.9999092], atol=1e-7)
    # exp(-(v / 0.05)^2) tanh(v / 0.2): 0; e^-1 x 0.2449187 = 0.0901005;
    # e^-4 x (-0.4621172) = -0.0084640; e^-400 x 0.9999 = 0
    np.testing.assert_allclose(cols[:, 2], [0.0, 0.0901005, -0.0084640, 0.0], atol=1e-7)
    assert friction_columns(v, V_S).shape == (4, 2)  # no v_st: viscous and Coulomb only


def test_regressor_places_each_joint_s_friction_columns() -> None:
    robot = fdi.Robot.load("arm2dof")
    q, v, a = np.array([[0.3, -0.4]]), np.array([[0.05, -0.1]]), np.array([[1.0, 2.0]])
    a3 = regressor(robot, q, v, a, V_S, V_ST)
    n_rigid = 10 * (robot.model.njoints - 1)
    assert a3.shape == (1, 2, n_rigid + 8)
    fric = a3[0, :, n_rigid:]  # joint rows; viscous, Coulomb, Stribeck, offset columns of 2 each
    expected = np.array(
        [
            [0.05, 0.0, 0.2449187, 0.0, 0.0901005, 0.0, 1.0, 0.0],
            [0.0, -0.1, 0.0, -0.4621172, 0.0, -0.0084640, 0.0, 1.0],
        ]
    )
    np.testing.assert_allclose(fric, expected, atol=1e-7)
    # the rigid-body block is Pinocchio's regressor, the same as without the Stribeck term
    np.testing.assert_array_equal(a3[..., :n_rigid], regressor(robot, q, v, a, V_S)[..., :n_rigid])


def test_model_friction_against_its_closed_form() -> None:
    model = _model(stribeck=(1.0, 0.5), offset=(0.1, -0.2), v_s=V_S, stribeck_velocity=V_ST)
    got = model.friction([0.05, -0.1])
    # viscous (1, 0.5), Coulomb (2, 0): 0.05 + (2 + e^-1) tanh(0.25) + 0.1 = 0.7299379;
    # -0.05 + 0.5 e^-4 tanh(-0.5) - 0.2 = -0.2542320
    np.testing.assert_allclose(got, [0.7299379, -0.2542320], atol=1e-7)
    np.testing.assert_array_equal(model.friction_function()(np.array([[0.05, -0.1]]))[0], got)


def test_a_model_file_without_the_stribeck_term_reads_it_as_zero(tmp_path) -> None:
    new = _model(stribeck=(1.0, 0.5), offset=(0.1, -0.2), stribeck_velocity=0.07)
    path = new.save(tmp_path / "new.toml")
    assert IdentifiedModel.load(path) == new
    # a file as written before the term: no stribeck, offset, stribeck_velocity keys
    old = _model().to_dict()
    del old["stribeck_velocity"], old["friction"]["stribeck"], old["friction"]["offset"]
    del old["fit"]["holdout_rms_coulomb"]
    back = IdentifiedModel.from_dict(old)
    assert back.stribeck == (0.0, 0.0) and back.offset == (0.0, 0.0)
    assert back.stribeck_velocity == DEFAULT_STRIBECK_VELOCITY and not back.has_stribeck
    v = np.array([0.05, -0.1])
    np.testing.assert_allclose(back.friction(v), [1.0, 0.5] * v + [2.0, 0.0] * np.tanh(v / 0.01))
    assert "v_st" not in format_report(back)
    with pytest.raises(ConfigError, match=r"friction.stribeck\[1\]: must be >= 0"):
        _model(stribeck=(1.0, -0.5))
    with pytest.raises(ConfigError, match=r"friction.offset: 3 values; the robot has 2 joints"):
        _model(offset=(0.0, 0.0, 0.0))
    with pytest.raises(ConfigError, match=r"stribeck_velocity: must be > 0 rad/s, got 0.0"):
        _model(stribeck_velocity=0.0)


def _synthetic(robot: fdi.Robot, friction, seed: int = 0) -> Samples:
    """Samples whose torque is the URDF's RNEA plus ``friction(v)``, exactly."""
    rng = np.random.default_rng(seed)
    n = 1200
    q = rng.uniform(-1.5, 1.5, (n, robot.nv))
    v = rng.uniform(-0.3, 0.3, (n, robot.nv))  # a third of the samples below 0.1 rad/s
    a = rng.uniform(-2.0, 2.0, (n, robot.nv))
    tau = np.asarray(robot.inverse_dynamics(q, v, a)) + friction(v)
    return Samples(q, v, a, tau, ("synthetic",), (n,), ("tau_applied",))


def test_the_fit_recovers_a_known_stribeck_term_from_exact_torques() -> None:
    robot = fdi.Robot.load("arm2dof")
    true = _model(
        inertial=tuple(tuple(t) for t in _nominal(robot)),
        viscous=(16.0, 5.0),
        coulomb=(11.0, 3.5),
        stribeck=(2.85, 0.9),
        offset=(0.3, -0.1),
        v_s=V_S,
        stribeck_velocity=V_ST,
    )
    samples = _synthetic(robot, true.friction_function())
    assert friction_velocities(robot, samples) == (V_S, V_ST)  # v_s to 3 digits, v_st on the grid
    got = fit(robot, samples, V_S, v_st=V_ST)
    # exact torques: only the pull toward the prior (ridge 1e-5) moves the coefficients
    # (measured: Stribeck 2.8533 / 0.9010, 0.12 % at most)
    np.testing.assert_allclose(got.stribeck, true.stribeck, rtol=3e-3)
    np.testing.assert_allclose(got.offset, true.offset, rtol=3e-3)
    np.testing.assert_allclose(got.coulomb, true.coulomb, rtol=3e-3)
    np.testing.assert_allclose(got.viscous, true.viscous, rtol=3e-3)
    # the family without the term leaves the Stribeck excess in the residual
    plain = fit(robot, samples, V_S)
    assert np.all(plain.stribeck == 0) and np.all(got.rms_after < plain.rms_after / 100)


def _nominal(robot: fdi.Robot) -> np.ndarray:
    from fdi.identify.fit import nominal_parameters

    return nominal_parameters(robot)


@pytest.mark.slow
def test_scenario_identification_recovers_the_true_arm_s_stribeck_term() -> None:
    # arm2dof's true arm in the identified family (drawn inertias, viscous 16.3 / 5.2, Coulomb
    # 11.4 / 3.6, tanh width 0.2), plus a Stribeck excess and an offset; the observers read the
    # command, fitted on the Fourier excitation (2 x 10 s) and checked on 2 held-out motions
    base = fdi.Scenario.load("arm2dof-nominal").within_model_family().replace(duration=0.2)
    arm = dataclasses.replace(
        base.plant.mismatch, stribeck=(2.85, 0.9), stribeck_velocity=V_ST, offset=(0.3, -0.1)
    )
    ident = dataclasses.replace(base.diagnosis.identification, friction="stribeck")
    base = base.replace(
        plant=dataclasses.replace(base.plant, mismatch=arm),
        diagnosis=dataclasses.replace(base.diagnosis, identification=ident),
    )
    model = identify_scenario(base)
    assert model.stribeck_velocity == V_ST and model.v_s == pytest.approx(V_S, rel=0.02)
    # measured: Stribeck 2.846 / 0.9025, offset 0.271 / -0.097 (held-out RMS 0.0268 / 0.0047
    # N·m against 0.098 / 0.029 without the term)
    np.testing.assert_allclose(model.stribeck, (2.85, 0.9), rtol=0.02)
    np.testing.assert_allclose(model.offset, (0.3, -0.1), atol=0.05)
    np.testing.assert_allclose(model.coulomb, (11.4, 3.6), rtol=0.02)
    rep = model.report
    # better on held-out motions than the URDF and than the family without the term
    assert np.all(np.asarray(rep.holdout_rms_identified) < np.asarray(rep.holdout_rms_coulomb))
    assert math.isfinite(rep.condition_number) and rep.condition_number < 1000


def test_the_friction_family_is_a_checked_identification_key() -> None:
    from fdi.monitor.identification_spec import IdentificationSpec

    assert IdentificationSpec().friction == "coulomb"
    with pytest.raises(ConfigError, match=r"unknown friction 'lugre'; valid: stribeck, coulomb"):
        IdentificationSpec(friction="lugre")


@pytest.mark.slow
def test_cli_identify_fits_the_stribeck_family_on_request(tmp_path, capsys) -> None:
    import json

    from fdi.cli import main
    from fdi.identify.fit import STRIBECK_VELOCITIES
    from fdi.monitor.spec import DiagnosisSpec

    scenario = fdi.Scenario.load("arm2dof-ideal").replace(
        duration=4.0,
        diagnosis=DiagnosisSpec(enabled=False),
        faults=(fdi.parse_fault("friction:joint=1,t=0,viscous=1.0,coulomb=2.0"),),
    )
    run = fdi.simulate(scenario, tmp_path)
    out = tmp_path / "model.toml"
    assert main(["identify", str(run.path), "--out", str(out), "--json", "--stribeck"]) == 0
    report = json.loads(capsys.readouterr().out)
    # 10 per body, viscous, Coulomb, Stribeck and offset per joint
    assert report["n_params"] == 28 and report["stribeck_velocity"] in STRIBECK_VELOCITIES
    assert set(report["joints"][0]) >= {"stribeck", "offset"}
    assert IdentifiedModel.load(out).stribeck_velocity == report["stribeck_velocity"]
