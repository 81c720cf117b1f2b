from __future__ import annotations

import json
import math

import numpy as np
import pytest
from factories import make_run

from fdi.analysis import (
    MetricSettings,
    build_report,
    compare,
    disturbance_windows,
    format_report,
    format_table,
    injection_point,
    tracking_metrics,
)
from fdi.errors import ConfigError, LogFormatError
from fdi.records import Event, Run

DT = 1e-3


def tracking_run(
    t: np.ndarray,
    ee_err: np.ndarray,
    *,
    q_err: np.ndarray | None = None,
    events: list[Event] | None = None,
    name: str = "run",
) -> Run:
    """A 2-joint run whose Cartesian error is ``ee_err`` ((n,) along x, or (n, 3))."""
    n = t.size
    err = np.zeros((n, 3))
    if ee_err.ndim == 1:
        err[:, 0] = ee_err
    else:
        err[:] = ee_err
    ee_ref = np.stack([0.3 * np.cos(t), np.zeros(n), 0.7 * np.sin(t)], axis=1)
    q_ref = np.stack([np.sin(t), np.cos(t)], axis=1)
    q = q_ref - (np.zeros((n, 2)) if q_err is None else q_err)
    tau = np.stack([np.full(n, 3.0), np.full(n, -4.0)], axis=1)
    return make_run(
        t,
        name=name,
        q=q,
        q_meas=q,
        q_ref=q_ref,
        tau_cmd=tau,
        tau_applied=tau,
        ee_pos=ee_ref - err,
        ee_ref=ee_ref,
        events=list(events or []),
    )


def step(on: float, off: float, point: str = "reference", joint: int = 0) -> list[Event]:
    name = f"joint{joint}" if joint else None
    return [
        Event(on, "disturbance_onset", name, 0.02, point, channel=point),
        Event(off, "disturbance_end", name, 0.0, point, channel=point),
    ]


def grid(duration: float) -> np.ndarray:
    return np.arange(round(duration / DT)) * DT


def test_rmse_of_sinusoid_is_amplitude_over_root_two():
    t = grid(4.0)  # four whole periods of 1 Hz
    a, b = 3e-3, 0.02
    run = tracking_run(
        t,
        a * np.sin(2 * np.pi * t),
        q_err=np.stack([b * np.sin(2 * np.pi * t), 2 * b * np.cos(2 * np.pi * t)], 1),
    )
    m = tracking_metrics(run)
    assert m["rmse_m"] == pytest.approx(a / math.sqrt(2), rel=1e-12)
    assert m["joint_rmse_rad"] == pytest.approx([b / math.sqrt(2), 2 * b / math.sqrt(2)], rel=1e-12)
    assert m["peak_error_m"] == pytest.approx(a, rel=1e-12)
    assert m["peak_time_s"] == pytest.approx(0.25)
    assert m["joint_peak_error_rad"] == pytest.approx([b, 2 * b], rel=1e-12)
    assert m["tau_cmd_rms_nm"] == pytest.approx([3.0, 4.0])
    assert m["tau_cmd_peak_nm"] == pytest.approx([3.0, 4.0])
    assert m["n_steps"] == 4000 and m["dt_s"] == pytest.approx(DT)
    assert m["disturbances"] == []
    # after the transient (t >= 0.1 s) the samples no longer span whole periods
    after = t >= 0.1
    ref = math.sqrt(np.mean((a * np.sin(2 * np.pi * t[after])) ** 2))
    assert m["rmse_after_transient_m"] == pytest.approx(ref, rel=1e-12)


def test_recovery_after_step_and_exponential_decay_matches_closed_form():
    # e = c before; c + A during [on, end); c + A exp(-(t - end)/tau) after.
    # band = 2 rms(c) = 2c, so c + A exp(-r/tau) = 2c  =>  r = tau ln(A / c)
    t = grid(2.0)
    c, a, tau, on, end = 2e-3, 0.05, 0.03, 0.5, 0.6
    e = np.full(t.size, c)
    e[(t >= on - 1e-9) & (t < end - 1e-9)] += a
    after = t >= end - 1e-9
    e[after] += a * np.exp(-(t[after] - end) / tau)
    m = tracking_metrics(tracking_run(t, e, events=step(on, end)))
    (d,) = m["disturbances"]
    assert d["baseline_rms_m"] == pytest.approx(c, rel=1e-12)
    assert d["band_m"] == pytest.approx(2 * c, rel=1e-12)
    assert d["peak_error_m"] == pytest.approx(c + a, rel=1e-12)
    assert d["onset_s"] == on and d["end_s"] == end and d["point"] == "reference"
    assert d["window_end_s"] == pytest.approx(t[-1])  # no later onset; end + 2 s is past the run
    assert d["recovery_s"] == pytest.approx(tau * math.log(a / c), abs=1e-5)  # 96.566 ms


def test_recovery_band_has_an_absolute_floor():
    t = grid(1.0)
    a, tau, end = 0.02, 0.01, 0.4
    e = np.zeros(t.size)
    e[(t >= 0.3 - 1e-9) & (t < end - 1e-9)] = a
    after = t >= end - 1e-9
    e[after] = a * np.exp(-(t[after] - end) / tau)
    (d,) = tracking_metrics(tracking_run(t, e, events=step(0.3, end)))["disturbances"]
    assert d["baseline_rms_m"] == 0.0 and d["band_m"] == 1e-3
    assert d["recovery_s"] == pytest.approx(tau * math.log(a / 1e-3), abs=1e-5)
    s = MetricSettings(band_floor_m=5e-3)
    (d,) = tracking_metrics(tracking_run(t, e, events=step(0.3, end)), settings=s)["disturbances"]
    assert d["recovery_s"] == pytest.approx(tau * math.log(a / 5e-3), abs=1e-5)


def test_short_dip_into_the_band_does_not_count_as_recovery():
    t = grid(1.5)
    end = 1.0
    e = np.zeros(t.size)
    k = int(round(end / DT))
    e[k - 50 : k + 10] = 0.01  # disturbed, then 10 ms still out of band
    e[k + 10 : k + 15] = 0.5e-3  # a 4 ms dip into the 1 mm band (hold is 20 ms)
    e[k + 15 : k + 35] = 0.01
    (d,) = tracking_metrics(tracking_run(t, e, events=step(0.95, end)))["disturbances"]
    # last sample out at end + 34 ms (10 mm), next at 0: the 1 mm crossing is 0.9 ms later
    assert d["recovery_s"] == pytest.approx(0.0349, abs=1e-9)
    (d,) = tracking_metrics(
        tracking_run(t, e, events=step(0.95, end)), settings=MetricSettings(hold_s=0.003)
    )["disturbances"]
    # the dip counts now: 10 mm -> 0.5 mm crosses 1 mm at 9 / 9.5 of the step
    assert d["recovery_s"] == pytest.approx(0.009 + 9 / 9.5 * DT, abs=1e-9)


def test_no_recovery_before_next_onset_or_for_a_permanent_disturbance():
    t = grid(1.0)
    e = np.zeros(t.size)
    e[(t >= 0.2 - 1e-9) & (t < 0.33 - 1e-9)] = 0.01  # stays out 30 ms after the end
    events = step(0.2, 0.3) + step(0.34, 0.4, "actuator", 1)
    events.append(Event(0.6, "disturbance_onset", "joint2", -0.01, "sensor", channel="sensor"))
    m = tracking_metrics(tracking_run(t, e, events=events))
    d1, d2, d3 = m["disturbances"]
    # back in band at 0.33 s, but only 10 ms remain before the next onset (hold 20 ms)
    assert d1["window_end_s"] == pytest.approx(0.34) and d1["recovery_s"] is None
    assert d2["recovery_s"] == 0.0  # never left the band
    assert d2["window_end_s"] == pytest.approx(0.6)
    assert d3["end_s"] is None and d3["recovery_s"] is None
    assert d3["window_end_s"] == pytest.approx(t[-1])
    json.dumps(m, allow_nan=False)


def test_undisturbed_rmse_excludes_disturbance_and_transient():
    t = grid(1.0)
    c = 1e-3
    e = np.full(t.size, c)
    e[t < 0.1 - 1e-9] = 0.05  # initial transient
    e[(t >= 0.5 - 1e-9) & (t < 0.55 - 1e-9)] += 0.02
    m = tracking_metrics(tracking_run(t, e, events=step(0.5, 0.55)))
    assert m["disturbances"][0]["recovery_s"] == 0.0
    assert m["rmse_undisturbed_m"] == pytest.approx(c, rel=1e-12)
    n_after = np.count_nonzero(t >= 0.1 - 1e-9)
    expect = math.sqrt(((n_after - 50) * c**2 + 50 * (c + 0.02) ** 2) / n_after)
    assert m["rmse_after_transient_m"] == pytest.approx(expect, rel=1e-12)
    assert m["peak_error_after_transient_m"] == pytest.approx(c + 0.02)
    assert m["peak_error_m"] == pytest.approx(0.05)


def test_baseline_skips_an_earlier_disturbance():
    t = grid(1.0)
    e = np.full(t.size, 1e-3)
    e[(t >= 0.2 - 1e-9) & (t < 0.25 - 1e-9)] = 0.03
    m = tracking_metrics(tracking_run(t, e, events=step(0.2, 0.25) + step(0.3, 0.32, "sensor", 1)))
    assert m["disturbances"][1]["baseline_rms_m"] == pytest.approx(1e-3, rel=1e-12)
    assert m["disturbances"][1]["band_m"] == pytest.approx(2e-3, rel=1e-12)


def test_cartesian_error_is_the_norm_of_the_vector():
    t = grid(0.5)
    err = np.tile([3e-3, 0.0, 4e-3], (t.size, 1))
    m = tracking_metrics(tracking_run(t, err))
    assert m["rmse_m"] == pytest.approx(5e-3, rel=1e-12)


def test_disturbance_pairing_by_injection_point_and_joint():
    events = [
        Event(0.10, "disturbance_onset", "joint1", -5.0, "Actuator step", channel="actuator"),
        Event(0.12, "disturbance_onset", "joint2", 0.01, "sensor offset", channel="sensor"),
        Event(0.15, "limit_violation", "joint1", 2.0, "joint 1 speed", channel="velocity"),
        Event(0.18, "disturbance_end", "joint2", 0.0, "sensor offset removed", channel="sensor"),
        Event(0.20, "disturbance_end", "joint1", 0.0, "actuator removed", channel="actuator"),
        Event(0.50, "disturbance_end", None, 0.0, "reference removed", channel="reference"),
    ]
    w1, w2 = disturbance_windows(events, t_final=1.0)
    assert (w1.index, w1.point, w1.joint, w1.value, w1.onset, w1.end) == (
        1,
        "actuator",
        "joint1",
        -5.0,
        0.10,
        0.20,
    )
    assert (w2.point, w2.joint, w2.onset, w2.end) == ("sensor", "joint2", 0.12, 0.18)
    assert w1.limit == pytest.approx(1.0) and w2.limit == pytest.approx(1.0)
    # the point is the event's channel, whatever its message says
    assert injection_point(Event(0.0, "disturbance_onset", None, 1.0, "actuator step")) == ""
    assert injection_point(Event(0.0, "disturbance_onset", channel="sensor")) == "sensor"


def test_non_finite_samples_give_none_and_strict_json():
    t = grid(1.0)
    e = np.full(t.size, 1e-3)
    e[800:] = np.nan  # diverged
    run = tracking_run(t, e, events=step(0.85, 0.9))
    run.status = "diverged"
    m = tracking_metrics(run)
    assert m["rmse_m"] is None and m["peak_error_m"] is None and m["peak_time_s"] is None
    assert m["status"] == "diverged"
    assert m["disturbances"][0]["recovery_s"] is None
    assert m["disturbances"][0]["peak_error_m"] is None
    assert m["joint_rmse_rad"] == [0.0, 0.0]
    json.dumps(m, allow_nan=False)


def test_invalid_runs_and_settings_raise_with_the_key():
    t = grid(0.1)
    run = tracking_run(t, np.zeros(t.size))
    run.ee_pos = run.ee_pos[:, :2]
    with pytest.raises(LogFormatError, match=r"run 'run': ee_pos has shape \(100, 2\), expected"):
        tracking_metrics(run)
    run = tracking_run(t, np.zeros(t.size))
    run.t = t[::-1].copy()
    with pytest.raises(LogFormatError, match="strictly increasing"):
        tracking_metrics(run)
    with pytest.raises(ConfigError, match=r"^hold_s: must be finite and >= 0, got -1"):
        MetricSettings(hold_s=-1)
    with pytest.raises(ConfigError, match=r"^band_floor_m: must be finite and > 0"):
        MetricSettings(band_floor_m=0.0)


def _pair() -> dict[str, Run]:
    t = grid(2.0)
    runs = {}
    for name, a in (("fuzzy", 2e-3), ("fixed", 4e-3)):
        e = a * np.abs(np.sin(2 * np.pi * t))
        if name == "fixed":
            e[(t >= 0.5 - 1e-9) & (t < 1.2)] = 0.03  # never settles before the next onset
        runs[name] = tracking_run(t, e, events=step(0.5, 0.6) + step(1.2, 1.3, "actuator", 1))
    return runs


def test_compare_rows_and_table_numbers():
    rows = compare(_pair())
    by_key = {r["key"]: r for r in rows}
    assert list(rows[0]["values"]) == ["fuzzy", "fixed"]
    assert by_key["rmse_m"]["unit"] == "m"
    fuzzy = by_key["rmse_m"]["values"]["fuzzy"]
    assert fuzzy == pytest.approx(2e-3 / math.sqrt(2), rel=1e-12)
    assert by_key["disturbances[0].recovery_s"]["values"]["fixed"] is None
    assert by_key["disturbances[1].peak_error_m"]["label"] == "D2 actuator @ 1.200 s: peak error"
    assert [r["key"] for r in rows[:5]] == [
        "duration_s",
        "rmse_m",
        "rmse_after_transient_m",
        "rmse_undisturbed_m",
        "peak_error_m",
    ]
    assert "joint_rmse_rad[1]" in by_key and "tau_cmd_rms_nm[1]" in by_key
    text = format_table(rows, baseline="fixed")
    lines = text.splitlines()
    assert lines[0].split() == ["metric", "fuzzy", "fixed", "vs", "fixed"]
    assert len({len(line) for line in lines}) == 1  # aligned
    rmse_undist = by_key["rmse_undisturbed_m"]["values"]
    line = next(x for x in lines if x.startswith("Cartesian RMSE, undisturbed (mm)"))
    cells = line.split()
    assert cells[-3:] == [
        f"{rmse_undist['fuzzy'] * 1e3:.3f}",
        f"{rmse_undist['fixed'] * 1e3:.3f}",
        f"{100 * (rmse_undist['fuzzy'] / rmse_undist['fixed'] - 1):+.1f}%",
    ]
    line = next(x for x in lines if x.startswith("D1 reference @ 0.500 s: recovery (ms)"))
    assert line.split()[-2:] == ["-", "-"]  # fixed never recovers, so no change either
    line = next(x for x in lines if x.startswith("Simulated time (s)"))
    assert line.split()[-3:] == ["1.999", "1.999", "+0.0%"]
    line = next(x for x in lines if x.startswith("joint2 torque RMS (N·m)"))
    assert line.split()[-3:] == ["4.00", "4.00", "+0.0%"]
    with pytest.raises(ConfigError, match=r"unknown run 'pid'; valid: fuzzy, fixed"):
        format_table(rows, baseline="pid")


def test_report_is_strict_json_and_formats():
    runs = _pair()
    runs["fixed"].metadata["notes"] = ["joint limits relaxed"]
    report = build_report(runs, baseline="fixed")
    again = json.loads(json.dumps(report, allow_nan=False))
    assert again["runs"] == ["fuzzy", "fixed"]
    assert again["table"] == report["table"]
    assert again["metrics"]["fuzzy"]["rmse_m"] == pytest.approx(2e-3 / math.sqrt(2))
    text = format_report(report)
    assert text.startswith("note: fixed: joint limits relaxed\n")
    assert format_table(report["table"], baseline="fixed") in text
    with pytest.raises(ConfigError, match="no runs"):
        build_report({})


def test_compare_tolerates_a_run_without_samples():
    runs = _pair()
    empty = tracking_run(grid(0.0), np.zeros(0), name="empty")
    runs["empty"] = empty
    rows = compare(runs)
    assert all(r["values"]["empty"] is None for r in rows)
    assert rows[1]["values"]["fuzzy"] == pytest.approx(2e-3 / math.sqrt(2))
    assert "empty" in format_table(rows).splitlines()[0]


def test_back_to_back_disturbances_close_each_other_s_window():
    t = grid(1.0)
    e = np.full(t.size, 1e-3)
    events = step(0.2, 0.3) + step(0.3, 0.4, "actuator", 1) + step(0.35, 0.5, "sensor", 2)
    w1, w2, w3 = disturbance_windows(events, t_final=float(t[-1]))
    assert w1.limit == pytest.approx(0.3)  # the next one starts as it ends
    assert w2.limit == pytest.approx(float(t[-1]))  # D3 starts before D2 ends: ignored
    d1 = tracking_metrics(tracking_run(t, e, events=events))["disturbances"][0]
    assert d1["recovery_s"] is None  # no time left to hold the band


def test_undisturbed_rmse_leaves_out_injected_faults_too():
    # e = c, except 0.05 m while a fault acts on [1, 1.5) and decaying back within 10 ms;
    # a permanent fault from 3 s on holds 0.2 m to the end
    t = grid(4.0)
    c = 2e-3
    e = np.full(t.size, c)
    e[(t >= 1.0 - 1e-9) & (t < 1.5 - 1e-9)] = 0.05
    e[(t >= 1.5 - 1e-9) & (t < 1.51 - 1e-9)] = 0.01
    e[t >= 3.0 - 1e-9] = 0.2
    text = "actuator_bias:joint=2,t=1,duration=0.5,size=5"
    events = [
        Event(1.0, "fault_onset", "joint2", 5.0, text, channel="actuator_bias"),
        Event(1.5, "fault_end", "joint2", 5.0, text, channel="actuator_bias"),
        Event(3.0, "fault_onset", None, 1.0, "payload:t=3,size=1", channel="payload"),
    ]
    m = tracking_metrics(tracking_run(t, e, events=events))
    assert m["rmse_undisturbed_m"] == pytest.approx(c, rel=1e-12)
    assert m["disturbances"] == []  # faults are not listed as disturbances
    # without the fault events the fault's error counts
    plain = tracking_metrics(tracking_run(t, e))
    assert plain["rmse_undisturbed_m"] > 0.05
