"""Effort guard rails: time at the effort limit and chatter there (fdi.analysis.effort)."""

from __future__ import annotations

import dataclasses
import math
import warnings

import numpy as np
import pytest

import fdi
from fdi.analysis.effort import EffortSettings, effort_guard, effort_warning
from fdi.control.factory import ControllerKind
from fdi.errors import ConfigError


def test_alternating_limits_chatter_at_one_per_period() -> None:
    # τ[k] = ±τ_max alternating: every step at the limit, a sign change on every one of
    # the n - 1 steps, so chatter = (n - 1) / ((n - 1) dt) = 1 / dt
    n, dt = 500, 1e-3
    tau = np.zeros((n, 2))
    tau[:, 0] = 87.0 * (-1.0) ** np.arange(n)
    tau[:, 1] = 5.0  # constant, far from its limit
    g = effort_guard(tau, [87.0, 12.0], dt)
    assert g["saturation_share"] == [1.0, 0.0]
    assert g["chatter_hz"][0] == pytest.approx(1.0 / dt)
    assert g["chatter_hz"][1] == 0.0
    assert g["joint_status"] == ["chattering", "ok"]
    assert g["status"] == "chattering"


def test_hand_made_series_closed_form() -> None:
    # 1001 samples at 1 kHz (1 s between the first and last): 30 steps at +τ_max,
    # 10 of them inside the 2 % band from below (0.985 τ_max), then 3 sign flips at the
    # limit (steps 40..43 alternate -, +, -, + at τ_max), the rest 0.5 τ_max and a
    # sign change far from the limit (steps 500/501: +0.5 -> -0.5 τ_max).
    n, dt, lim = 1001, 1e-3, 10.0
    x = np.full(n, 0.5 * lim)
    x[100:120] = lim
    x[120:130] = 0.985 * lim  # |τ| >= 0.98 τ_max: at the limit
    x[130:140] = 0.97 * lim  # below the band: not at the limit
    x[40:44] = [-lim, lim, -lim, lim]
    x[501:] = -0.5 * lim
    g = effort_guard(x[:, None], [lim], dt)
    at = 20 + 10 + 4
    assert g["saturation_share"][0] == pytest.approx(at / n)
    # flips next to the limit: 39->40 (+0.5 -> -1), 40->41, 41->42, 42->43; 43->44 is
    # +1 -> +0.5 (no sign change); 500->501 is far from the limit
    assert g["chatter_hz"][0] == pytest.approx(4 / ((n - 1) * dt))
    assert g["joint_status"] == ["saturated"]  # 3.4 % > 1 %, 4 /s <= 5 /s
    loose = effort_guard(x[:, None], [lim], dt, settings=EffortSettings(saturation_share_max=0.05))
    assert loose["status"] == "ok"
    strict = effort_guard(x[:, None], [lim], dt, settings=EffortSettings(chatter_max_hz=3.0))
    assert strict["status"] == "chattering"


def test_joint_without_limit_is_not_judged() -> None:
    g = effort_guard(np.full((10, 2), 1e6), [math.inf, 1.0], 1e-3)
    assert g["saturation_share"] == [None, 1.0]
    assert g["joint_status"] == ["ok", "saturated"]


def test_warning_names_joint_and_levels() -> None:
    tau = np.zeros((100, 2))
    tau[:, 1] = 12.0
    g = effort_guard(tau, [87.0, 12.0], 1e-3)
    text = effort_warning(g, run="r", joint_names=("shoulder", "elbow"))
    assert text is not None
    assert "run 'r' is saturated" in text
    assert "joint elbow saturated: 100.0 % of steps" in text
    assert "more than 1 % of steps within 2 % of the limit" in text
    assert effort_warning(effort_guard(np.zeros((5, 2)), [1.0, 1.0], 1e-3), run="r") is None


def test_bad_input_is_refused() -> None:
    with pytest.raises(ConfigError, match=r"expected \(n, 2\)"):
        effort_guard(np.zeros((5, 3)), [1.0, 1.0], 1e-3)
    with pytest.raises(ConfigError, match="dt"):
        effort_guard(np.zeros((5, 2)), [1.0, 1.0], 0.0)
    with pytest.raises(ConfigError, match="near"):
        EffortSettings(near=1.0)


def _arm2dof_pid(kd: tuple[float, float]) -> fdi.Scenario:
    sc = fdi.Scenario.load("arm2dof-ideal")
    # the shipped arm2dof preset's Kp, Ki (control/gains/arm2dof.toml) with the given Kd
    c = dataclasses.replace(
        sc.controller,
        kind=ControllerKind.PID,
        kp=(2862.0, 406.404),
        ki=(22504.2, 6773.39),
        kd=kd,
    )
    return sc.replace(duration=0.5, controller=c)


def test_unstable_gains_are_flagged_and_good_ones_ok() -> None:
    # elbow Kd = 300 N·m·s/rad: Kd dt / m_22 >= 300e-3 / 0.0542 = 5.5 > 2, so the discrete
    # derivative loop is unstable and only the effort clip holds it
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        bad = fdi.simulate(_arm2dof_pid((121.326, 300.0)))
    assert bad.status == "chattering"
    effort = bad.metrics["effort"]
    assert effort["joint_status"] == ["ok", "chattering"]
    assert effort["saturation_share"][1] > 0.5
    assert effort["chatter_hz"][1] > 500.0
    assert bad.metrics["status"] == "chattering"
    texts = [str(w.message) for w in caught if issubclass(w.category, RuntimeWarning)]
    assert any("joint elbow chattering" in t for t in texts), texts
    # fdi run's table shows the same figures
    from fdi.analysis import compare, format_table

    lines = format_table(compare({"bad": bad})).splitlines()
    share = next(x for x in lines if x.startswith("elbow at effort limit (%)"))
    assert float(share.split()[-1]) == pytest.approx(100 * effort["saturation_share"][1], abs=0.05)
    flips = next(x for x in lines if x.startswith("elbow sign changes at limit (1/s)"))
    assert float(flips.split()[-1]) == pytest.approx(effort["chatter_hz"][1], abs=0.5)
    with warnings.catch_warnings():
        warnings.simplefilter("error", RuntimeWarning)
        good = fdi.simulate(_arm2dof_pid((121.326, 8.12807)))
    assert good.status == "ok"
    assert good.metrics["effort"]["saturation_share"] == [0.0, 0.0]
    assert good.metrics["effort"]["chatter_hz"] == [0.0, 0.0]


def test_fault_windows_are_not_judged() -> None:
    from fdi.analysis.effort import fault_free_steps
    from fdi.records import Event

    t = np.arange(1000) * 1e-3
    windowed = [
        Event(0.2, "fault_onset", "joint1", 5.0, "actuator_bias:joint=1", channel="actuator_bias"),
        Event(0.3, "fault_end", "joint1", 5.0, "actuator_bias:joint=1", channel="actuator_bias"),
    ]
    keep = fault_free_steps(t, windowed, post_window_s=0.1)
    # out: [0.2, 0.4) s, 200 steps
    assert np.count_nonzero(~keep) == 200
    assert keep[199] and not keep[200] and not keep[399] and keep[400]
    permanent = [Event(0.75, "fault_onset", "joint2", 0.1, "sensor_bias:joint=2")]
    assert np.count_nonzero(fault_free_steps(t, permanent)) == 750
    # a command at its limit only inside the fault's window is not the loop's doing
    tau = np.zeros((1000, 1))
    tau[200:400, 0] = 10.0
    g = effort_guard(tau, [10.0], 1e-3, judged=keep)
    assert g["status"] == "ok" and g["judged_steps"] == 800 and g["saturation_share"] == [0.0]
    assert effort_guard(tau, [10.0], 1e-3)["saturation_share"] == [pytest.approx(0.2)]
