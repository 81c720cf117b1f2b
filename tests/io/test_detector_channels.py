"""Self-sufficient run logs: every watched residual and every detector's statistic, per joint."""

from __future__ import annotations

import numpy as np
import pytest

import fdi
from fdi.detect.events import alarm_onsets
from fdi.io.reader import McapLog
from fdi.records import DIAGNOSIS_CHANNELS, Run


@pytest.fixture(scope="module")
def logged(tmp_path_factory: pytest.TempPathFactory) -> tuple[Run, Run]:
    base = fdi.Scenario.load("arm2dof-nominal").replace(duration=2.0)
    faults = tuple(
        fdi.parse_fault(s)
        for s in ("actuator_bias:joint=2,t=0.8,size=5", "sensor_drift:joint=1,t=1.2,size=2")
    )
    run = fdi.simulate(base.replace(name="faulty", faults=faults))
    path = fdi.write_run(run, tmp_path_factory.mktemp("logs"))
    return run, fdi.load_run(path)


def test_the_consistency_residual_is_logged_and_read_back_bit_for_bit(logged) -> None:
    run, back = logged
    assert run.consistency.shape == (2000, 2)
    # c = (y_q[k] - y_q[k-1]) / dt - y_v[k], as the semi-implicit Euler plant integrates
    assert run.metadata["integrator"] == "semi_implicit_euler"
    dt = run.metadata["dt"]
    c = (run.q_meas[1:] - run.q_meas[:-1]) / dt - run.v_meas[1:]
    np.testing.assert_allclose(run.consistency[1:], c, rtol=1e-9, atol=1e-9)
    np.testing.assert_array_equal(back.consistency, run.consistency)


def test_every_detector_logs_its_statistic_and_threshold_per_watched_output(logged) -> None:
    run, back = logged
    settings = run.metadata["diagnosis"]["detectors"]
    assert back.detectors == run.detectors == tuple(settings)
    log = McapLog(back.path)
    for name, s in settings.items():
        # /detector/cusum.consistency[0] against /detector/cusum/threshold.consistency[0]
        channel = log.channels[f"/detector/{name}"]
        limit = log.channels[f"/detector/{name}/threshold"]
        assert channel.message.field_names == limit.message.field_names == tuple(s["watches"])
        assert (channel.message_count, limit.message_count) == (2000, 2)
        stat, thr = back.statistic(name), back.threshold(name)
        np.testing.assert_array_equal(stat, run.statistic(name))
        assert stat.shape == thr.shape == (2000, len(s["threshold"]))
        np.testing.assert_array_equal(thr, np.broadcast_to(s["threshold"], thr.shape))
        k0 = run.metadata["diagnosis"]["warmup_steps"]
        assert np.isnan(stat[:k0]).all() and np.isfinite(stat[k0:]).all()
    # the CUSUM resets at each alarm: its alarms are statistic > threshold, and their
    # onsets (50 ms apart) are the logged events
    stat, thr = back.statistic("cusum"), back.threshold("cusum")
    t = back.t
    onsets = alarm_onsets(np.nan_to_num(stat) > thr, t, min_separation=0.05)
    labels = back.channels("cusum")
    got = sorted((t[k], labels[j]) for k, j in zip(*np.nonzero(onsets), strict=True))
    want = sorted((e.time, e.channel) for e in back.events if e.detector == "cusum")
    assert got == want and want


def test_the_detectors_follow_the_runs_settings_whatever_the_channel_order(
    logged, monkeypatch
) -> None:
    run, back = logged
    settings = tuple(run.metadata["diagnosis"]["detectors"])
    # plugins registered and removed re-order the channel table; the runs' order stays
    reversed_table = dict(reversed(list(DIAGNOSIS_CHANNELS.items())))
    monkeypatch.setattr("fdi.records.DIAGNOSIS_CHANNELS", reversed_table)
    assert run.detectors == back.detectors == settings
    assert len(settings) > 1 and settings != tuple(reversed(settings))


def test_each_diagnosis_channel_is_in_chunks_of_its_own(logged) -> None:
    _, back = logged
    log = McapLog(back.path)
    ids = {log.channels[t].id: t for t in DIAGNOSIS_CHANNELS if t in log.channels}
    assert "/residual/consistency" in ids.values() and "/detector/glr" in ids.values()
    for ci in log.chunk_indexes:
        mine = set(ci.message_index_offsets) & set(ids)
        if mine:
            assert set(ci.message_index_offsets) == mine and len(mine) == 1
    # so reading one decompresses only its own chunks
    data = log.read(["/detector/glr"])
    np.testing.assert_array_equal(data["/detector/glr"].fields["residual"], back.glr_residual)


def test_a_log_without_the_new_channels_still_reads(tmp_path, logged) -> None:
    run, _ = logged
    old = Run(**{**run.__dict__, "consistency": None, "observed": {}})
    back = fdi.load_run(fdi.write_run(old, tmp_path / "old.mcap"))
    assert back.consistency is None and back.detectors == ()
    np.testing.assert_array_equal(back.residual, run.residual)
    with pytest.raises(KeyError, match="no statistic of detector 'cusum'"):
        back.statistic("cusum")
