"""Every listed arm on its derived scenario: guard rails, identification, a fault campaign (JSON).

For each arm ``fdi robots`` lists (or those ``--robot`` names), a campaign on the
scenario :meth:`fdi.Scenario.for_robot` derives from its URDF (``robot = NAME`` alone,
:mod:`fdi.campaign.spec`), made the way ``fdi campaign run`` makes one
(:mod:`fdi.campaign.fits`: one ``fdi.fit`` per controller): the model is identified
on excitation runs and checked on held-out ones, the Kalman intensity fitted where
the scenario asks, the thresholds calibrated, then the fault-free and the faulty runs
simulated on that fit.
A derived scenario without velocity noise (which the diagnosis needs) gets the
shipped scenarios' sensors (``datasets/ur5-nominal.toml``: 2e-5 rad position noise,
1e-3 rad/s velocity noise, a 17-bit encoder); one with sensing of its own keeps it.
The JSON states the sensors each arm ran with. Printed per arm:

- the fault-free check, over the campaign's fault-free runs: Cartesian tracking RMSE
  after the transient (mm; mean and worst run), per joint the share of steps at the
  effort limit and the sign changes per second there (the worst run's,
  :mod:`fdi.analysis.effort`), and the runs' statuses;
- identification, as the fit's model stores it: the condition number of the fit's
  regressor and the held-out torque-prediction RMS per joint of the URDF and of the
  identified model; a refused identification is reported with its message and the
  campaign runs on the URDF (``diagnosis.model = "nominal"``);
- the channels whose calibrated threshold is the white-noise floor (``white_floor``,
  :func:`fdi.monitor.threshold_sanity.at_white_floor`);
- false alarms per hour of the fault-free runs with the exact (Garwood) Poisson 95 %
  interval (:func:`fdi.analysis.evaluation.false_alarm_rate`);
- per joint, the minimum detectable actuator bias (% of the joint's effort limit) and
  sensor bias (mrad): the size from which the share detected within 200 ms stays at
  or above 95 % (:func:`fdi.analysis.intervals.size_at`, ``≤`` below the grid, ``—``
  above it);
- the checks against the targets: no joint at the effort limit on more than 1 % of
  steps, no chatter, identification better than the URDF on every joint, condition
  number <= 1,000, actuator bias MDF <= 3 % of effort on every joint.

``--quick`` makes the small version whose counts the JSON states (``settings``);
``--markdown PAGE`` writes the table of this run, or of ``--from`` JSON files, between
the markers of a page (``docs/robots.md``).
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import math
import platform
import re
import sys
import tempfile
import time
import warnings
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

import fdi
from fdi._config import to_dict
from fdi._robot_names import available_robots
from fdi.campaign import make_plan
from fdi.campaign.fits import fit_campaign
from fdi.campaign.grid import FaultGrid, NominalSpec
from fdi.campaign.seeds import run_seed
from fdi.campaign.size_axis import SizeUnit
from fdi.campaign.spec import CampaignSpec
from fdi.errors import ConfigError, IdentificationError
from fdi.identify.model import IdentifiedModel
from fdi.monitor.threshold_sanity import at_white_floor
from fdi.sim.prepare import diagnosis_enabled

#: Detection deadline after onset, s (the issue's target: 95 % within 200 ms).
DEADLINE = 0.2
#: Targets every arm is checked against.
SATURATION_MAX = 0.01  # share of steps at the effort limit, per joint
CHATTER_MAX_HZ = 5.0  # sign changes/s at the limit (fdi.analysis.effort's level)
CONDITION_MAX = 1000.0
ACTUATOR_MDF_MAX = 3.0  # % of the joint's effort limit
FALSE_ALARMS_MAX = 1.0  # fault-free false alarms per hour of the primary decision
#: The shipped scenarios' sensors (datasets/ur5-nominal.toml, panda-nominal.toml).
SENSORS = {
    "position_noise_std": 2e-5,
    "velocity_noise_std": 1e-3,
    "encoder_counts_per_rev": 131072,
}
BEGIN, END = "<!-- robots:begin -->", "<!-- robots:end -->"


@dataclass(frozen=True)
class Settings:
    """Run counts and lengths of one benchmark mode (stated in the JSON).

    Attributes:
        run_s: Length of every campaign run, s.
        nominal_runs: Fault-free runs (false alarms, the fault-free check).
        calibration_runs: Fault-free runs the thresholds are fitted on.
        actuator_sizes: Actuator bias sizes, fractions of the joint's effort limit.
        sensor_sizes: Sensor bias sizes, multiples of the position noise σ.
        onset_s: Fault onset, s.
        fault_s: Fault window, s.
        repeats: Runs per fault size and joint.
        faults: Whether the fault grid runs (``--fault-free-hours``: fault-free runs only).
    """

    run_s: float
    nominal_runs: int
    calibration_runs: int
    actuator_sizes: tuple[float, ...]
    sensor_sizes: tuple[float, ...]
    onset_s: float
    fault_s: float
    repeats: int
    faults: bool = True


QUICK = Settings(
    run_s=3.0,
    nominal_runs=6,
    calibration_runs=4,
    actuator_sizes=(0.001, 0.003, 0.01, 0.03, 0.1),
    sensor_sizes=(3.16, 10.0, 31.6, 100.0),
    onset_s=1.5,
    fault_s=1.0,
    repeats=1,
)
FULL = Settings(
    run_s=10.0,
    nominal_runs=400,
    calibration_runs=20,
    actuator_sizes=(0.001, 0.002, 0.005, 0.01, 0.02, 0.05, 0.1),
    sensor_sizes=(3.16, 10.0, 31.6, 100.0, 316.0),
    onset_s=4.0,
    fault_s=2.0,
    repeats=5,
)


# its false-alarm, detection and MDF tables: the benchmarks import each other by name
sys.path.insert(0, str(Path(__file__).resolve().parent))
import operation as op  # noqa: E402

_r = op._r


# -- the campaign ---------------------------------------------------------------------------
def campaign_spec(
    robot: str,
    st: Settings,
    seed: int,
    model: str = "identified",
    sensors: dict[str, Any] | None = None,
) -> CampaignSpec:
    """The robot-only campaign: fault-free runs and an actuator and sensor bias grid.

    ``seed`` is the benchmark's; the campaign's is the arm's own, :func:`arm_seed`.
    ``sensors`` is merged over the derived scenario's ``[sensors]`` (``None``: kept).
    """
    sizes = {
        "actuator_bias": {"unit": "fraction", "sizes": list(st.actuator_sizes)},
        "sensor_bias": {"unit": "noise", "sizes": list(st.sensor_sizes)},
    }
    grid = FaultGrid(
        types=("actuator_bias", "sensor_bias"),
        sizes=st.actuator_sizes,
        unit=SizeUnit.FRACTION,
        by_type=sizes,
        onset=(st.onset_s, st.onset_s),
        onsets=1,
        duration=st.fault_s,
        repeats=st.repeats,
    )
    if not st.faults:
        grid = None
    return CampaignSpec(
        name=f"{robot}-robots",
        robot=robot,
        description=f"benchmarks/robots.py on {robot}'s derived scenario",
        duration=st.run_s,
        seed=arm_seed(seed, robot),
        deadline=DEADLINE,
        sensors=sensors,
        diagnosis={"model": model, "calibration_runs": st.calibration_runs},
        faults=grid,
        nominal=NominalSpec(runs=st.nominal_runs),
    )


def fit_plan(robot: str, st: Settings, seed: int, root: Path) -> tuple[Any, dict[str, Any]]:
    """The plan's fits and the identification's figures (or why it was refused).

    The figures' ``wall_s`` is the whole fit's (model, intensity and thresholds).
    """
    # a noise-free derived scenario runs no diagnosis: give it the shipped sensors
    derived = fdi.Scenario.for_robot(robot, duration=st.run_s)
    sensors = None if diagnosis_enabled(derived) else dict(SENSORS)
    plan = make_plan(campaign_spec(robot, st, seed, sensors=sensors))
    t0 = time.perf_counter()
    try:
        fits = fit_campaign(plan, root)
    except ConfigError as err:  # a refused fit: an IdentificationError behind it
        if not isinstance(err.__cause__, IdentificationError):
            raise
        ident: dict[str, Any] = {"refused": str(err), "wall_s": round(time.perf_counter() - t0, 1)}
        plan = make_plan(campaign_spec(robot, st, seed, model="nominal", sensors=sensors))
        return fit_campaign(plan, root), ident
    model = fits.fitted[fits.plan.runs[0].run_id].model
    if model is None:
        raise SystemExit(f"{robot}: the campaign asks for no identified model")
    ident = identification_report(model)
    ident["wall_s"] = round(time.perf_counter() - t0, 1)
    return fits, ident


def identification_report(model: IdentifiedModel) -> dict[str, Any]:
    """Condition number and held-out errors per joint of an identified model."""
    rep = model.report
    urdf, fit = list(rep.holdout_rms_nominal), list(rep.holdout_rms_identified)
    return {
        "condition_number": _r(rep.condition_number),
        "trajectory": rep.trajectory,
        "holdout_runs": list(rep.holdout_runs),
        "joints": list(model.joint_names),
        "holdout_rms_urdf": [_r(x) for x in urdf],
        "holdout_rms_identified": [_r(x) for x in fit],
        "better_than_urdf": [bool(b < a) for a, b in zip(urdf, fit, strict=True)],
    }


def simulate(fits: Any) -> list[tuple[dict[str, Any], dict[str, Any]]]:
    """One ``(row, fault-free check)`` per run; the check only for fault-free runs."""
    out = []
    runs = list(fits.plan.runs)
    for k in range(0, len(runs), op.CHUNK):
        part = runs[k : k + op.CHUNK]
        batch = fdi.simulate(
            [r.scenario for r in part],
            batch_size=op.CHUNK,
            fitted=[fits.fitted[r.run_id] for r in part],
        )
        for planned, run in zip(part, batch, strict=True):
            row = op.row_of(planned.facts, run.status, run.metrics)
            if planned.facts["fault"] is not None:
                # sensor bias shown in mrad of its natural size, actuator bias in % effort
                f = row["fault"] = dict(planned.facts["fault"])
                if f["type"] == "sensor_bias":
                    f["size_level"] = float(f["size"])
            check = None if planned.facts["fault"] is not None else _check(run.metrics)
            out.append((row, check))
    return out


def _check(m: dict[str, Any]) -> dict[str, Any]:
    e = m["effort"]
    return {
        "status": m["status"],
        "rmse_mm": 1e3 * float(m["rmse_after_transient_m"]),
        "saturation_share": [float(x) for x in e["saturation_share"]],
        "chatter_hz": [float(x) for x in e["chatter_hz"]],
        "tau_peak": [float(x) for x in m["tau_cmd_peak_nm"]],
    }


def fault_free_report(checks: Sequence[dict[str, Any]], effort: Sequence[float]) -> dict[str, Any]:
    """Worst run per joint of the guard rails, tracking RMSE, statuses."""
    statuses: dict[str, int] = {}
    for c in checks:
        statuses[c["status"]] = statuses.get(c["status"], 0) + 1
    sat = np.max([c["saturation_share"] for c in checks], axis=0)
    chat = np.max([c["chatter_hz"] for c in checks], axis=0)
    peak = np.max([c["tau_peak"] for c in checks], axis=0) / np.asarray(effort)
    rmse = [c["rmse_mm"] for c in checks]
    return {
        "runs": len(checks),
        "statuses": statuses,
        "rmse_mm_mean": _r(float(np.mean(rmse))),
        "rmse_mm_max": _r(float(np.max(rmse))),
        "saturation_share_max": [_r(x) for x in sat],
        "chatter_hz_max": [_r(x) for x in chat],
        "peak_tau_over_effort": [_r(x, 3) for x in peak],
    }


def alarm_runs(rows: Sequence[dict[str, Any]]) -> list[dict[str, Any]]:
    """The fault-free runs with a false alarm: which detectors, and the decision's joints and times.

    ``joints`` and ``times`` (s into the run) are the primary decision's alarms; ``detectors``
    counts each detector's own alarms in the run.
    """
    out = []
    for r in rows:
        counts = {k: v for k, v in r["false_alarms"].items() if v and k != "primary"}
        if r["fault"] is None and (counts or r["false_alarms"]["primary"]):
            out.append({"run": r["run"], "detectors": counts, **r["alarms"]})
    return out


def mdf(faults: Any, kind: str, joints: Sequence[str]) -> list[dict[str, Any]]:
    """Per joint, the 95 % MDF of ``kind`` (display units) and its curve."""
    sub = faults[faults["type"] == kind]
    by = {m["joint"]: m for m in op.mdf_table(sub)}
    return [
        {k: by[j][k] for k in ("sizes", "p_within_deadline", "mdf_95", "mdf_95_where")}
        if j in by
        else None
        for j in joints
    ]


def targets(rep: dict[str, Any]) -> dict[str, Any]:
    """Which of the issue's targets the arm meets (``None``: not measured)."""
    ff, ident = rep["fault_free"], rep["identification"]
    sat = [j + 1 for j, x in enumerate(ff["saturation_share_max"]) if x > SATURATION_MAX]
    chat = [j + 1 for j, x in enumerate(ff["chatter_hz_max"]) if x > CHATTER_MAX_HZ]
    out: dict[str, Any] = {
        "saturation_joints": sat,
        "chatter_joints": chat,
        "identification_worse_joints": None,
        "condition_ok": None,
    }
    if "refused" not in ident:
        out["identification_worse_joints"] = [
            j + 1 for j, ok in enumerate(ident["better_than_urdf"]) if not ok
        ]
        out["condition_ok"] = ident["condition_number"] <= CONDITION_MAX
    else:
        out["identification_worse_joints"] = "refused"
    over: list[int] | None = []
    for j, m in enumerate(rep["mdf_actuator_bias"], start=1):
        if m is None or m["mdf_95"] is None or m["mdf_95"] > ACTUATOR_MDF_MAX:
            over.append(j)
    if all(m is None for m in rep["mdf_actuator_bias"]):
        over = None  # no fault run (--fault-free-hours): not measured
    out["actuator_mdf_over_3pct_joints"] = over
    # the primary decision's rate against 1/h: True when its 95 % interval lies at or below
    # it, False when above, None when the interval holds 1/h (or nothing was run)
    fa = rep["false_alarms"].get("primary")
    out["false_alarms_ok"] = None
    if fa:
        lo, hi = fa["per_hour_95"]
        out["false_alarms_ok"] = (
            True if hi <= FALSE_ALARMS_MAX else False if lo > FALSE_ALARMS_MAX else None
        )
    # fitting and held-out runs the effort guard flagged (their warnings name them)
    out["identification_runs_flagged"] = sorted(
        {f"{m.group(1)} {m.group(2)}" for w in rep["warnings"] if (m := _FLAGGED.search(w))}
    )
    return out


_FLAGGED = re.compile(r"run '[^']*-identification-([^']*)' is (saturated|chattering)")


# -- one arm --------------------------------------------------------------------------------
def arm_seed(seed: int, robot: str) -> int:
    """The campaign seed of one arm: ``seed`` and the arm's name, hashed.

    :func:`fdi.campaign.seeds.run_seed` of the identity ``"robots/<robot>"``, as
    ``benchmarks/operation.py``'s families put their name in their runs' identities: run
    ``n`` of one arm and run ``n`` of another draw independent noise (and independent
    identification and calibration runs), so the arms' alarm counts are independent.
    """
    return run_seed(seed, f"robots/{robot}")


def run_robot(robot: str, st: Settings, seed: int) -> dict[str, Any]:
    """The campaign of one arm, fitted and simulated, and its scores.

    ``seed`` is the benchmark's; the arm's campaign runs on :func:`arm_seed` of it.
    """
    t0 = time.perf_counter()
    with tempfile.TemporaryDirectory() as tmp, warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        fits, ident = fit_plan(robot, st, seed, Path(tmp))
        plan = fits.plan
        t_fit = time.perf_counter() - t0
        results = simulate(fits)
    base = plan.base
    calibration = fits.fitted[plan.runs[0].run_id].calibration
    floored = {} if calibration is None else at_white_floor(calibration)
    opts = base.robot_options
    bot = fdi.Robot.load(base.robot, ee_frame=opts.tool_frame, locked=opts.locked_map)
    effort = [float(x) for x in bot.effort_max]
    rows = [r for r, _ in results]
    checks = [c for _, c in results if c is not None]
    faults = op.fault_frame(rows, DEADLINE)
    detectors = list(base.diagnosis.detector_names)
    rep: dict[str, Any] = {
        "robot": robot,
        "campaign_seed": plan.spec.seed,
        "joints": list(bot.joint_names),
        "effort_limit": effort,
        "primary": base.diagnosis.primary,
        "diagnosis_model": "identified" if "refused" not in ident else "nominal",
        "sensors": to_dict(base.sensors),
        "fault_free": fault_free_report(checks, effort),
        "identification": ident,
        "white_floor": {name: list(channels) for name, channels in floored.items()},
        "false_alarms": op.false_alarm_table(rows, detectors),
        "false_alarm_runs": alarm_runs(rows),
        "detection": op.detection_table(faults),
        "mdf_actuator_bias": mdf(faults, "actuator_bias", bot.joint_names),
        "mdf_sensor_bias": mdf(faults, "sensor_bias", bot.joint_names),
        "runs_not_ok": sum(r["status"] != "ok" for r in rows),
        "warnings": sorted({str(w.message).splitlines()[0][:300] for w in caught}),
        "wall_fit_s": round(t_fit, 1),
        "wall_s": round(time.perf_counter() - t0, 1),
    }
    rep["targets"] = targets(rep)
    return rep


def fault_free(hours: float) -> Settings:
    """The full mode's runs and calibration, fault-free only: ``hours`` of 10 s runs per arm."""
    if not hours > 0:
        raise SystemExit(f"--fault-free-hours must be > 0, got {hours}")
    runs = math.ceil(hours * 3600.0 / FULL.run_s - 1e-9)
    return dataclasses.replace(FULL, nominal_runs=runs, faults=False)


def run(
    robots: Sequence[str], quick: bool, seed: int, hours: float | None = None
) -> dict[str, Any]:
    """Every arm's report, and what was run."""
    t0 = time.perf_counter()
    commit = op._commit()
    st = fault_free(hours) if hours is not None else QUICK if quick else FULL
    arms = []
    for name in robots:
        print(f"[robots] {name} ...", file=sys.stderr, flush=True)
        arms.append({"commit": commit, **run_robot(name, st, seed)})
        print(f"[robots] {name}: {arms[-1]['wall_s']} s", file=sys.stderr, flush=True)
    return {
        "benchmark": "robots",
        "commit": commit,
        "command": " ".join(["python", *sys.argv]),
        "python": platform.python_version(),
        "quick": quick,
        "seed": seed,
        "deadline_s": DEADLINE,
        "settings": dataclasses.asdict(st),
        "sensors_if_noise_free": SENSORS,
        "targets": {
            "saturation_share_max": SATURATION_MAX,
            "chatter_max_hz": CHATTER_MAX_HZ,
            "condition_number_max": CONDITION_MAX,
            "actuator_bias_mdf_95_max_pct": ACTUATOR_MDF_MAX,
            "false_alarms_per_hour_max": FALSE_ALARMS_MAX,
        },
        "robots": arms,
        "wall_s": round(time.perf_counter() - t0, 1),
    }


# -- the page -------------------------------------------------------------------------------
def _list(values: Sequence[Any], fmt: str = ".3g") -> str:
    return ", ".join("—" if v is None else format(v, fmt) for v in values)


def _mdf(entries: Sequence[dict[str, Any] | None]) -> str:
    return ", ".join(
        "—" if m is None else op._size(m["mdf_95"], m["mdf_95_where"]) for m in entries
    )


def markdown(report: dict[str, Any]) -> str:
    """The report's tables: one row per arm, per-joint values in joint order."""
    st = report["settings"]
    counts = st["nominal_runs"] if isinstance(st["nominal_runs"], list) else [st["nominal_runs"]]
    runs = " or ".join(f"{n:,}" for n in counts)
    hours = " or ".join(f"{n * st['run_s'] / 3600:.3g}" for n in counts)
    each = "; the status column counts each arm's" if len(counts) > 1 else ""
    out = [
        f"Commit {report['commit']}, "
        + ", ".join(f"`{c}`" for c in report["command"].split(" + "))
        + (" (quick)" if report["quick"] else "")
        + f": per arm {runs} fault-free runs of {st['run_s']:g} s ({hours} h{each}), "
        f"{st['calibration_runs']} calibration runs, "
        + (
            "one fault run per size and joint"
            + (f" × {st['repeats']}" if st["repeats"] > 1 else "")
            + f" (onset {st['onset_s']:g} s, held {st['fault_s']:g} s)."
            if st.get("faults", True)
            else "no fault run."
        ),
        "",
        "| arm | commit | status (runs) | RMSE (mm) | at the limit, worst joint (%) "
        "| chatter (/s) | cond. | held-out RMS URDF → identified, per joint "
        "| false alarms / h [95 %] |",
        "|---|---|---|---|---|---|---|---|---|",
    ]
    for a in report["robots"]:
        ff, ident = a["fault_free"], a["identification"]
        status = ", ".join(f"{k} {v}" for k, v in ff["statuses"].items())
        sat = max(ff["saturation_share_max"])
        chat = max(ff["chatter_hz_max"])
        if "refused" in ident:
            cond, held = "—", "refused"
        else:
            x = ident["condition_number"]
            cond = f"{x:,.0f}" if x >= 100 else f"{x:.3g}"
            held = "; ".join(
                f"{u:.3g} → {i:.3g}" + ("" if ok else " ✗")
                for u, i, ok in zip(
                    ident["holdout_rms_urdf"],
                    ident["holdout_rms_identified"],
                    ident["better_than_urdf"],
                    strict=True,
                )
            )
        out.append(
            f"| {a['robot']} | {a.get('commit', report['commit'])} | {status} "
            f"| {ff['rmse_mm_mean']:.3g} | {100 * sat:.3g} "
            f"| {chat:.3g} | {cond} | {held} | {op._rate(a['false_alarms'].get('primary'))} |"
        )
    out += [
        "",
        "Minimum detectable fault per joint, 95 % within "
        f"{1e3 * report['deadline_s']:.0f} ms (≤: the smallest size tested already; —: no "
        "size tested), actuator bias in % of the joint's effort limit, sensor bias in mrad:",
        "",
        "| arm | actuator bias (% effort) | sensor bias (mrad) | targets missed | notes |",
        "|---|---|---|---|---|",
    ]
    for a in report["robots"]:
        t = targets(a)
        missed: list[str] = []
        notes: list[str] = []
        if t["saturation_joints"]:
            missed.append(f"saturated j{_list(t['saturation_joints'], 'd')}")
        if t["chatter_joints"]:
            missed.append(f"chatter j{_list(t['chatter_joints'], 'd')}")
        if t["identification_worse_joints"] == "refused":
            missed.append("identification refused")
        elif t["identification_worse_joints"]:
            missed.append(f"identification worse j{_list(t['identification_worse_joints'], 'd')}")
        if t["condition_ok"] is False:
            missed.append("condition number > 1,000")
        if t.get("false_alarms_ok") is False:
            missed.append("false alarms > 1/h")
        elif "false_alarms_ok" in t and t["false_alarms_ok"] is None:
            notes.append("≤ 1/h neither shown nor refuted (the interval holds 1/h)")
        if t["actuator_mdf_over_3pct_joints"]:  # None: not measured
            missed.append(f"actuator MDF > 3 % j{_list(t['actuator_mdf_over_3pct_joints'], 'd')}")
        for run in t["identification_runs_flagged"]:
            notes.append(f"identification run {run}")
        if "faults_from" in a:
            f = a["faults_from"]
            mode = "quick" if f["quick"] else "full"
            notes.append(
                f"MDFs: {mode} mode on {f['commit']}, {f['repeats']} run(s) per size and joint"
            )
        out.append(
            f"| {a['robot']} | {_mdf(a['mdf_actuator_bias'])} | {_mdf(a['mdf_sensor_bias'])} "
            f"| {'; '.join(missed) or 'none'} | {'; '.join(notes)} |"
        )
    out += _alarm_table(report)
    out.append("")
    return "\n".join(out)


def _alarm_table(report: dict[str, Any]) -> list[str]:
    """Per arm, each detector's false alarms and where the primary decision's were."""
    arms = [a for a in report["robots"] if "false_alarm_runs" in a]
    if not arms:
        return []
    names = list(dict.fromkeys(k for a in arms for k in a["false_alarms"] if k != "primary"))
    out = [
        "",
        "False alarms per detector on the fault-free runs (count in the hours the row rests "
        "on) and the primary decision's alarms, joint @ s into the run:",
        "",
        "| arm | " + " | ".join(names) + " | primary alarms |",
        "|---|" + "---|" * len(names) + "---|",
    ]
    for a in arms:
        where = [
            f"{j} @ {t:g}"
            for r in a["false_alarm_runs"]
            for j, t in zip(r["joints"], r["times"], strict=True)
        ]
        counts = [op._rate(a["false_alarms"].get(k)) for k in names]
        out.append(f"| {a['robot']} | " + " | ".join(counts) + f" | {', '.join(where) or '—'} |")
    return out


def write_page(page: Path, report: dict[str, Any]) -> None:
    """Replace what lies between the page's markers with the report's tables."""
    op.write_between(page, BEGIN, END, markdown(report))


def merge(reports: Sequence[dict[str, Any]]) -> dict[str, Any]:
    """One report of several (one arm each, say), in the order given.

    Their settings must agree but for ``nominal_runs`` (``--fault-free-hours``): each
    arm then keeps its own count (``nominal_runs`` in its entry) and the merged
    settings list the distinct counts in order.
    """
    first = dict(reports[0])

    def rest(st: dict[str, Any]) -> dict[str, Any]:
        return {k: v for k, v in st.items() if k != "nominal_runs"}

    for other in reports[1:]:
        if rest(other["settings"]) != rest(first["settings"]) or other["quick"] != first["quick"]:
            raise SystemExit("--from: the reports were made with different settings")
    counts = list(dict.fromkeys(rep["settings"]["nominal_runs"] for rep in reports))
    first["settings"] = {
        **first["settings"],
        "nominal_runs": counts[0] if len(counts) == 1 else counts,
    }
    first["robots"] = [
        {"commit": rep["commit"], "nominal_runs": rep["settings"]["nominal_runs"], **a}
        for rep in reports
        for a in rep["robots"]
    ]
    first["commit"] = ", ".join(dict.fromkeys(rep["commit"] for rep in reports))
    first["command"] = " + ".join(dict.fromkeys(rep["command"] for rep in reports))
    first["wall_s"] = round(sum(rep["wall_s"] for rep in reports), 1)
    return first


def with_faults(report: dict[str, Any], faults: dict[str, Any]) -> dict[str, Any]:
    """``report`` with the MDFs of ``faults`` for each arm that ran no fault grid.

    An arm takes the entries of the same arm in ``faults`` (another mode, say the quick
    one's fault grid), and ``faults_from`` states where they come from.
    """
    by = {a["robot"]: a for a in faults["robots"]}
    arms = []
    for a in report["robots"]:
        measured = any(m is not None for m in a["mdf_actuator_bias"] + a["mdf_sensor_bias"])
        other = by.get(a["robot"])
        if not measured and other is not None:
            st = faults["settings"]
            a = {
                **a,
                "mdf_actuator_bias": other["mdf_actuator_bias"],
                "mdf_sensor_bias": other["mdf_sensor_bias"],
                "faults_from": {
                    "commit": other.get("commit", faults["commit"]),
                    "quick": faults["quick"],
                    "repeats": st["repeats"],
                    "onset_s": st["onset_s"],
                    "fault_s": st["fault_s"],
                },
            }
        arms.append(a)
    return {**report, "robots": arms}


# -- main -----------------------------------------------------------------------------------
def main(argv: Sequence[str] | None = None) -> None:
    """Run the benchmark (or only render reports) and print the JSON."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    names = list(available_robots())
    parser.add_argument("--robot", nargs="+", default=None, choices=names, help="only these arms")
    parser.add_argument("--quick", action="store_true", help="the small version (minutes)")
    parser.add_argument("--seed", type=int, default=1, help="the seed (per arm: arm_seed)")
    parser.add_argument(
        "--fault-free-hours", type=float, default=None, metavar="H",
        help="the full mode's fault-free runs only, H hours of them per arm (no fault grid)",
    )  # fmt: skip
    parser.add_argument(
        "--out", type=Path, default=None, help="also write the JSON (with --from: merged) here"
    )
    parser.add_argument("--markdown", type=Path, default=None, help="page to write the tables in")
    parser.add_argument(
        "--from", dest="inputs", type=Path, nargs="+", default=None,
        help="render these JSON reports (merged, in order) instead of running",
    )  # fmt: skip
    parser.add_argument(
        "--faults-from", type=Path, default=None, metavar="JSON",
        help="with --from: the MDFs of arms that ran no fault grid, from this report",
    )  # fmt: skip
    args = parser.parse_args(argv)
    if args.inputs:
        report = merge([json.loads(p.read_text(encoding="utf-8")) for p in args.inputs])
        if args.faults_from is not None:
            report = with_faults(report, json.loads(args.faults_from.read_text(encoding="utf-8")))
    else:
        report = run(args.robot or names, args.quick, args.seed, args.fault_free_hours)
        print(json.dumps(report, indent=1))
    if args.out is not None:
        args.out.write_text(json.dumps(report, indent=1) + "\n", encoding="utf-8")
    if args.markdown is not None:
        write_page(args.markdown, report)


if __name__ == "__main__":
    main()
