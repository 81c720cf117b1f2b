"""The shipped bases run the motion-robust residual evaluation (docs/robustness.md)."""

from __future__ import annotations

from pathlib import Path

import pytest

from fdi._config import read_toml
from fdi.campaign.families import merged as deep_merged
from fdi.derive import ROBUST_DIAGNOSIS, derive_scenario
from fdi.monitor.normalise import NormalisationKind
from fdi.monitor.spec import DiagnosisSpec
from fdi.scenario import Scenario

ROOT = Path(__file__).resolve().parents[1]


def test_arm2dof_nominal_has_the_benchmarked_robust_settings() -> None:
    # docs/robustness.md#training-draws: robust-arm2dof.toml's coefficients, the thresholds
    # on robust-fitted.toml's training motions
    pasted = read_toml(ROOT / "benchmarks" / "configs" / "robust-arm2dof.toml")["diagnosis"]
    fitted = read_toml(ROOT / "benchmarks" / "configs" / "robust-fitted.toml")["diagnosis"]
    spread = read_toml(ROOT / "benchmarks" / "configs" / "tail-spread.toml")["diagnosis"]
    base = Scenario.load("arm2dof-nominal")

    def merged(table: dict) -> DiagnosisSpec:
        return Scenario.from_dict({**base.to_dict(), "diagnosis": table}).diagnosis

    got = base.diagnosis
    assert got.adaptation == merged(pasted).adaptation and got.adaptation.enabled
    assert got.normalisation == merged(pasted).normalisation
    assert got.normalisation.kind is NormalisationKind.MOTION
    assert got.normalisation.velocity == (1.4034, 0.6236)
    assert got.normalisation.acceleration == (1.899, 0.9942)
    # docs/calibration-spread.md: 15 runs per motion, the tail on 60 peaks, one standard error
    assert got.training.motions == merged(fitted).training.motions
    assert got.training == merged(spread).training and got.training.runs == 15
    assert got.tail == merged(spread).tail and (got.tail.peaks, got.tail.margin) == (60, 1.0)
    assert got.calibration_motions == "training" and got.calibrates_on_training
    assert got.rebase == merged(pasted).rebase and got.rebase.enabled
    # merged over the base as the operation benchmark merges it, robust-fitted.toml
    # leaves the coefficients to the fit (a key it omitted would keep the base's)
    over = deep_merged(base.to_dict()["diagnosis"], fitted)
    assert merged(over).normalisation.to_fit
    assert not merged(deep_merged(base.to_dict()["diagnosis"], pasted)).normalisation.to_fit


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
    # thresholds on the task's copies, as without the robust options
    assert shipped.calibrates_on_training and not plain.calibrates_on_training
    assert (plain.calibration_motions, plain.training) == (spec.calibration_motions, spec.training)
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
