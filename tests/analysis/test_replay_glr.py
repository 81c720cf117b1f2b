"""The GLR's offline pass, which replays run, equals its online loop where alarms are dense.

The compiled pass (:func:`fdi.detect._glr_run.glr_run`, what :func:`fdi.analysis.replay.replay`
runs) equals the numpy pass bit for bit, state after the pass included.
"""

from __future__ import annotations

import numpy as np
import pytest

from fdi.detect import glr
from fdi.detect.events import alarm_onsets
from fdi.detect.glr import Glr, GlrDetector


@pytest.mark.parametrize(
    ("window", "threshold", "reset"),
    [(30, (208.9, 4.9, 12.07, 2.0), True), (7, 1.0, True), (50, 3.0, False)],
)
def test_offline_glr_equals_the_online_loop_with_resets_on_many_channels(
    window: int, threshold: float | tuple[float, ...], reset: bool
) -> None:
    rng = np.random.default_rng(5)
    n, batch, nv = 1500, 40, 4  # 160 channels, each alarming at its own times
    x = rng.standard_normal((n, batch, nv))
    x[n // 2 :, ::3, 1] += 1.5  # a shift on some runs
    x[17, 2, 0] = np.nan
    config = Glr(window=window, threshold=threshold, reset=reset)
    offline = GlrDetector(config)
    trace = offline.run(x)
    online = GlrDetector(config)
    online.reset(batch, nv)
    alarms = np.zeros(x.shape, dtype=bool)
    stat = np.empty(x.shape)
    for k in range(n):
        alarms[k] = online.update(x[k], k * 1e-3)
        stat[k] = online.statistic
    assert alarms.sum() > 500  # dense: most chunks of the pass hold a reset
    np.testing.assert_array_equal(trace.alarms, alarms)
    np.testing.assert_array_equal(trace.statistic, stat)  # bit for bit
    # and the offline pass leaves the state the online loop has
    more = rng.standard_normal((60, batch, nv))
    for k in range(60):
        np.testing.assert_array_equal(offline.update(more[k], 2.0), online.update(more[k], 2.0))
    np.testing.assert_array_equal(offline.change_size, online.change_size)
    np.testing.assert_array_equal(offline.change_age, online.change_age)


def _pair(config: Glr, x: np.ndarray) -> tuple[GlrDetector, GlrDetector]:
    """The numpy and the compiled detector, each run over ``x``."""
    ref, com = GlrDetector(config), GlrDetector(config)
    assert com.use_compiled() and not ref.compiled
    ref_trace, com_trace = ref.run(x), com.run(x)
    np.testing.assert_array_equal(com_trace.alarms, ref_trace.alarms)
    np.testing.assert_array_equal(com_trace.statistic, ref_trace.statistic)  # bit for bit
    return ref, com


@pytest.mark.parametrize(
    ("window", "threshold", "reset"),
    [(30, (208.9, 4.9, 12.07, 2.0), True), (1, 2.0, True), (50, 3.0, False)],
)
def test_compiled_pass_equals_the_numpy_pass(
    window: int, threshold: float | tuple[float, ...], reset: bool
) -> None:
    rng = np.random.default_rng(6)
    x = rng.standard_normal((2000, 37, 4))  # 148 channels: several blocks of the numpy pass
    x[900:, ::4, 2] += 2.0
    x[rng.random(x.shape) < 0.005] = np.nan  # missing samples count as 0
    ref, com = _pair(Glr(window=window, threshold=threshold, reset=reset), x)
    assert int(np.count_nonzero(ref.run(x).alarms)) > 100
    com.run(x)
    more = rng.standard_normal((40, 37, 4))
    for k in range(40):  # the state after the pass: the next samples agree
        np.testing.assert_array_equal(com.update(more[k], 3.0), ref.update(more[k], 3.0))
        np.testing.assert_array_equal(com.statistic, ref.statistic)
    np.testing.assert_array_equal(com.change_size, ref.change_size)


def test_compiled_pass_propagates_an_overflow_as_the_numpy_pass_does() -> None:
    x = np.random.default_rng(7).standard_normal((300, 2, 3))
    x[100:102, 0, 1] = 1e308  # C_k overflows to inf: S_n = inf - inf is NaN for L samples
    x[200:230, 1, 2] = 1.7e308
    for reset in (True, False):
        with np.errstate(over="ignore", invalid="ignore"):
            ref = GlrDetector(Glr(window=5, threshold=3.0, reset=reset))
            com = GlrDetector(Glr(window=5, threshold=3.0, reset=reset))
            com.use_compiled()
            a, b = ref.run(x), com.run(x)
        assert np.isinf(a.statistic).any()
        np.testing.assert_array_equal(b.statistic, a.statistic)  # NaN where NaN
        np.testing.assert_array_equal(b.alarms, a.alarms)


def _reference_onsets(
    config: Glr, runs: list[np.ndarray], start: int, t: np.ndarray, sep: float
) -> tuple[np.ndarray, ...]:
    """Onsets of the numpy pass over the NaN-padded runs, as alarm_onsets finds them."""
    n, c = max(len(r) for r in runs), runs[0].shape[1]
    x = np.full((n, len(runs), c), np.nan)
    for b, r in enumerate(runs):
        x[: len(r), b] = r
    with np.errstate(over="ignore", invalid="ignore"):
        trace = GlrDetector(config).run(x[start:], t)
    found = []
    for b, r in enumerate(runs):
        end = max(0, len(r) - start)
        ks, js = np.nonzero(alarm_onsets(trace.alarms[:end, b], t[:end], min_separation=sep))
        found += [(b, k, j, trace.statistic[k, b, j]) for k, j in zip(ks, js, strict=True)]
    cols = list(zip(*found, strict=True)) if found else [(), (), (), ()]
    return tuple(np.array(col) for col in cols)


@pytest.mark.parametrize(
    ("window", "threshold", "reset", "sep"),
    [
        (30, (208.9, 4.9, 12.07, 2.0), True, 50 / 1024),
        (7, 1.0, True, 0.0),  # dense: more onsets than the kernel's first allocation
        (50, 3.0, False, 4 / 1024),
        (1, 2.0, True, 2 / 1024),
    ],
)
def test_compiled_onsets_equal_the_onsets_of_the_numpy_pass(
    window: int, threshold: float | tuple[float, ...], reset: bool, sep: float
) -> None:
    rng = np.random.default_rng(8)
    start, c = 40, 4
    # 37 runs of various lengths (two end within the warm-up): groups of ONSET_LANES
    # channels and a partial last group, runs ending inside a group
    lengths = rng.integers(600, 1500, size=37)
    lengths[[3, 20]] = (start - 5, start)
    runs = [rng.standard_normal((int(m), c)) for m in lengths]
    for r in runs[::4]:
        r[len(r) // 2 :, 2] += 2.0  # a shift: bursts of alarms
    for r in runs[1::5]:
        r[rng.random(r.shape) < 0.01] = np.nan  # missing samples count as 0
    runs[7][300:302, 1] = 1e308  # C_k overflows: NaN statistics for L samples
    runs[9][200:230, 3] = 1.7e308
    # a period of 2^-10 s: gaps of exactly min_separation occur (an onset at >=)
    t = (start + np.arange(int(lengths.max()) - start)) / 1024
    config = Glr(window=window, threshold=threshold, reset=reset)
    det = GlrDetector(config)
    assert det.use_compiled()
    with np.errstate(over="ignore", invalid="ignore"):
        got = det.onsets_compiled(runs, t, start=start, min_separation=sep)
    run, sample, channel, stat = _reference_onsets(config, runs, start, t, sep)
    assert run.size > 50
    if threshold == 1.0:  # the pass ran again with room for every onset
        assert run.size > max(glr._ONSETS, glr._ONSETS_PER_CHANNEL * len(runs) * c)
    np.testing.assert_array_equal(got.run, run)
    np.testing.assert_array_equal(got.sample, sample)
    np.testing.assert_array_equal(got.channel, channel)
    np.testing.assert_array_equal(got.statistic, stat)  # bit for bit


def test_compiled_onsets_reject_runs_of_other_channels() -> None:
    det = GlrDetector(Glr(window=5, threshold=3.0))
    t = np.arange(100) * 1e-3
    with pytest.raises(ValueError, match=r"run 1 must be shaped \(n, 4\)"):
        det.onsets_compiled([np.zeros((100, 4)), np.zeros((100, 3))], t)
    with pytest.raises(ValueError, match="t must have at least 120 samples"):
        det.onsets_compiled([np.zeros((120, 4))], t)
    with pytest.raises(ValueError, match="start must be a sample index >= 0, got -1"):
        det.onsets_compiled([np.zeros((100, 4))], t, start=-1)
    with pytest.raises(ValueError, match="min_separation must be >= 0 s, got nan"):
        det.onsets_compiled([np.zeros((100, 4))], t, min_separation=float("nan"))
