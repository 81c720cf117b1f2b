"""Offline replay of the detectors on logged residuals equals the online alarms bit for bit.

On ``arm2dof-nominal`` as shipped (friction adaptation, motion normalisation, re-basing):
the replay equals the online events up to a run's first re-base, where the online
detectors restart and the replay does not (:mod:`fdi.analysis.replay`).
"""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
from toy_plugins import registered

import fdi
from fdi.analysis.replay import online_detections, replay, replay_input
from fdi.detect import DETECTORS
from fdi.errors import ConfigError, LogFormatError
from fdi.records import Run

SHIPPED = ("threshold", "cusum", "glr", "chi2")


def _before_rebase(run: Run, events) -> list:
    """``events`` before the run's first ``rebase`` event."""
    first = min((e.time for e in run.events if e.kind == "rebase"), default=np.inf)
    return [e for e in events if e.time < first]


def _scenarios() -> list[fdi.Scenario]:
    base = fdi.Scenario.load("arm2dof-nominal").replace(duration=1.5)
    faults = (
        fdi.parse_fault("actuator_bias:joint=2,t=0.6,size=5"),
        fdi.parse_fault("sensor_drift:joint=1,t=1.0,duration=0.3,size=2"),
    )
    return [
        base.replace(name="faulty", faults=faults),
        base.replace(name="free", seed=11),
        base.replace(name="bias", seed=12, faults=faults[:1]),
    ]


@pytest.fixture(scope="module")
def logs(tmp_path_factory: pytest.TempPathFactory) -> list[Run]:
    folder = tmp_path_factory.mktemp("replay")
    runs = fdi.simulate(_scenarios(), log_dir=folder)
    return [fdi.load_run(r.path) for r in runs]


def test_every_shipped_detector_is_in_the_runs(logs) -> None:
    assert set(SHIPPED) <= set(DETECTORS.names())
    # each once, in any order: the order of the log's channels is the order in which this
    # process first declared them, which earlier runs of other detectors can change
    for run in logs:
        assert sorted(run.detectors) == sorted(SHIPPED)
        assert sorted(run.metadata["diagnosis"]["detectors"]) == sorted(SHIPPED)


@pytest.mark.parametrize("detector", SHIPPED)
def test_replay_at_the_calibrated_threshold_gives_the_online_events(logs, detector) -> None:
    r = replay(logs, detector)
    for b, run in enumerate(logs):
        online = _before_rebase(run, online_detections(run, detector))
        # same times, joints, statistics and messages: bit for bit, up to the re-base
        assert _before_rebase(run, r.run_events(0, b)) == online
    assert any(online_detections(run, detector) for run in logs)
    np.testing.assert_array_equal(r.factors, [1.0])
    np.testing.assert_array_equal(
        r.thresholds[0, 0], logs[0].metadata["diagnosis"]["detectors"][detector]["threshold"]
    )


@pytest.mark.parametrize("detector", SHIPPED)
def test_a_sweep_scales_the_threshold_and_fewer_alarms_come_at_higher_ones(logs, detector) -> None:
    factors = [0.5, 1.0, 2.0, 4.0]
    r = replay(logs, detector, factors=factors)
    h = np.asarray(logs[0].metadata["diagnosis"]["detectors"][detector]["threshold"])
    np.testing.assert_allclose(r.thresholds[:, 0], np.outer(factors, h), rtol=1e-12)
    first = r.first_alarm()
    assert first.shape == (4, 3)
    # a higher threshold alarms no earlier (NaN: never)
    for b in range(3):
        times = [x if np.isfinite(x) else np.inf for x in first[:, b]]
        assert times == sorted(times)
    # factor 1 of the sweep is the single replay at the calibrated threshold
    assert r.events[1] == replay(logs, detector).events[0]
    # and an absolute value equal to the calibrated one gives the same events
    if np.all(h == h[0]):
        assert replay(logs, detector, thresholds=[h[0]]).events[0] == r.events[1]


def test_runs_of_different_lengths_replay_together(logs) -> None:
    short = dataclasses.replace(logs[0], name="short")
    n = 1100
    for name in ("t", "residual", "consistency", "nis"):
        setattr(short, name, getattr(logs[0], name)[:n])
    r = replay([logs[0], short], "cusum")
    assert r.events[0][1] == tuple(e for e in r.events[0][0] if e.time < n * 1e-3)
    # watched after the warm-up: the adaptation's settle of 1 s (1000 steps), not 5 / K
    warm = logs[0].metadata["diagnosis"]["warmup_steps"]
    assert warm == 1000
    np.testing.assert_allclose(r.hours, [(1500 - warm) / 3.6e6, (1100 - warm) / 3.6e6])


def test_replay_refuses_what_it_cannot_do(logs) -> None:
    with pytest.raises(ConfigError, match="not both"):
        replay(logs, "cusum", factors=[1.0], thresholds=[3.0])
    with pytest.raises(ConfigError, match="finite and > 0"):
        replay(logs, "cusum", factors=[0.0])
    old = dataclasses.replace(logs[0], metadata={})
    with pytest.raises(LogFormatError, match="records no calibration of detector 'cusum'"):
        replay_input(old, "cusum")


def test_the_toy_detector_replays_as_it_ran(tmp_path) -> None:
    with registered():
        base = fdi.Scenario.load("arm2dof-nominal").replace(duration=1.0)
        # a fault at 0.5 s of a 1 s run: the plain residual (the shipped adaptation's
        # detectors watch from 1 s on)
        diag = dataclasses.replace(
            base.diagnosis.plain(),
            observers=(*base.diagnosis.observers, "lowpass"),
            detectors=("cusum", {"kind": "peak", "quantile": 0.999}),
            calibration_runs=2,
        )
        fault = fdi.parse_fault("actuator_bias:joint=2,t=0.5,size=10")
        run = fdi.simulate(base.replace(diagnosis=diag, faults=(fault,)), log_dir=tmp_path)
        back = fdi.load_run(run.path)
        online = online_detections(back, "peak")
        assert online and replay([back], "peak").run_events(0, 0) == online
        assert back.statistic("peak").shape == (1000, 2)


@pytest.mark.parametrize("detector", ["glr", "cusum"])
def test_the_compiled_replay_equals_the_reference_replay(logs, detector) -> None:
    """48 runs of 4,000 samples drawn from the calibrated noise, a 1-sigma shift on every 4th."""
    template = replay_input(logs[1], detector)
    noise = template.calibration.noise
    offset, scale = np.asarray(noise.offset), np.asarray(noise.scale)
    rng = np.random.default_rng(3)
    inputs = []
    for b in range(48):
        z = rng.standard_normal((4000, template.x.shape[1]))
        z[2000:] += 1.0 if b % 4 == 0 else 0.0
        inputs.append(dataclasses.replace(template, run=f"r{b}", x=offset + scale * z))
    com = replay(inputs, detector, factors=[0.7, 1.0, 2.0])
    ref = replay(inputs, detector, factors=[0.7, 1.0, 2.0], compiled=False)
    assert com.counts()[0, ::4].min() > 0  # at 0.7 times the threshold every shifted run alarms
    np.testing.assert_array_equal(com.counts(), ref.counts())
    assert com.events == ref.events  # times, statistics, channels
    np.testing.assert_array_equal(com.thresholds, ref.thresholds)


@pytest.mark.parametrize("compiled", [True, False])
@pytest.mark.parametrize("detector", ["glr", "cusum"])
def test_runs_ending_within_the_warm_up_replay_to_no_events(logs, detector, compiled) -> None:
    template = replay_input(logs[1], detector)
    short = dataclasses.replace(template, run="short", x=template.x[: template.warmup - 10])
    r = replay([short, short], detector, factors=[1.0, 2.0], compiled=compiled)
    assert r.events == (((), ()), ((), ()))
    np.testing.assert_array_equal(r.hours, [0.0, 0.0])
    h = np.asarray(logs[1].metadata["diagnosis"]["detectors"][detector]["threshold"])
    np.testing.assert_allclose(r.thresholds[:, 0], np.outer([1.0, 2.0], h), rtol=1e-12)
