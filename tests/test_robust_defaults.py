"""The shipped bases run the motion-robust residual evaluation (docs/robustness.md)."""

from __future__ import annotations

from pathlib import Path

import pytest

from fdi._config import read_toml
from fdi.derive import ROBUST_DIAGNOSIS, derive_scenario
from fdi.monitor.normalise import NormalisationKind
from fdi.monitor.spec import DiagnosisSpec
from fdi.scenario import Scenario

ROOT = Path(__file__).resolve().parents[1]


def test_arm2dof_nominal_has_the_benchmarked_robust_settings() -> None:
    # the configuration docs/robustness.md measured: benchmarks/configs/robust-fitted.toml
    config = read_toml(ROOT / "benchmarks" / "configs" / "robust-fitted.toml")["diagnosis"]
    want = Scenario.from_dict(
        {**Scenario.load("arm2dof-nominal").to_dict(), "diagnosis": config}
    ).diagnosis
    got = Scenario.load("arm2dof-nominal").diagnosis
    assert got.adaptation == want.adaptation and got.adaptation.enabled
    assert got.normalisation == want.normalisation
    assert got.normalisation.kind is NormalisationKind.MOTION
    assert got.normalisation.to_fit  # no coefficients: fdi.fit fits them
    assert got.training == want.training and got.training.runs == 5
    assert got.calibrates_on_training  # "auto": thresholds on the training runs
    assert got.rebase == want.rebase and got.rebase.enabled


@pytest.mark.parametrize("name", ["ur5-nominal", "panda-nominal"])
def test_other_bases_adapt_and_re_base_without_normalisation_coefficients(name: str) -> None:
    d = Scenario.load(name).diagnosis
    assert d.adaptation.enabled and d.rebase.enabled
    assert d.normalisation.kind is NormalisationKind.NONE


@pytest.mark.parametrize("name", ["paper", "paper-feasible"])
def test_the_seed_papers_scenarios_keep_the_plain_residual(name: str) -> None:
    d = Scenario.load(name).diagnosis
    assert d == d.plain()


def test_a_derived_scenario_adapts_and_re_bases() -> None:
    table = derive_scenario("arm2dof").table
    d = Scenario.from_dict(table).diagnosis
    assert d.adaptation.enabled and d.rebase.enabled
    assert d.normalisation.kind is NormalisationKind.NONE
    # the table holds copies: editing it leaves the module's constant as it is
    table["diagnosis"]["adaptation"]["enabled"] = False
    assert ROBUST_DIAGNOSIS["adaptation"] == {"enabled": True}


def test_plain_turns_the_three_options_off_and_keeps_the_rest() -> None:
    shipped = Scenario.load("arm2dof-nominal").diagnosis
    plain = shipped.plain()
    spec = DiagnosisSpec()
    assert (plain.adaptation, plain.normalisation, plain.rebase) == (
        spec.adaptation,
        spec.normalisation,
        spec.rebase,
    )
    assert not plain.adaptation.enabled and not plain.rebase.enabled
    assert plain.normalisation.kind is NormalisationKind.NONE
    assert plain.model == shipped.model == "identified"
    assert plain.detectors == shipped.detectors and plain.primary == shipped.primary


def test_held_out_runs_that_end_before_the_detectors_watch_are_refused_first() -> None:
    from fdi.errors import ShortDataError
    from fdi.sim.fit import check_holdout_length, holdout_rates

    short = Scenario.load("arm2dof-nominal").replace(duration=1.0)  # settle = 1 s
    with pytest.raises(ShortDataError, match=r"runs of 1 s end within the 1 s before"):
        check_holdout_length(short)
    # before any fit or run: no calibration is needed to be refused
    with pytest.raises(ShortDataError, match="diagnosis.adaptation.settle"):
        holdout_rates(short, None, 1)  # type: ignore[arg-type]
    check_holdout_length(short.replace(duration=1.5))  # 0.5 s watched
    # the plain residual watches after 5 / K = 50 ms
    check_holdout_length(short.replace(diagnosis=short.diagnosis.plain()))


def test_a_kalman_intensity_fit_on_runs_within_the_warm_up_is_refused_first() -> None:
    from fdi.errors import ShortDataError
    from fdi.sim.calibration_kalman import fit_intensity
    from fdi.sim.prepare import RobotCache

    short = Scenario.load("arm2dof-nominal").replace(duration=0.8)
    with pytest.raises(ShortDataError, match=r"runs of 0\.8 s end within the 1 s warm-up"):
        fit_intensity(short, RobotCache())
