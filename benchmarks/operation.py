"""The diagnosis in operation: fitted on one motion, scored on motions it never saw (prints JSON).

Runs the operation campaign of a robot (``datasets/campaigns/<robot>-operation.toml``):
the model is identified, the Kalman intensity fitted and the detector thresholds
calibrated once on the campaign's ``fit`` scenario (the shipped task motion), as
``fdi campaign run`` does (:mod:`fdi.campaign.fits`: one ``fdi.fit``), then every run
of every motion family (:mod:`fdi.campaign.families`) is simulated on that fit, each
with its own noise
seed, and scored by the runs themselves (:func:`fdi.analysis.scoring.diagnosis_metrics`).

Printed per motion family:

- false alarms per hour of fault-free operation, of the run's decision (``primary``:
  the primary detector and the validity check) and of each detector, with the exact
  (Garwood) 95 % interval (:func:`fdi.analysis.evaluation.false_alarm_rate`); the
  exposure is each run's fault-free time (the payload family's: its runs' time outside
  the payload window and its settling margin);
- per fault type, the share of faults detected within the deadline (200 ms after
  onset) with its Wilson 95 % interval (:func:`fdi.analysis.evaluation.detection_probability`),
  the share detected at all while active, and the delays of the detections;
- per fault type and joint the minimum detectable fault: the size from which the
  share detected within the deadline stays at or above 95 % (and 50 %), interpolated
  in log size (:func:`fdi.analysis.pooling.size_at`), ``≤`` the smallest size when
  that one reaches it already, ``—`` when no size tested does; actuator bias and
  external step in % of the joint's effort limit, sensor bias in mrad, loss of
  effectiveness in %, a tip collision in N;
- class isolation of the detected faults, the classes the residuals cannot tell
  apart (:data:`fdi.analysis.confusion.NON_ISOLABLE_CLASSES`) counted as one, with
  Wilson 95 % intervals, per family and pooled (:mod:`operation_isolation`): over
  every detected size; at the sizes at or above twice the type's and joint's 95 %
  MDF (the target's rule), per type too; at the first such grid size; low-confidence
  decisions counted apart, detected faults named no class as not isolated, and each
  detected fault isolated outside its group or low confidence listed (``misses``).

``--hours`` sets the fault-free hours per family (default 10); ``--quick`` makes a
small version (0.25 h per family, one onset per fault size, 10 payload runs);
``--families`` runs only the named ones; ``--fault-free-only`` runs only the fault-free
runs (no fault grid, no family of faulty runs only, e.g. ``payload``), for long
false-alarm measurements, and its page section is one table of false alarms per family
and pooled, with the hours and the joints and runs the decision's alarms are on
(:func:`alarm_breakdown`; fault-free-only reports of one run set split by
``--families`` are joined: :func:`combined`); ``--diagnosis`` merges one or more TOML
files' ``[diagnosis]`` tables over the campaign's, in order, and ``--training-seed N``
sets ``[diagnosis.training] seed`` after them (another draw of the fit's training runs:
:func:`diagnosis_overrides`); ``--markdown PAGE`` writes
the tables of one or more reports (``--from`` JSON files, or this run's) between the
markers of a page (``docs/operation.md``).
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import math
import platform
import subprocess
import sys
import tempfile
import time
from collections import defaultdict
from collections.abc import Iterable, Iterator, Sequence
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

import fdi
from fdi._config import read_toml, to_dict
from fdi.analysis.confusion import same_group
from fdi.analysis.evaluation import delays, detection_probability, false_alarm_rate
from fdi.analysis.pooling import size_at
from fdi.campaign import load_campaign, make_plan
from fdi.campaign.families import merged
from fdi.campaign.fits import CampaignFits, fit_campaign
from fdi.campaign.plan import CampaignPlan
from fdi.campaign.spec import CampaignSpec, NominalSpec
from fdi.detect.calibration_set import CalibrationSet
from fdi.monitor.threshold_sanity import threshold_outliers
from fdi.records import Event

sys.path.insert(0, str(Path(__file__).resolve().parent))
from operation_isolation import isolation_markdown, isolation_table, pooled  # noqa: E402

#: Detection deadline after onset, s.
DEADLINE = 0.2
LEVELS = (0.5, 0.95)
CHUNK = 128
QUICK_HOURS = 0.25
QUICK_PAYLOAD_RUNS = 10
#: How a fault type's size is shown: (unit label, factor from the campaign's level).
DISPLAY = {
    "actuator_bias": ("% effort", 100.0),
    "external_step": ("% effort", 100.0),
    "sensor_bias": ("mrad", 1000.0),
    "loss_of_effectiveness": ("%", 100.0),
    "collision": ("N", 1.0),
    "payload": ("kg", 1.0),
}
BEGIN, END = "<!-- operation:begin -->", "<!-- operation:end -->"
#: Fault types acting on a link or the tool: scored without a joint.
_NO_JOINT = ("collision", "payload")


# -- the campaign ---------------------------------------------------------------------------
def operation_spec(
    robot: str,
    hours: float,
    seed: int | None,
    quick: bool,
    only: Sequence[str] | None = None,
    diagnosis: dict[str, Any] | None = None,
    fault_free: bool = False,
) -> CampaignSpec:
    """The robot's operation campaign with ``hours`` of fault-free runs per family.

    ``quick`` keeps one onset per fault size and 10 payload runs; ``only`` keeps the
    named families; ``diagnosis`` is a table merged over the campaign's ``[diagnosis]``
    (e.g. the motion-robust options of ``docs/robustness.md``); ``fault_free`` drops
    every fault grid and the families that hold no fault-free runs.

    Raises:
        SystemExit: On a family ``only`` names that the campaign does not have.
    """
    spec = load_campaign(f"{robot}-operation")
    run_s = float(spec.duration or 10.0)
    runs = max(1, math.ceil(hours * 3600.0 / run_s - 1e-9))
    have = spec.families or {}
    unknown = sorted(set(only or ()) - set(have))
    if unknown:
        raise SystemExit(f"{spec.source}: no family {unknown[0]!r}; valid: {', '.join(have)}")
    families = {}
    for name, fam in have.items():
        if only and name not in only:
            continue
        nominal = fam.nominal
        if fault_free and nominal is not None and nominal.runs == 0:
            continue  # a family of faulty runs only (the payload's)
        if nominal is None or nominal.runs > 0:
            nominal = NominalSpec(runs=runs)
        faults = None if fault_free else fam.faults
        if quick and faults is not None:
            faults = dataclasses.replace(
                faults, repeats=min(faults.repeats, QUICK_PAYLOAD_RUNS), onsets=1
            )
        families[name] = dataclasses.replace(fam, nominal=nominal, faults=faults)
    grid = None if fault_free else spec.faults
    if quick and grid is not None:
        grid = dataclasses.replace(grid, onsets=1)
    return dataclasses.replace(
        spec,
        seed=spec.seed if seed is None else seed,
        nominal=NominalSpec(runs=runs),
        faults=grid,
        families=families,
        diagnosis=merged(spec.diagnosis or {}, diagnosis) if diagnosis else spec.diagnosis,
    )


def fitted(plan: CampaignPlan, root: Path) -> CampaignFits:
    """The model, the intensity and the thresholds fitted on the plan's ``fit``, per run."""
    return fit_campaign(plan, root)


def simulate(fits: CampaignFits) -> Iterator[dict[str, Any]]:
    """One row per run: its facts and the scores it holds, the series dropped."""
    runs = list(fits.plan.runs)
    primary = fits.plan.fit.diagnosis.primary if fits.plan.fit is not None else None
    for k in range(0, len(runs), CHUNK):
        part = runs[k : k + CHUNK]
        batch = fdi.simulate(
            [r.scenario for r in part],
            batch_size=CHUNK,
            fitted=[fits.fitted[r.run_id] for r in part],
        )
        for planned, run in zip(part, batch, strict=True):
            yield row_of(planned.facts, run.status, run.metrics, run.events, primary)


def row_of(
    facts: dict[str, Any],
    status: str,
    metrics: dict[str, Any],
    events: Sequence[Event] = (),
    primary: str | None = None,
) -> dict[str, Any]:
    """What the report needs of one run: family, fault facts, alarms and its one fault's score.

    With the run's ``events`` and the ``primary`` detector's name, each false alarm's
    ``channels`` entry is the statistic column of the primary detector's detection at
    its time (``"consistency:elbow"``, ``"residual:shoulder"``; ``""`` when none is at
    that time, e.g. an alarm of the validity check).
    """
    times = [float(t) for t in metrics["false_alarms"].get("times", ())]
    row: dict[str, Any] = {
        "run": facts["run_id"],
        "family": facts.get("family"),
        "status": status,
        "fault": facts["fault"],
        "fault_free_s": float(metrics["false_alarms"]["fault_free_s"]),
        "false_alarms": {"primary": int(metrics["false_alarms"]["count"])},
        "entry": None,
        # where and when the decision's false alarms are: URDF joint names, s into the run
        "alarms": {
            "joints": [str(j) for j in metrics["false_alarms"].get("joints", ())],
            "times": [round(t, 3) for t in times],
        },
    }
    if primary is not None:
        found = {
            float(e.time): e.channel or ""
            for e in reversed(events)
            if e.kind == "detection" and e.detector == primary
        }
        row["alarms"]["channels"] = [found.get(t, "") for t in times]
    for name, d in (metrics.get("detectors") or {}).items():
        row["false_alarms"][name] = int(d["false_alarms"])
    if facts["fault"] is not None:
        (e,) = metrics["diagnosis"]
        keep = ("detected", "delay", "isolated_class", "class_correct", "joint_correct")
        row["entry"] = {k: e[k] for k in (*keep, "fault_class")}
        # how sure the isolation was (fdi.isolate.confidence) and the joint it named
        for k in ("isolated_joint", "confidence", "margin", "low_confidence"):
            row["entry"][k] = e.get(k)
    return row


# -- the scores (pure functions of the rows) ---------------------------------------------
def false_alarm_table(rows: Sequence[dict[str, Any]], detectors: Sequence[str]) -> dict[str, Any]:
    """False alarms per hour per detector (and ``primary``) over the rows' fault-free time.

    The rows of fault-free runs count when there are any; else (a family of faulty
    runs only) every row's fault-free time does. Each entry: ``runs``, ``hours``,
    ``false_alarms``, ``per_hour`` and ``per_hour_95`` (exact Poisson interval).
    """
    free = [r for r in rows if r["fault"] is None] or list(rows)
    frame = pd.DataFrame(
        [
            dict(
                detector=name,
                factor=1.0,
                run=r["run"],
                faulty=False,
                hours=r["fault_free_s"] / 3600.0,
                false_alarms=r["false_alarms"].get(name, 0),
            )
            for r in free
            for name in ("primary", *detectors)
        ]
    )
    out: dict[str, Any] = {}
    if frame.empty:
        return out
    for rec in false_alarm_rate(frame).to_dict("records"):
        out[rec["detector"]] = {
            "runs": int(rec["n_runs"]),
            "hours": _r(rec["hours"]),
            "false_alarms": int(rec["false_alarms"]),
            "per_hour": _r(rec["rate_per_hour"]),
            "per_hour_95": [_r(rec["lower"]), _r(rec["upper"])],
        }
    return {k: out[k] for k in ("primary", *detectors) if k in out}


def alarm_breakdown(rows: Sequence[dict[str, Any]]) -> dict[str, Any]:
    """Where the decision's false alarms fall, over the rows :func:`false_alarm_table` counts.

    ``by_joint``: alarms per URDF joint name, most first; ``by_channel`` (rows that have
    the alarms' ``channels``): alarms per primary statistic column; ``by_second``: alarms per
    whole second of run time (index ``k``: ``k <= t < k + 1`` s); ``runs_with_alarms``
    of ``runs``; ``most_in_one_run``. Rows without the alarms' joints and times (reports
    of an older benchmark) are left out; ``{}`` when none has them.
    """
    free = [r for r in rows if r["fault"] is None] or list(rows)
    have = [r for r in free if "alarms" in r]
    if not have:
        return {}
    joints: dict[str, int] = defaultdict(int)
    seconds: dict[int, int] = defaultdict(int)
    channels: dict[str, int] = defaultdict(int)
    for r in have:
        for j in r["alarms"]["joints"]:
            joints[j] += 1
        for c in r["alarms"].get("channels", ()):
            channels[c] += 1
        for t in r["alarms"]["times"]:
            seconds[int(math.floor(t))] += 1
    per_run = [len(r["alarms"]["times"]) for r in have]
    last = max(seconds, default=-1)
    out = {
        "runs": len(have),
        "runs_with_alarms": sum(n > 0 for n in per_run),
        "most_in_one_run": max(per_run, default=0),
        "by_joint": _most_first(joints),
        "by_second": [seconds.get(k, 0) for k in range(last + 1)],
    }
    if any("channels" in r["alarms"] for r in have):
        out["by_channel"] = _most_first(channels)
    return out


def _most_first(counts: dict[str, int]) -> dict[str, int]:
    return dict(sorted(counts.items(), key=lambda kv: (-kv[1], kv[0])))


def pooled_breakdown(parts: Iterable[dict[str, Any]]) -> dict[str, Any]:
    """The :func:`alarm_breakdown`s of disjoint run sets summed into one (``{}`` if none)."""
    parts = [p for p in parts if p]
    if not parts:
        return {}
    joints: dict[str, int] = defaultdict(int)
    channels: dict[str, int] = defaultdict(int)
    width = max(len(p["by_second"]) for p in parts)
    seconds = [0] * width
    for p in parts:
        for j, n in p["by_joint"].items():
            joints[j] += n
        for c, n in p.get("by_channel", {}).items():
            channels[c] += n
        for k, n in enumerate(p["by_second"]):
            seconds[k] += n
    out = {
        "runs": sum(p["runs"] for p in parts),
        "runs_with_alarms": sum(p["runs_with_alarms"] for p in parts),
        "most_in_one_run": max(p["most_in_one_run"] for p in parts),
        "by_joint": _most_first(joints),
        "by_second": seconds,
    }
    if all("by_channel" in p for p in parts):
        out["by_channel"] = _most_first(channels)
    return out


def fault_frame(rows: Iterable[dict[str, Any]], deadline: float = DEADLINE) -> pd.DataFrame:
    """One row per faulty run: type, joint, size level, and ``detected`` within ``deadline``.

    ``detected_at_all`` is the run's own detection (any time the fault is active);
    ``detected`` and ``in_time`` (the column :func:`detection_probability` counts)
    require its delay to be at most ``deadline`` s.
    """
    out = []
    for r in rows:
        f, e = r["fault"], r["entry"]
        if f is None or e is None:
            continue
        # a force at the tool, a payload: no joint of their own (the facts name the sizing one)
        joint = None if f["type"] in _NO_JOINT else f["joint"]
        delay = math.nan if e["delay"] is None else float(e["delay"])
        out.append(
            dict(
                detector="primary",
                run=r["run"],
                type=f["type"],
                fault_class=f["class"],
                joint=joint or 0,
                size=float(f["size_level"] if f["size_level"] is not None else f["size"]),
                detected_at_all=bool(e["detected"]),
                detected=bool(e["detected"]) and delay <= deadline + 1e-9,
                in_time=bool(e["detected"]) and delay <= deadline + 1e-9,
                delay=delay,
                class_ok=_class_ok(f["class"], e["isolated_class"]) if e["detected"] else None,
                isolated_class=e["isolated_class"],
                isolated_joint=e.get("isolated_joint"),
                # a fault on one joint: its isolation named that joint (not isolated: no)
                joint_ok=None if joint is None else bool(e["joint_correct"]),
                confidence=e.get("confidence"),
                margin=e.get("margin"),
                low_confidence=bool(e.get("low_confidence") or False),
            )
        )
    columns = ["detector", "run", "type", "fault_class", "joint", "size"]
    columns += ["detected_at_all", "detected", "in_time", "delay", "class_ok"]
    columns += ["isolated_class", "isolated_joint", "joint_ok", "confidence", "margin"]
    columns += ["low_confidence"]
    return pd.DataFrame(out, columns=columns)


def _class_ok(true: str, isolated: str | None) -> bool:
    """Whether the isolated class is the true one or one the residuals cannot tell from it."""
    return same_group(true, isolated)


def detection_table(faults: pd.DataFrame) -> dict[str, Any]:
    """Per fault type: detected within the deadline (Wilson 95 %), at all, and the delays (ms)."""
    if faults.empty:
        return {}
    within = detection_probability(faults, by=["type"])
    at_all = faults.groupby("type")["detected_at_all"].mean()
    found = faults.assign(detected=faults["detected_at_all"])
    d = delays(found, by=["type"]).set_index("type") if found["detected"].any() else None
    out: dict[str, Any] = {}
    for rec in within.to_dict("records"):
        t = rec["type"]
        out[t] = {
            "runs": int(rec["n"]),
            "within_deadline": int(rec["detected"]),
            "rate": _r(rec["probability"]),
            "rate_95": [_r(rec["lower"]), _r(rec["upper"])],
            "detected_at_all": _r(float(at_all[t])),
            "median_delay_ms": None
            if d is None or t not in d.index
            else _r(1e3 * float(d.loc[t, "median"])),
            "p90_delay_ms": None if d is None or t not in d.index else _r(1e3 * d.loc[t, "p90"]),
        }
    return out


def mdf_table(faults: pd.DataFrame) -> list[dict[str, Any]]:
    """Per type and joint: the detection curve and the sizes at 50 % and 95 % (display units).

    ``where`` of each size is :func:`~fdi.analysis.pooling.size_at`'s: ``interpolated``,
    ``below_grid`` (shown ``≤``) or ``above_grid`` (``—``).
    """
    rows = []
    sized = faults[faults["type"].isin([t for t in DISPLAY if t != "payload"])]
    for (kind, joint), grp in sized.groupby(["type", "joint"], sort=False):
        unit, factor = DISPLAY[kind]
        curve = grp.groupby("size")["detected"].agg(["mean", "size"]).sort_index()
        sizes = curve.index.to_numpy(dtype=float)
        p = curve["mean"].to_numpy(dtype=float)
        row: dict[str, Any] = dict(
            type=kind,
            joint=None if joint in (0, None, "none") else joint,
            unit=unit,
            sizes=[_r(factor * s) for s in sizes],
            p_within_deadline=[round(float(x), 3) for x in p],
            runs_per_size=int(curve["size"].min()),
        )
        for level in LEVELS:
            x, where = size_at(sizes, p, level)
            tag = f"{round(level * 100)}"
            row[f"mdf_{tag}"] = None if x is None else _r(factor * x)
            row[f"mdf_{tag}_where"] = where
        x95 = row["mdf_95"]
        above = sizes[sizes * factor >= 2.0 * x95 * (1 - 1e-9)] if x95 is not None else sizes[:0]
        if above.size:
            at = grp[(grp["size"] == above[0]) & grp["detected_at_all"]]
            row["isolation_at_2x_mdf_95"] = {
                "size": _r(factor * float(above[0])),
                "n_detected": len(at),
                "class_accuracy": _r(float(at["class_ok"].mean())) if len(at) else None,
                "low_confidence": int(at["low_confidence"].sum()),
            }
        rows.append(row)
    return rows


def family_report(rows: Sequence[dict[str, Any]], detectors: Sequence[str]) -> dict[str, Any]:
    """Every score of one family's rows."""
    faults = fault_frame(rows)
    return {
        "runs_fault_free": sum(r["fault"] is None for r in rows),
        "runs_faulty": sum(r["fault"] is not None for r in rows),
        "runs_not_ok": sum(r["status"] != "ok" for r in rows),
        "false_alarms": false_alarm_table(rows, detectors),
        "primary_alarms": alarm_breakdown(rows),
        "detection": detection_table(faults),
        "mdf": mdf_table(faults),
        "isolation": isolation_table(faults),
    }


def combined(reports: Sequence[dict[str, Any]]) -> list[dict[str, Any]]:
    """The reports with the fault-free-only ones of one run set joined into one.

    Fault-free-only reports of the same robot, diagnosis overrides and seed, run on
    one commit or on commits whose ``fdi/`` and ``datasets/`` trees are equal
    (:func:`_same_code`), become one report (one family set each, run by separate
    commands; every run's seed comes from its family and index, so the split does not
    change a run): their families in order, the pooled false alarms summed over them
    with the exact (Garwood) 95 % interval (:func:`fdi.detect.rates.poisson_interval`),
    the commands joined by ``;``, the commits by ``, ``, the wall times summed,
    ``hours_per_family`` the list of the reports' hours when they differ. Any other
    report is kept.

    Raises:
        SystemExit: If two joined reports hold the same family.
    """
    from fdi.detect.rates import poisson_interval

    out: list[dict[str, Any]] = []
    groups: dict[tuple[Any, ...], list[dict[str, Any]]] = {}
    for rep in reports:
        if not rep.get("fault_free_only"):
            out.append(rep)
            continue
        key = (rep["robot"], json.dumps(rep["diagnosis_overrides"], sort_keys=True), rep["seed"])
        same = groups.setdefault(key, [])
        into = next(
            (g for g in same if all(_same_code(c, rep["commit"]) for c in g["commits"])), None
        )
        if into is None:
            into = {**rep, "families": {}, "commands": [], "commits": [], "wall_s": 0.0}
            same.append(into)
            out.append(into)
        if rep["commit"] not in into["commits"]:
            into["commits"].append(rep["commit"])
        into["commit"] = ", ".join(into["commits"])
        for name, fam in rep["families"].items():
            if name in into["families"]:
                raise SystemExit(f"family {name!r} is in two reports of {rep['robot']}")
            into["families"][name] = fam
        into["commands"].append(rep["command"])
        into["command"] = "; ".join(into["commands"])
        into["wall_s"] += rep["wall_s"]
        hours = [*np.atleast_1d(into["hours_per_family"]), rep["hours_per_family"]]
        hours = sorted(set(hours), reverse=True)
        into["hours_per_family"] = hours[0] if len(hours) == 1 else hours
    for into in (g for same in groups.values() for g in same):
        pooled: dict[str, Any] = {}
        for name in ("primary", *into["detectors"]):
            fams = into["families"].values()
            entries = [f["false_alarms"][name] for f in fams if name in f["false_alarms"]]
            runs = sum(e["runs"] for e in entries)
            hours = sum(e["hours"] for e in entries)
            count = sum(e["false_alarms"] for e in entries)
            if not hours > 0:
                continue
            lo, hi = poisson_interval(count, hours)
            pooled[name] = {
                "runs": runs,
                "hours": _r(hours),
                "false_alarms": count,
                "per_hour": _r(count / hours),
                "per_hour_95": [_r(lo), _r(hi)],
            }
        into["fault_free_pooled"] = pooled
        into["fault_free_pooled_alarms"] = pooled_breakdown(
            f.get("primary_alarms") or {} for f in into["families"].values()
        )
    return out


def _thresholds(cal: CalibrationSet | None, detector: str) -> dict[str, Any]:
    """The calibrated threshold of ``detector`` per channel in the fitted set (``{}``)."""
    if cal is None or detector not in cal.detectors:
        return {}
    got = cal.detectors[detector]
    value = getattr(got.detector, "threshold", None)
    if value is None:
        return {}
    values = [_r(x) for x in np.atleast_1d(np.asarray(value, dtype=float))]
    names = list(got.joint_names) or [str(k) for k in range(len(values))]
    return dict(zip(names, values, strict=False))


def _same_code(a: str, b: str) -> bool:
    """Whether two reports' commits run the same toolkit and campaigns.

    Equal names are; else both must be clean commits of this checkout whose ``fdi/``
    and ``datasets/`` trees are equal (``git diff --quiet a b -- fdi datasets``).
    """
    if a == b:
        return True
    if "dirty" in a or "dirty" in b or "unknown" in (a, b):
        return False
    where = Path(__file__).resolve().parent
    cmd = ["git", "diff", "--quiet", a, b, "--", "fdi", "datasets"]
    try:
        done = subprocess.run(cmd, capture_output=True, cwd=where.parent, check=False)
    except OSError:
        return False
    return done.returncode == 0


def _r(x: Any, nd: int = 4) -> float | None:
    if x is None:
        return None
    x = float(x)
    return None if not math.isfinite(x) else float(f"{x:.{nd}g}")


def _commit() -> str:
    """``git rev-parse --short HEAD`` of the checkout, ``-dirty`` with uncommitted changes."""

    def git(*args: str) -> str:
        where = Path(__file__).resolve().parent
        out = subprocess.run(["git", *args], capture_output=True, text=True, check=True, cwd=where)
        return out.stdout.strip()

    try:
        dirty = git("status", "--porcelain", "--untracked-files=no")
        return git("rev-parse", "--short", "HEAD") + ("-dirty" if dirty else "")
    except (OSError, subprocess.CalledProcessError):
        return "unknown"


# -- the page -----------------------------------------------------------------------------
def _size(x: float | None, where: str) -> str:
    if x is None:
        return "—"
    return f"≤ {x:.3g}" if where == "below_grid" else f"{x:.3g}"


def _rate(entry: dict[str, Any] | None) -> str:
    if not entry:
        return "—"
    lo, hi = entry["per_hour_95"]
    count = f"{entry['false_alarms']} in {entry['hours']:.3g} h"
    return f"{entry['per_hour']:.3g} [{lo:.3g}, {hi:.3g}] ({count})"


def markdown(reports: Sequence[dict[str, Any]]) -> str:
    """The tables of the reports, one section per robot."""
    out: list[str] = []
    for rep in reports:
        if rep.get("fault_free_only"):
            out += fault_free_markdown(rep)
            continue
        out += [
            f"### {rep['robot']} (commit {rep['commit']}, {rep['command']})",
            "",
            f"Fitted on `{rep['fit']['scenario']}`; primary detector `{rep['primary']}`; "
            f"deadline {1e3 * rep['deadline_s']:.0f} ms; "
            + (
                f"{rep['hours_per_family']:g} h of fault-free runs per family"
                if any(f["runs_fault_free"] for f in rep["families"].values())
                else "no fault-free runs (the alarms count over the faulty runs' fault-free "
                "time: outside each fault's active window up to a re-basing, its release "
                "window and their settling margins)"
            )
            + (" (quick)" if rep["quick"] else "")
            + _kalman_note(rep["fit"].get("kalman"))
            + ".",
            "",
            "| family | false alarms / h, primary [95 %] | "
            + " | ".join(f"{d} / h" for d in rep["detectors"])
            + " | class isolation |",
            "|---|---|" + "---|" * len(rep["detectors"]) + "---|",
        ]
        for name, fam in rep["families"].items():
            fa = fam["false_alarms"]
            iso = fam["isolation"]
            acc = "—" if iso["class_accuracy"] is None else f"{iso['class_accuracy']:.2f}"
            out.append(
                f"| {name} | {_rate(fa.get('primary'))} | "
                + " | ".join(
                    "—" if d not in fa else f"{fa[d]['per_hour']:.3g}" for d in rep["detectors"]
                )
                + f" | {acc} (n = {iso['n_detected']}) |"
            )
        out += [
            "",
            "Detected within the deadline [Wilson 95 %], detected at all, median delay:",
            "",
        ]
        types = sorted({t for fam in rep["families"].values() for t in fam["detection"]})
        out += ["| family | " + " | ".join(types) + " |", "|---|" + "---|" * len(types)]
        for name, fam in rep["families"].items():
            cells = []
            for t in types:
                d = fam["detection"].get(t)
                if d is None:
                    cells.append("")
                    continue
                lo, hi = d["rate_95"]
                delay = "—" if d["median_delay_ms"] is None else f"{d['median_delay_ms']:.3g} ms"
                cells.append(
                    f"{d['rate']:.2f} [{lo:.2f}, {hi:.2f}]; {d['detected_at_all']:.2f}; {delay}"
                )
            out.append(f"| {name} | " + " | ".join(cells) + " |")
        keys: dict[tuple[str, str | None], str] = {}
        for fam in rep["families"].values():
            for m in fam["mdf"]:
                keys[m["type"], None if m["type"] in _NO_JOINT else m["joint"]] = m["unit"]
        cols = list(keys)
        if not cols:  # no sized fault (a payload family only)
            out.append("")
            out += isolation_markdown(rep)
            continue
        per_size = [m["runs_per_size"] for fam in rep["families"].values() for m in fam["mdf"]]
        out += [
            "",
            "Minimum detectable fault, 95 % within the deadline (≤: the smallest size tested "
            f"already; —: no size tested; {min(per_size, default=0)} or more runs per size):",
            "",
            "| family | "
            + " | ".join(
                f"{t} {_joint(j)} ({u})" if j else f"{t} ({u})" for (t, j), u in keys.items()
            )
            + " |",
            "|---|" + "---|" * len(cols),
        ]
        for name, fam in rep["families"].items():
            by = {
                (m["type"], None if m["type"] in _NO_JOINT else m["joint"]): m for m in fam["mdf"]
            }
            cells = [_size(by[k]["mdf_95"], by[k]["mdf_95_where"]) if k in by else "" for k in cols]
            out.append(f"| {name} | " + " | ".join(cells) + " |")
        out.append("")
        out += isolation_markdown(rep)
    return "\n".join(out)


def fault_free_markdown(rep: dict[str, Any]) -> list[str]:
    """The section of a fault-free-only report: false alarms per family and pooled."""
    pooled = rep["fault_free_pooled"].get("primary") or {}
    breakdown = any(f.get("primary_alarms") for f in rep["families"].values())
    out = [
        f"### {rep['robot']}: {pooled.get('hours', 0):g} h of fault-free operation "
        f"(commit {rep['commit']}, {rep['command']})",
        "",
        f"Fitted on `{rep['fit']['scenario']}`; primary detector `{rep['primary']}`; "
        f"{_hours(rep['hours_per_family'])} h of fault-free {rep['run_s']:g} s runs per family, "
        f"{len(rep['families'])} famil{'y' if len(rep['families']) == 1 else 'ies'}; "
        "diagnosis overrides: "
        + (", ".join(_override(k, v) for k, v in rep["diagnosis_overrides"].items()) or "none")
        + _kalman_note(rep["fit"].get("kalman"))
        + f"; {rep['wall_s']:.0f} s wall.",
        "",
        "| family | runs | hours | false alarms / h, primary [95 %] | "
        + " | ".join(f"{d} / h" for d in rep["detectors"])
        + (" | primary alarms by joint; runs with any |" if breakdown else " |"),
        "|---|---|---|---|" + "---|" * (len(rep["detectors"]) + breakdown),
    ]
    rows = [(n, f["false_alarms"], f.get("primary_alarms")) for n, f in rep["families"].items()]
    rows.append(("**pooled**", rep["fault_free_pooled"], rep.get("fault_free_pooled_alarms")))
    for name, fa, where in rows:
        p = fa.get("primary") or {}
        out.append(
            f"| {name} | {p.get('runs', 0)} | {p.get('hours', 0):.4g} | {_rate(p)} | "
            + " | ".join("—" if d not in fa else _rate(fa[d]) for d in rep["detectors"])
            + (f" | {_where(where)} |" if breakdown else " |")
        )
    out.append("")
    return out


def _joint(j: str | int) -> str:
    """A joint's column name: its URDF name, or ``j1`` for a 1-based index (older reports)."""
    return f"j{j}" if isinstance(j, int) else str(j)


def _where(b: dict[str, Any] | None) -> str:
    """Joints and runs of a :func:`alarm_breakdown`: ``elbow 12, shoulder 1; 9 of 540 runs``."""
    if not b:
        return "—"
    joints = ", ".join(f"{j} {n}" for j, n in b["by_joint"].items()) or "none"
    most = f", ≤ {b['most_in_one_run']} in one" if b["most_in_one_run"] > 1 else ""
    return f"{joints}; {b['runs_with_alarms']} of {b['runs']} runs{most}"


def _override(key: str, value: Any) -> str:
    """One ``--diagnosis`` override: a table by its name, a value with it."""
    return f"`[diagnosis.{key}]`" if isinstance(value, dict) else f"`{key} = {json.dumps(value)}`"


def _hours(hours: float | list[float]) -> str:
    """Hours per family: one value, or those of joined reports (``1.5 or 0.5``)."""
    return " or ".join(f"{h:g}" for h in np.atleast_1d(hours))


def _kalman_note(kalman: dict[str, Any] | None) -> str:
    """The Kalman intensity the runs used and whether the torque noise was an input noise."""
    if not kalman:
        return ""
    q_d = kalman["disturbance_intensity"]
    text = ", ".join(f"{x:.3g}" for x in q_d) if isinstance(q_d, list) else f"{q_d:.3g}"
    term = "with" if kalman.get("input_noise", False) else "without"
    return f"; Kalman intensity {text} (N·m)²/s, {term} the torque noise as an input noise"


def write_between(page: Path, begin: str, end: str, body: str) -> None:
    """Replace what lies between the markers ``begin`` and ``end`` of ``page`` with ``body``."""
    text = page.read_text(encoding="utf-8")
    if begin not in text or end not in text:
        raise SystemExit(f"{page}: needs the markers {begin} and {end}")
    head, rest = text.split(begin, 1)
    _, tail = rest.split(end, 1)
    page.write_text(f"{head}{begin}\n{body}{end}{tail}", encoding="utf-8")


def write_page(page: Path, reports: Sequence[dict[str, Any]]) -> None:
    """Replace what lies between the page's markers with the reports' tables."""
    write_between(page, BEGIN, END, markdown(reports))


# -- main ---------------------------------------------------------------------------------
def diagnosis_overrides(
    paths: Sequence[Path], training_seed: int | None = None
) -> dict[str, Any] | None:
    """The ``[diagnosis]`` tables of ``paths`` merged in order, then the training draw.

    ``training_seed`` is ``[diagnosis.training] seed`` (0: the fit's own draw of its
    training runs' noise seeds, another value another draw,
    :func:`fdi.sim.training.training_seeds`), merged last so that it wins over a file's;
    the other training keys keep the files' or the campaign's values. ``None`` when
    there is nothing to merge.

    Raises:
        SystemExit: On a negative ``training_seed``.
    """
    extra: dict[str, Any] | None = None
    for path in paths:
        extra = merged(extra or {}, read_toml(path).get("diagnosis") or {})
    if training_seed is not None:
        if training_seed < 0:
            raise SystemExit(f"--training-seed must be >= 0, got {training_seed}")
        extra = merged(extra or {}, {"training": {"seed": training_seed}})
    return extra


def run(
    robot: str,
    hours: float,
    seed: int | None,
    quick: bool,
    only: Sequence[str] | None = None,
    diagnosis: dict[str, Any] | None = None,
    fault_free: bool = False,
) -> dict[str, Any]:
    """Fit, simulate every family (or those ``only`` names) and score it; the JSON report.

    ``fault_free`` runs the fault-free runs only (:func:`operation_spec`).
    """
    t0 = time.perf_counter()
    commit = _commit()  # the code that runs, not the checkout's state at the end
    spec = operation_spec(robot, hours, seed, quick, only, diagnosis, fault_free)
    with tempfile.TemporaryDirectory() as tmp:
        fits = fitted(make_plan(spec), Path(tmp))
        plan = fits.plan
        t_fit = time.perf_counter() - t0
        fit = plan.fit
        if fit is None:  # the operation campaigns name one
            raise SystemExit(f"{spec.source}: names no fit scenario")
        detectors = list(fit.diagnosis.detector_names)
        # the Kalman settings the runs use, with the intensity fitted on the fit scenario
        first = next(iter(plan.runs))
        got = fits.fitted[first.run_id]
        kalman = to_dict(first.scenario.diagnosis.kalman)
        q_d = got.intensity
        kalman["disturbance_intensity"] = list(q_d) if isinstance(q_d, tuple) else q_d
        # the normalisation the runs use (its coefficients fitted when the fit fits them)
        # and the primary detector's thresholds per channel, as calibrated
        normalisation = to_dict(got.normalisation or first.scenario.diagnosis.normalisation)
        thresholds = _thresholds(got.calibration, fit.diagnosis.primary)
        by_family: dict[str, list[dict[str, Any]]] = defaultdict(list)
        for row in simulate(fits):
            by_family[row["family"]].append(row)
    families = {}
    for name, fam in (spec.families or {}).items():
        families[name] = {
            "description": fam.description,
            **family_report(by_family[name], detectors),
        }
    unseen = [r for rows in by_family.values() for r in rows if r["fault"] is None]
    return {
        "benchmark": "operation",
        "commit": commit,
        "command": " ".join(["python", *sys.argv]),
        "python": platform.python_version(),
        "robot": robot,
        "campaign": spec.name,
        "quick": quick,
        "fault_free_only": fault_free,
        "diagnosis_overrides": diagnosis or {},
        "seed": spec.seed,
        "hours_per_family": hours,
        "run_s": spec.duration,
        "deadline_s": DEADLINE,
        "primary": fit.diagnosis.primary,
        "detectors": detectors,
        "fit": {
            "scenario": spec.fit,
            "trajectory": to_dict(fit.trajectory),
            "calibration_runs": fit.diagnosis.calibration_runs,
            "identification_runs": fit.diagnosis.identification_runs,
            "kalman": kalman,
            "normalisation": normalisation,
            "thresholds": thresholds,
            # channels whose threshold is over 10x their output's median (threshold sanity)
            "threshold_outliers": [
                dataclasses.asdict(o) for o in threshold_outliers(got.calibration.detectors)
            ]
            if got.calibration is not None
            else [],
        },
        "families": families,
        "fault_free_pooled": false_alarm_table(unseen, detectors),
        "fault_free_pooled_alarms": alarm_breakdown(unseen),
        "isolation_pooled": pooled(f["isolation"] for f in families.values()),
        "wall_fit_s": round(t_fit, 1),
        "wall_s": round(time.perf_counter() - t0, 1),
    }


def main(argv: Sequence[str] | None = None) -> None:
    """Run the benchmark (or only render reports) and print the JSON."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--robot", default="arm2dof", choices=["arm2dof", "ur5"])
    parser.add_argument("--hours", type=float, default=None, help="fault-free hours per family")
    parser.add_argument("--quick", action="store_true", help="a small version (minutes)")
    parser.add_argument("--seed", type=int, default=None, help="the campaign's first noise seed")
    parser.add_argument("--families", nargs="+", default=None, help="only these families")
    parser.add_argument(
        "--fault-free-only", action="store_true",
        help="only the fault-free runs (false alarms; no fault grid, no payload family)",
    )  # fmt: skip
    parser.add_argument("--markdown", type=Path, default=None, help="page to write the tables in")
    parser.add_argument(
        "--diagnosis", type=Path, nargs="+", default=None,
        help="TOML files whose [diagnosis] tables are merged over the campaign's, in order",
    )  # fmt: skip
    parser.add_argument(
        "--training-seed", type=int, default=None,
        help="[diagnosis.training] seed, after the --diagnosis files: another training draw",
    )  # fmt: skip
    parser.add_argument(
        "--from", dest="inputs", type=Path, nargs="+", default=None,
        help="render these JSON reports instead of running",
    )  # fmt: skip
    args = parser.parse_args(argv)
    if args.inputs:
        reports = combined([json.loads(p.read_text(encoding="utf-8")) for p in args.inputs])
    else:
        hours = args.hours if args.hours is not None else (QUICK_HOURS if args.quick else 10.0)
        if not (math.isfinite(hours) and hours > 0):
            parser.error(f"--hours must be > 0, got {hours}")
        extra = diagnosis_overrides(args.diagnosis or (), args.training_seed)
        reports = [
            run(
                args.robot, hours, args.seed, args.quick, args.families, extra,
                args.fault_free_only,
            )
        ]  # fmt: skip
        print(json.dumps(reports[0], indent=1))
    if args.markdown is not None:
        write_page(args.markdown, reports)


if __name__ == "__main__":
    main()
