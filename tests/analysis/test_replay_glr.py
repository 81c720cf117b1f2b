"""The GLR's offline pass, which replays run, equals its online loop where alarms are dense.

The compiled pass (:func:`fdi.detect._glr_run.glr_run`, what :func:`fdi.analysis.replay.replay`
runs) equals the numpy pass bit for bit, state after the pass included.
"""

from __future__ import annotations

import numpy as np
import pytest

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
