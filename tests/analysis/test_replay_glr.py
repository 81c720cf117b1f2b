"""The GLR's offline pass, which replays run, equals its online loop where alarms are dense."""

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
