"""Minimum detectable faults and false alarms per hour of the diagnosis (prints JSON).

Runs the ``arm2dof-mdf`` campaign (``datasets/campaigns/arm2dof-mdf.toml``: every
fault type and joint at 10 log-spaced sizes, 10 runs per size, 10 s runs) through
:func:`fdi.simulate` in chunks, with thresholds calibrated once on fault-free runs
of the base scenario as ``fdi campaign run`` does, then fault-free runs the
calibration never saw: new noise seeds on the same trajectory, and a second
trajectory (the ellipse started 90 degrees later at 0.8 times the rate).

Scoring (:mod:`fdi.analysis.scoring`): a fault is detected within its deadline when
the first alarm of the primary detector (or of the validity check, which flags lost
samples) on any joint while the fault is active comes at most
:data:`fdi.analysis.scoring.DEADLINE_S` (200 ms) after onset, for every type (an
impulse of 50 ms must be found within its 50 ms isolation window); an alarm after
the fault's end is a late alarm, not a detection. False alarms are alarms outside
every fault window and its settling margin (at least ``diagnosis.grace``, until
the residuals are back in band), here on fault-free runs only, per hour, with the
exact 95 % Poisson interval.

Printed per type and joint: the sizes on the campaign's axis (σ multiples; for
``actuator_saturation`` the fraction clipped off the peak command; for
``sensor_gain`` and ``friction`` the natural size), the detection probability at
each, the sizes at 50 % and 95 % detection (interpolated in log size on the axis:
:func:`fdi.analysis.intervals.size_at`, the toolkit's one MDF) on the axis, in
natural units and in σ of the fault-free residual
(:func:`fdi.faults.sizing.sigma_unit`), the median delay at 2x those sizes
(interpolated in log size between grid sizes, ``null`` off the grid), and the
isolation of the detections at the grid size nearest above 2x the 95 % size; then
false alarms per detector and trajectory. ``--quick`` runs 3 onsets x 1 seed per
size and 0.05 h of fault-free runs (a few minutes on one core); ``--scenario`` puts
another base scenario under the campaign (a shipped name or a path).
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import math
import platform
import sys
import tempfile
import time
from collections import defaultdict
from pathlib import Path
from typing import Any

import numpy as np

import fdi
from fdi.analysis.intervals import size_at
from fdi.analysis.scoring import DEADLINE_S
from fdi.campaign import load_campaign, make_plan
from fdi.campaign.fits import fit_campaign
from fdi.campaign.size_axis import SizeUnit
from fdi.campaign.sizes import Sizer
from fdi.detect.rates import poisson_interval
from fdi.faults import fault_kind, fault_types

CAMPAIGN = "arm2dof-mdf"
CHUNK = 256
LEVELS = (0.5, 0.95)
#: Detection deadline after onset, s: the toolkit's one (the report's and the MDF's).
DEADLINE = DEADLINE_S
#: Fault-free runs for the false-alarm rate: their length, s.
FREE_RUN_S = 10.0


def deadline(ft: str) -> float:
    """Deadline of a fault type, s: :data:`DEADLINE` for every type."""
    return DEADLINE


def campaign_spec(name: str, scenario: str | None, quick: bool) -> Any:
    """The campaign spec, on another base scenario and smaller with ``quick``."""
    spec = load_campaign(name)
    if scenario is not None:
        local = Path(scenario)
        spec = dataclasses.replace(
            spec, scenario=str(local.resolve()) if local.is_file() else scenario
        )
    if quick:
        grid = dataclasses.replace(spec.faults, onsets=3, repeats=1)
        spec = dataclasses.replace(spec, faults=grid)
    return spec


def chunks(scenarios: list[fdi.Scenario], fitted: list[fdi.Fitted]) -> Any:
    """Runs of ``scenarios`` on their fits, in order, simulated ``CHUNK`` at a time."""
    for k in range(0, len(scenarios), CHUNK):
        part = slice(k, k + CHUNK)
        yield from fdi.simulate(scenarios[part], batch_size=CHUNK, fitted=fitted[part])


def second_trajectory(base: fdi.Scenario) -> fdi.Scenario:
    """The base with its path started 90 degrees later at 0.8 times the rate."""
    traj = base.trajectory
    kw: dict[str, Any] = {"phase_deg": traj.phase_deg + 90.0}
    if traj.omega is not None:
        kw["omega"] = 0.8 * traj.omega
    return base.replace(trajectory=dataclasses.replace(traj, **kw))


def fault_free(base: fdi.Scenario, hours: float, seed: int) -> list[tuple[str, fdi.Scenario]]:
    """``(trajectory label, scenario)`` of fault-free runs totalling ``hours``, half on each."""
    n = max(2, math.ceil(hours * 3600.0 / FREE_RUN_S))
    seeds = np.random.SeedSequence([seed, 0xF4EE]).generate_state(n)
    a = base.replace(duration=FREE_RUN_S)
    b = second_trajectory(a)
    out = []
    for i, s in enumerate(seeds):
        label, scen = ("same", a) if i % 2 == 0 else ("second", b)
        out.append((label, scen.replace(name=f"fault-free-{label}-{i}", seed=int(s))))
    return out


def _r(x: float | None, nd: int = 4) -> float | None:
    return None if x is None or not math.isfinite(x) else float(f"{x:.{nd}g}")


def _interp_log(x: float | None, sizes: np.ndarray, values: np.ndarray) -> float | None:
    """``values`` at size ``x``, linear in log size; ``None`` off the grid or without data."""
    ok = np.isfinite(values)
    if x is None or ok.sum() == 0:
        return None
    s, v = sizes[ok], values[ok]
    if not s[0] * (1 - 1e-9) <= x <= s[-1] * (1 + 1e-9):
        return None
    return float(np.interp(math.log(x), np.log(s), v))


def mdf_row(key: tuple[str, str | None], runs: list[dict[str, Any]], sizer: Sizer) -> dict:
    """The detection curve of one type and joint and its sizes at 50 % and 95 %.

    The curve is over the campaign's size axis (``level`` in ``unit``: a σ multiple,
    a fraction, or the natural size), where the probability grows with the level
    (for a saturation the natural size, the reduced limit, falls as the fraction
    grows); each size found is given in the axis unit, in natural units and in σ.
    """
    ft = fault_kind(key[0]).name
    names = sizer.robot.joint_names  # the facts name the joint; the sizer counts from 1
    joint = names.index(key[1]) + 1 if key[1] in names else 1
    axis = runs[0]["unit"]
    row: dict[str, Any] = {"type": ft, "joint": key[1], "axis": axis}
    row["deadline_ms"] = round(1e3 * deadline(ft))
    if axis is None:  # a type without a size: one point
        row["runs"] = len(runs)
        row["p_detected"] = round(float(np.mean([r["hit"] for r in runs])), 3)
        found = [r["delay"] for r in runs if r["detected"]]
        row["median_delay_ms"] = _r(1e3 * float(np.median(found))) if found else None
        return row
    unit = SizeUnit(axis)
    one = sizer.sigma_unit(ft, joint)

    def natural(level: float) -> float:
        return float(sizer.natural(ft, unit, level, joint))

    by_level: dict[float, list[dict[str, Any]]] = defaultdict(list)
    for r in runs:
        by_level[float(r["level"])].append(r)
    levels = np.array(sorted(by_level), dtype=np.float64)
    groups = [by_level[float(x)] for x in levels]
    p = np.array([np.mean([r["hit"] for r in g]) for g in groups])
    delays = np.array(
        [np.median([r["delay"] for r in g if r["detected"]] or [math.nan]) for g in groups]
    )
    row.update(
        sigma_unit=_r(one),
        runs_per_size=min(len(g) for g in groups),
        sizes=[_r(x) for x in levels],
        sizes_natural=[_r(natural(x)) for x in levels],
        sizes_sigma=None if one is None else [_r(natural(x) / one) for x in levels],
        p_detected=[round(float(x), 3) for x in p],
    )
    for level in LEVELS:
        tag = f"{round(level * 100)}"
        x, where = size_at(levels, p, level)
        nat = None if x is None else natural(x)
        row[f"size_{tag}"] = _r(x)
        row[f"size_{tag}_natural"] = _r(nat)
        row[f"size_{tag}_sigma"] = None if nat is None or one is None else _r(nat / one)
        row[f"size_{tag}_where"] = where
        twice = None if x is None else 2.0 * x
        d = _interp_log(twice, levels, delays)
        row[f"median_delay_ms_at_2x_size_{tag}"] = None if d is None else _r(1e3 * d)
    x95 = row["size_95"]
    above = levels[levels >= 2.0 * x95 * (1 - 1e-9)] if x95 is not None else levels[:0]
    if above.size:
        found = [r for r in by_level[float(above[0])] if r["detected"]]
        single = [r for r in found if r["joint_correct"] is not None]
        row["isolation_at_2x_size_95"] = {
            "size": _r(float(above[0])),
            "n_detected": len(found),
            "class_accuracy": _r(
                sum(r["class_correct"] is True for r in found) / len(found) if found else None
            ),
            "joint_accuracy": _r(
                sum(r["joint_correct"] is True for r in single) / len(single) if single else None
            ),
        }
    return row


def false_alarm_rows(free: list[tuple[str, fdi.Run]], detectors: list[str]) -> dict[str, Any]:
    """Per detector (and ``primary``: the decisive alarms), per trajectory and pooled."""
    out: dict[str, Any] = {}
    for name in ["primary", *detectors]:
        entry: dict[str, Any] = {}
        for traj in ("same", "second", "all"):
            runs = [r for t, r in free if traj in ("all", t)]
            count = sum(
                int(r.metrics["false_alarms"]["count"])
                if name == "primary"
                else int(r.metrics["detectors"][name]["false_alarms"])
                for r in runs
            )
            hours = sum(float(r.metrics["duration_s"]) for r in runs) / 3600.0
            lo, hi = poisson_interval(count, hours)
            entry[traj] = {
                "runs": len(runs),
                "hours": round(hours, 3),
                "false_alarms": count,
                "per_hour": _r(count / hours),
                "per_hour_95": [_r(lo), _r(hi)],
            }
        out[name] = entry
    return out


def main() -> None:
    """Run the campaign and the fault-free runs, print the JSON report."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="a small version (minutes)")
    parser.add_argument("--scenario", default=None, help="base scenario (default: the campaign's)")
    parser.add_argument("--campaign", default=CAMPAIGN, help="campaign spec (name or path)")
    parser.add_argument(
        "--hours", type=float, default=None, help="fault-free hours (default 10, quick 0.05)"
    )
    parser.add_argument("--seed", type=int, default=2024, help="seed of the fault-free runs")
    args = parser.parse_args()
    t0 = time.perf_counter()
    hours = args.hours if args.hours is not None else (0.05 if args.quick else 10.0)

    spec = campaign_spec(args.campaign, args.scenario, args.quick)
    with tempfile.TemporaryDirectory() as tmp:
        # as a campaign does: one fit per controller (the model, then the thresholds on it)
        fits = fit_campaign(make_plan(spec), Path(tmp))
        plan = fits.plan
        fit0 = fits.fitted[plan.runs[0].run_id]
        base = plan.runs[0].scenario.replace(faults=())
        robot = fdi.Robot.load(base.robot)
        sizer = Sizer(plan.base, robot)
        primary = base.diagnosis.primary

        groups: dict[tuple[str, str | None], list[dict[str, Any]]] = defaultdict(list)
        faulty = [r for r in plan.runs if r.facts["fault"] is not None]
        diverged = 0
        runs = chunks([r.scenario for r in faulty], [fits.fitted[r.run_id] for r in faulty])
        for planned, run in zip(faulty, runs, strict=True):
            if run.status != "ok":
                diverged += 1
            fact = planned.facts["fault"]
            ft = fault_kind(fact["type"]).name
            (e,) = run.metrics["diagnosis"]
            groups[ft, fact["joint"]].append(
                {
                    "level": fact["size_level"],
                    "unit": fact["size_unit"],
                    "detected": bool(e["detected"]),
                    "delay": e["delay"],
                    "hit": bool(e["in_time"]),
                    "class_correct": e["class_correct"],
                    "joint_correct": e["joint_correct"],
                }
            )
        t_faulty = time.perf_counter() - t0
        # the fault-free runs (longer, half on a second motion) take the base's fit on purpose
        unchecked = dataclasses.replace(base.diagnosis, calibration_check=False)
        free_specs = fault_free(base.replace(diagnosis=unchecked), hours, args.seed)
        free_runs = chunks([s for _, s in free_specs], [fit0] * len(free_specs))
        free = list(zip([t for t, _ in free_specs], free_runs, strict=True))
        # σ units read the calibration, whose model file lives in the folder
        order = {t: i for i, t in enumerate(fault_types())}
        names = robot.joint_names
        keys = sorted(
            groups, key=lambda k: (order[k[0]], names.index(k[1]) if k[1] in names else -1)
        )
        rows = [mdf_row(k, groups[k], sizer) for k in keys]
    report = {
        "benchmark": "diagnosis",
        "command": " ".join([sys.executable.rsplit("/", 1)[-1], *sys.argv]),
        "python": platform.python_version(),
        "campaign": spec.name,
        "scenario": spec.scenario,
        "robot": robot.name,
        "primary": primary,
        "quick": args.quick,
        "faulty_runs": len(faulty),
        "faulty_runs_diverged": diverged,
        "run_s": plan.base.duration,
        "sigma_residual_nm": [_r(x) for x in sizer.sigma[0]],
        "sigma_consistency_rad_s": [_r(x) for x in sizer.sigma[1]],
        "peak_command_nm": [_r(x) for x in sizer.peak],
        "definitions": {
            "detected": "first alarm of the primary detector (or the validity check) on any "
            "joint while the fault is active, within the deadline after onset",
            "deadline_s": DEADLINE,
            "short_window_s": base.diagnosis.isolation_delay,
            "settling_margin_s": base.diagnosis.grace,
            "size_at": "first grid size from which the detection probability stays at or "
            "above the level, interpolated in log size from the size below",
        },
        "mdf": rows,
        "false_alarms": {
            "run_s": FREE_RUN_S,
            "trajectories": {"same": "the campaign's", "second": "phase +90 deg, 0.8x rate"},
            "by_detector": false_alarm_rows(free, list(base.diagnosis.detector_names)),
        },
        "wall_faulty_s": round(t_faulty, 1),
        "wall_s": round(time.perf_counter() - t0, 1),
    }
    print(json.dumps(report, indent=1))


if __name__ == "__main__":
    main()
