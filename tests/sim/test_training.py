"""The fit's training motions: the normalisation's coefficients and thresholds across motions."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

import fdi
from fdi._config import from_dict, to_dict
from fdi.errors import ConfigError, FdiError
from fdi.monitor.adaptation import AdaptationSpec
from fdi.monitor.normalise import (
    NormalisationKind,
    NormalisationSpec,
    fit_normalisation,
    motion_scale_series,
)
from fdi.monitor.rebase import RebaseSpec
from fdi.monitor.spec import DiagnosisSpec
from fdi.monitor.training_spec import TRAINING_MOTIONS, TrainingSpec
from fdi.monitor.wiring import calibrate_series
from fdi.scenario import TimingKind
from fdi.sim.fitted import Fitted, fit_fingerprint, fit_record, load_fitted
from fdi.sim.prepare import RobotCache
from fdi.sim.training import (
    TrainingMotion,
    TrainingRuns,
    pooled,
    training_fingerprint,
    training_motions,
    training_seeds,
)

DT, KDT = 1e-3, 0.1


def _velocities(n: int, batch: int) -> np.ndarray:
    """Two tones per joint and run: ``v²`` and ``a²`` vary independently, ``(n, B, 2)``."""
    t = np.arange(n) * DT
    out = np.empty((n, batch, 2))
    for b in range(batch):
        out[:, b, 0] = 0.5 * np.sin((2.0 + b) * t) + 0.3 * np.sin(7.3 * t + b)
        out[:, b, 1] = 0.8 * np.sin(1.3 * t + 1.0) + 0.2 * np.sin((9.1 - b) * t)
    return out


def test_fit_normalisation_gives_back_the_coefficients_of_an_exact_squared_residual():
    # r² = σ0² (1 + c_v² v_f² + c_a² a_f²) exactly: the least-squares fit of r² on
    # (1, v_f², a_f²) is exact, so c_v, c_a (and σ0) come back to round-off
    c_v, c_a, sigma0 = (1.4, 0.6), (1.9, 1.0), 0.02
    v = _velocities(6000, 3)
    truth = NormalisationSpec("motion", c_v, c_a)
    r = sigma0 * motion_scale_series(truth, v, dt=DT, kdt=KDT)
    got = fit_normalisation(
        [r[:, b] for b in range(3)], [v[:, b] for b in range(3)], dt=DT, kdt=KDT, skip=50
    )
    assert got.kind is NormalisationKind.MOTION
    np.testing.assert_allclose(got.velocity, c_v, rtol=1e-6)
    np.testing.assert_allclose(got.acceleration, c_a, rtol=1e-6)


def test_offline_scale_of_a_lost_sample_holds_the_last_velocity():
    # v_h holds the last finite sample: a NaN at k = 3 gives the scale of v[2] repeated
    spec = NormalisationSpec("motion", (2.0,), (0.0,))
    v = np.full((6, 1, 1), 0.5)
    lost = v.copy()
    lost[3] = np.nan
    np.testing.assert_array_equal(
        motion_scale_series(spec, lost, dt=DT, kdt=KDT),
        motion_scale_series(spec, v, dt=DT, kdt=KDT),
    )


def _series(rng: np.random.Generator, batch: int, spike: float = 0.0) -> dict[str, np.ndarray]:
    """Fault-free outputs of ``batch`` runs of 4 s; ``spike`` for 50 ms every 0.5 s on joint 1."""
    n = 4000
    out = {
        "residual": rng.standard_normal((n, batch, 2)),
        "consistency": rng.standard_normal((n, batch, 2)),
        "v_meas": np.zeros((n, batch, 2)),
    }
    for k in range(200, n, 500):  # longer than any debounce
        out["residual"][k : k + 50, :, 0] += spike
    return out


def _motion(name: str, series: dict[str, np.ndarray]) -> TrainingRuns:
    m = TrainingMotion(name, fdi.Scenario.load("arm2dof-nominal"))
    return TrainingRuns(m, series, tuple(range(series["residual"].shape[1])), 0)


def test_calibration_on_training_motions_sees_every_motion():
    # Motion "b" has 40-sigma excursions on joint 1 that motion "a" lacks: the threshold
    # fitted on the union must sit above them, as one fitted on "a" alone does not.
    rng = np.random.default_rng(5)
    a, b = _series(rng, 3), _series(rng, 2, spike=40.0)
    spec = DiagnosisSpec(detectors=("threshold",), primary="threshold")

    def threshold(runs: list[TrainingRuns]) -> np.ndarray:
        cal = calibrate_series(
            spec, pooled(runs, spec, DT), dt=DT, robot="arm2dof", joint_names=("s", "e"),
            fingerprint="0",
        )  # fmt: skip
        c = cal.detectors["threshold"]
        assert c.data.n_runs == sum(r.series["residual"].shape[1] for r in runs)
        h = np.broadcast_to(np.asarray(c.detector.threshold, dtype=float), (4,))
        return h * np.asarray(c.noise.scale) + np.abs(np.asarray(c.noise.offset))

    only_a = threshold([_motion("task", a)])
    union = threshold([_motion("task", a), _motion("speed", b)])
    assert only_a[0] < 10.0 < 40.0 < union[0]
    # the union's maximum over the spikes of b: no alarm on the data it was fitted on
    pooled_b = pooled([_motion("task", a), _motion("speed", b)], spec, DT)
    assert pooled_b["residual"].shape[1] == 5
    np.testing.assert_array_equal(pooled_b["residual"][:, 3:], b["residual"])
    # the order of the motions does not matter
    np.testing.assert_allclose(threshold([_motion("speed", b), _motion("task", a)]), union)


def test_pooled_series_are_normalised_as_the_loop_normalises_them():
    rng = np.random.default_rng(2)
    s = _series(rng, 2)
    s["v_meas"] = _velocities(4000, 2)
    norm = NormalisationSpec("motion", (1.0, 0.5), (0.8, 0.2))
    spec = DiagnosisSpec(normalisation=norm)
    got = pooled([_motion("task", s)], spec, DT)
    want = s["residual"] / motion_scale_series(norm, s["v_meas"], dt=DT, kdt=100.0 * DT)
    np.testing.assert_array_equal(got["residual"], want)
    np.testing.assert_array_equal(got["consistency"], s["consistency"])


def test_bad_training_input_names_the_key_and_the_valid_values():
    with pytest.raises(ConfigError, match=r"motions\[1\]: unknown training motion 'walk'") as e:
        TrainingSpec(motions=("task", "walk"))
    assert all(m in str(e.value) for m in TRAINING_MOTIONS)
    assert isinstance(e.value, FdiError) and isinstance(e.value, ValueError)
    with pytest.raises(ConfigError, match=r"runs: must be an integer >= 1 .*got 0"):
        TrainingSpec(runs=0)
    with pytest.raises(ConfigError, match="lists a motion twice"):
        TrainingSpec(motions=("task", "task"))
    with pytest.raises(ConfigError, match="rate factor"):
        TrainingSpec(speed=1.0)
    with pytest.raises(ConfigError, match=r"seed: must be an integer >= 0, got -1"):
        TrainingSpec(seed=-1)
    with pytest.raises(ConfigError, match="calibration_motions: unknown value 'all'"):
        DiagnosisSpec(calibration_motions="all")
    with pytest.raises(ConfigError, match="at least one fault-free run"):
        fit_normalisation([], [], dt=DT, kdt=KDT)
    # the TOML reader names the whole key path
    table = to_dict(DiagnosisSpec())
    table["training"] = {"motions": ["task", "jog"]}
    with pytest.raises(ConfigError, match=r"training.*motions\[1\].*'jog'"):
        from_dict(DiagnosisSpec, table)


def test_training_motions_are_derived_from_the_task():
    s = fdi.Scenario.load("arm2dof-nominal")
    motions = training_motions(s, RobotCache())
    assert list(motions) == list(TRAINING_MOTIONS)
    assert motions["task"].scenario is s
    omega = float(s.trajectory.omega or 0.0)
    assert motions["speed"].scenario.trajectory.omega == pytest.approx(1.2 * omega)
    rest = motions["rest_to_rest"].scenario.trajectory
    assert rest.timing is TimingKind.SCURVE and rest.center == s.trajectory.center
    assert rest.a_max == pytest.approx(rest.v_max / 0.25)
    plan = motions["excitation"].plan
    assert plan is not None and plan.q.shape == (s.n_steps, 2)


def test_fitted_file_keeps_the_fitted_normalisation(tmp_path):
    norm = NormalisationSpec("motion", (1.25, 0.5), (2.0, 0.75))
    f = Fitted("0123456789abcdef", {"a": 1}, True, intensity=0.001, normalisation=norm)
    back = load_fitted(f.save(tmp_path / "fit.json"))
    assert back.normalisation == norm
    assert load_fitted(Fitted("0", {}, False).save(tmp_path / "none.json")).normalisation is None
    data = f.to_dict()
    data["normalisation"] = {"kind": "motion", "velocity": [-1.0]}
    with pytest.raises(ConfigError, match=r"normalisation.velocity\[0\]"):
        Fitted.from_dict(data, source="x.json")


@pytest.mark.slow
def test_fit_on_training_motions_round_trips_and_runs(tmp_path):
    s = fdi.Scenario.load("arm2dof-nominal")
    spec = dataclasses.replace(
        s.diagnosis,
        model="nominal",
        # the normalisation alone: the adaptation's hold follows the alarms, which differ
        # between copies run before and after the coefficients are known
        adaptation=AdaptationSpec(),
        rebase=RebaseSpec(),
        normalisation=NormalisationSpec("motion"),
        calibration_motions="training",
        training=TrainingSpec(motions=("task", "rest_to_rest"), runs=2),
    )
    s = s.replace(name="train-test", duration=1.5, diagnosis=spec)
    fitted = fdi.fit(s, cache=False)
    norm = fitted.normalisation
    assert norm is not None and not norm.to_fit and len(norm.velocity) == 2
    prov = fitted.provenance
    assert list(prov["normalisation"]["motions"]) == ["task", "rest_to_rest"]
    assert prov["calibration"]["calibration_motions"] == "training"
    for cal in fitted.calibration.detectors.values():
        assert cal.data.n_runs == 4 and "2 of task, 2 of rest_to_rest" in cal.data.source
    # the set records the coefficients it was calibrated with (a campaign hands them on)
    recorded = fitted.calibration.context["diagnosis"]["normalisation"]
    assert recorded["velocity"] == list(norm.velocity)
    back = load_fitted(fitted.save(tmp_path / "fit.json"))
    assert back.normalisation == norm
    run = fdi.simulate(s, fitted=back)
    assert run.metadata["fit"]["fingerprint"] == fitted.fingerprint
    same = fdi.simulate(s.replace(diagnosis=dataclasses.replace(spec, normalisation=norm)))
    np.testing.assert_array_equal(run.residual, same.residual)
    # the seed is not in the training copies' seeds: another seed, the same coefficients
    other = fdi.fit(s.replace(seed=s.seed + 1), cache=False)
    assert other.normalisation == norm


def test_training_seeds_follow_the_record_but_not_calibration_motions_or_seed(tmp_path):
    s = fdi.Scenario.load("arm2dof-nominal")
    on = dataclasses.replace(s.diagnosis, normalisation=NormalisationSpec("motion"))
    task = fit_record(s.replace(diagnosis=dataclasses.replace(on, calibration_motions="task")))
    train = fit_record(s.replace(diagnosis=dataclasses.replace(on, calibration_motions="training")))
    assert fit_fingerprint(task) != fit_fingerprint(train)  # two fits ...
    assert training_fingerprint(task) == training_fingerprint(train)  # ... on the same runs
    assert on.calibrates_on_training  # "auto" with a normalisation left to the fit
    assert not dataclasses.replace(on, calibration_motions="task").calibrates_on_training
    assert not DiagnosisSpec().calibrates_on_training
    assert training_fingerprint(fit_record(s.replace(seed=99, diagnosis=on))) == (
        training_fingerprint(task)
    )
    saved = tmp_path / "calibration.toml"
    saved.write_text("# a saved set\n")
    named = fit_record(s.replace(diagnosis=dataclasses.replace(on, calibration=str(saved))))
    assert "calibration_file" in named and training_fingerprint(named) == training_fingerprint(task)
    other = fit_record(s.replace(diagnosis=dataclasses.replace(on, momentum_gain=50.0)))
    assert training_fingerprint(other) != training_fingerprint(task)
    a, b = training_seeds("00ff", "task", 3), training_seeds("00ff", "speed", 3)
    assert len(set(a) | set(b)) == 6
    # another draw: other seeds; draw 0 is the fit's own
    want = np.random.SeedSequence([0xFF, 0x7EA1, 0]).generate_state(3)
    np.testing.assert_array_equal(training_seeds("00ff", "task", 3, 0), want)
    assert not set(training_seeds("00ff", "task", 3, 2)) & set(a)
    drawn = dataclasses.replace(on, training=TrainingSpec(seed=2))
    assert training_fingerprint(fit_record(s.replace(diagnosis=drawn))) != (
        training_fingerprint(task)
    )


def test_training_copies_in_one_batch_match_one_batch_per_motion():
    # the motions' copies run in one lockstep batch; each row's outputs are those of a
    # batch of its motion alone (the oracle below), bit for bit, with the same seeds
    from fdi.sim.execute import run_group
    from fdi.sim.prepare import prepare
    from fdi.sim.training import training_outputs

    s = fdi.Scenario.load("arm2dof-nominal")
    spec = dataclasses.replace(
        s.diagnosis,
        model="nominal",
        normalisation=NormalisationSpec("motion"),
        training=TrainingSpec(motions=("task", "rest_to_rest", "excitation"), runs=2),
    )
    s = s.replace(name="batch-test", duration=0.6, diagnosis=spec)
    robots = RobotCache()
    observers = Fitted("0" * 16, {}, True, intensity=1e-3)
    got = training_outputs(s, robots, observers, "00ff")
    assert [tr.motion.name for tr in got] == ["task", "rest_to_rest", "excitation"]
    diag = dataclasses.replace(
        spec, enabled=True, calibration="", normalisation=NormalisationSpec()
    )
    for tr in got:
        seeds = training_seeds("00ff", tr.motion.name, 2)
        assert tr.seeds == tuple(int(x) for x in seeds) and tr.ok == 2
        base = tr.motion.scenario.pin_arm().replace(faults=(), disturbances=(), diagnosis=diag)
        rows = [base.replace(name=f"alone-{i}", seed=int(x)) for i, x in enumerate(seeds)]
        prepared = prepare(rows, robots, fits=lambda _: observers)
        for p in prepared:
            p.plan = tr.motion.plan if tr.motion.plan is not None else p.plan
        alone = run_group(prepared, robots)
        assert alone.diagnosis is not None
        assert set(tr.series) == {*alone.diagnosis.outputs, "v_meas"}
        for name, a in alone.diagnosis.outputs.items():
            np.testing.assert_array_equal(tr.series[name], a, err_msg=name)
        np.testing.assert_array_equal(tr.series["v_meas"], alone.series["v_meas"])
