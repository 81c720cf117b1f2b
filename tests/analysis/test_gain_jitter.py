"""Gain jitter away from the disturbances, and the variants table."""

from __future__ import annotations

import numpy as np
from factories import make_run

from fdi.analysis import compare
from fdi.analysis.gain_jitter import away_mask, format_variants, gain_jitter, jitter_rows
from fdi.records import Event

DT = 1e-3


def _run(name: str, gains: np.ndarray) -> object:
    t = np.arange(gains.shape[0]) * DT
    events = [
        Event(0.3, "disturbance_onset", None, -10.0, "actuator", channel="actuator"),
        Event(0.33, "disturbance_end", None, 0.0, "actuator", channel="actuator"),
    ]
    return make_run(t, name=name, gains=gains, events=events)


def test_jitter_is_the_std_of_the_step_change_away_from_the_disturbances() -> None:
    n = 1000
    rng = np.random.default_rng(3)
    gains = np.ones((n, 2, 3))
    noise = rng.standard_normal(n) * 0.01
    gains[:, 0, 0] += noise  # Kp of joint 1 jitters
    gains[300:530, 1, 1] += np.linspace(0.0, 5.0, 230)  # Ki of joint 2 adapts, in the window
    gains[300:530, 1, 2] += rng.standard_normal(230)  # Kd of joint 2 jumps, in the window only
    run = _run("r", gains)
    away = away_mask(run)
    # after the 0.1 s transient, outside [0.3, 0.33 + 0.2] s
    assert away.sum() == (300 - 100) + (n - 531)
    jit = gain_jitter(run)
    both = away[1:] & away[:-1]
    np.testing.assert_allclose(jit[0, 0], np.diff(noise)[both].std(), rtol=1e-12)
    # the ramp ends at 0.529 s, inside the window (+0.2 s): its steps are not counted
    np.testing.assert_allclose(jit[1], [0.0, 0.0, 0.0], atol=1e-12)
    np.testing.assert_allclose(jit[0, 1:], 0.0, atol=0)


def test_the_variants_table_has_a_line_per_run_and_the_jitter_columns() -> None:
    rng = np.random.default_rng(4)
    fuzzy = np.ones((600, 2, 3)) + rng.standard_normal((600, 2, 3)) * 0.1
    runs = {"fuzzy": _run("fuzzy", fuzzy), "pid": _run("pid", np.ones((600, 2, 3)))}
    rows = compare(runs) + jitter_rows(runs)
    text = format_variants(rows, baseline="pid")
    lines = text.splitlines()
    assert lines[0].split()[:4] == ["run", "RMSE", "mm", "RMSE"] and "joint2 Kd jit" in lines[0]
    assert lines[2].startswith("fuzzy ") and lines[3].startswith("pid ")
    assert lines[3].split()[-7:-1] == ["0.0000"] * 6  # the fixed gains do not move
