"""Re-basing after a payload: a second fault found, a put-down handled (prints JSON).

On the robot's operation campaign (``datasets/campaigns/<robot>-operation.toml``):
the model identified, the Kalman intensity fitted and the thresholds calibrated on
its ``fit`` motion as ``benchmarks/operation.py`` does, with the shipped sensing and
friction and ``[diagnosis.rebase]`` on (with ``--diagnosis FILE``, that file's
``[diagnosis]`` table merged over the campaign's first, e.g.
``benchmarks/configs/robust-arm2dof.toml``). The runs are the campaign's payload
family's (the task ellipse) with their own noise seeds, drawn from ``--seed``:

- ``second``: a 0.5 kg payload picked up at 3 s and kept, then an actuator bias of
  3 % of the joint's effort limit at 6 s, ``--runs`` runs per joint: the share of
  runs whose scored decision (:func:`fdi.analysis.scoring.diagnosis_metrics`)
  detects the bias within the deadline (``in_time``: 200 ms; Wilson 95 % interval),
  at all, the median delay, the bias's isolation, the blind times, the payload
  estimates, and the false alarms after each re-base per hour of that time (the
  payload's to the bias's onset, the bias's to the run's end; exact 95 % interval);
  with ``--families`` also on those operation families' motions (their first run's
  trajectory, e.g. ``region``: motions the fitting never saw);
- ``putdown``: the payload family's own fault (0.5 kg picked up at 3 s and put down
  at 7 s), ``--runs`` runs: each re-base (class and estimate), the false alarms per
  hour of the runs' fault-free time (exact 95 % interval), the blind time
  (``blind_s``), and the recorded momentum residual's RMS after each re-base (from
  50 ms after it to the next change; normalised when the motion normalisation is
  on) over its RMS before the pick-up, per joint.
"""

from __future__ import annotations

import argparse
import json
import platform
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

import numpy as np
from operation import _commit, fitted, operation_spec

import fdi
from fdi._config import read_toml
from fdi.analysis.confusion import NON_ISOLABLE_CLASSES
from fdi.analysis.intervals import poisson_interval, wilson_interval
from fdi.campaign import make_plan
from fdi.faults import FaultSpec, FaultType
from fdi.sim.fitted import Fitted

PICK_UP, SECOND, PUT_DOWN = 3.0, 6.0, 7.0  # s
#: The non-isolable group of an actuator bias (fdi.analysis.confusion).
BIAS_GROUP = next(g for g in NON_ISOLABLE_CLASSES if "actuator" in g)
PAYLOAD_KG = 0.5
BIAS_FRACTION = 0.03
#: Time after a re-base left out of the residual's RMS, s (the filtered correction's start).
SETTLE = 0.05


def templates(
    robot: str, diagnosis: dict[str, Any] | None, root: Path, families: list[str]
) -> dict[str, tuple[fdi.Scenario, Fitted]]:
    """The first run of each named family (and the payload family's) and its fit, re-basing on."""
    extra = {**(diagnosis or {}), "rebase": {**(diagnosis or {}).get("rebase", {})}}
    extra["rebase"]["enabled"] = True
    names = sorted({"payload", *families})
    fits = fitted(make_plan(operation_spec(robot, 0.01, None, True, names, extra)), root)
    first: dict[str, tuple[fdi.Scenario, Fitted]] = {}
    for planned in fits.plan.runs:
        first.setdefault(planned.facts["family"], (planned.scenario, fits.fitted[planned.run_id]))
    return first


def _seeds(seed: int, n: int) -> list[int]:
    """``n`` distinct noise seeds drawn from ``seed``."""
    rng = np.random.default_rng(seed)
    return [int(x) for x in rng.choice(2**31 - 1, size=n, replace=False)]


def second_fault(base: fdi.Scenario, fit: Fitted, runs: int, seed: int) -> dict[str, Any]:
    """The payload then a 3 % actuator bias 3 s later, per joint.

    Per joint: the bias detected within the deadline (Wilson 95 %), at all, its delays,
    its isolation (class and joint as the scoring judges them), the blind time of the
    payload and of the bias (``blind_s``), the payload's detection and estimates, and
    the runs' false alarms (before the pick-up, and between the payload's re-base and
    the bias).
    """
    robot = fdi.Robot.load(base.robot)
    effort, names = np.asarray(robot.effort_max, dtype=float), robot.joint_names
    seeds = iter(_seeds(seed, runs * effort.size))
    scenarios, joints = [], []
    for j in range(1, effort.size + 1):
        faults = (
            FaultSpec(type=FaultType.PAYLOAD, t=PICK_UP, size=PAYLOAD_KG),
            FaultSpec(
                type=FaultType.ACTUATOR_BIAS, t=SECOND, joint=j,
                size=BIAS_FRACTION * float(effort[j - 1]),
            ),
        )  # fmt: skip
        for i in range(runs):
            scenarios.append(base.replace(name=f"second-j{j}-{i}", seed=next(seeds), faults=faults))
            joints.append(j)
    out: dict[str, Any] = {}
    false: list[tuple[int, dict[str, Any]]] = []
    post: list[tuple[int, float, int, float]] = []  # per run: after the payload's, the bias's
    for j in range(1, effort.size + 1):
        out[names[j - 1]] = {"bias_nm": round(BIAS_FRACTION * float(effort[j - 1]), 4)}
    rows = []
    for j, run in zip(joints, fdi.simulate(scenarios, fitted=fit), strict=True):
        pay, bias = run.metrics["diagnosis"]
        masses = [r["estimate"] for r in run.metrics.get("rebases", []) if r["unit"] == "kg"]
        rows.append((j, bias, pay, masses[0] if masses else None, run.status))
        false.append((int(run.metrics["false_alarms"]["count"]), run.metrics["false_alarms"]))
        post.append(_post_rebase(run.metrics, float(run.t[-1]) + base.dt))
    for j in range(1, effort.size + 1):
        mine = [r for r in rows if r[0] == j]
        within = sum(bool(b["in_time"]) for _, b, *_ in mine)
        lo, hi = wilson_interval(within, len(mine))
        found = [b["delay"] for _, b, *_ in mine if b["detected"]]
        masses = [m for *_, m, _ in mine if m is not None]
        out[names[j - 1]].update(
            runs=len(mine),
            within_200ms=within,
            rate=round(within / len(mine), 3),
            rate_95=[round(float(lo), 3), round(float(hi), 3)],
            detected_at_all=sum(bool(b["detected"]) for _, b, *_ in mine),
            median_delay_ms=round(1e3 * float(np.median(found)), 1) if found else None,
            max_delay_ms=round(1e3 * float(np.max(found)), 1) if found else None,
            bias_class_correct=sum(bool(b["class_correct"]) for _, b, *_ in mine),
            bias_joint_correct=sum(bool(b["joint_correct"]) for _, b, *_ in mine),
            # an actuator bias and an external torque on one joint are one group
            bias_class_in_group=sum(b["isolated_class"] in BIAS_GROUP for _, b, *_ in mine),
            bias_isolated_as=sorted({str(b["isolated_class"]) for _, b, *_ in mine}),
            blind_s_payload=_span([float(p["blind_s"]) for _, _, p, *_ in mine]),
            blind_s_bias=_span([float(b["blind_s"]) for _, b, *_ in mine]),
            payload_detected=sum(bool(p["detected"]) for _, _, p, *_ in mine),
            payload_estimate_kg=[round(min(masses), 4), round(max(masses), 4)] if masses else None,
            runs_not_ok=sum(st != "ok" for *_, st in mine),
        )
    count = sum(c for c, _ in false)
    free_h = sum(float(f["fault_free_s"]) for _, f in false) / 3600.0
    lo, hi = poisson_interval(count, free_h)
    out["false_alarms"] = {
        "count": count,
        "fault_free_hours": round(free_h, 4),
        "per_hour_95": [round(float(lo), 1), round(float(hi), 1)],
    }
    out["post_rebase"] = {}
    for name, (c, h) in {"payload": (0, 1), "bias": (2, 3)}.items():
        n_fa, hours = sum(p[c] for p in post), sum(p[h] for p in post) / 3600.0
        lo, hi = poisson_interval(n_fa, hours)
        out["post_rebase"][name] = {
            "false_alarms": n_fa,
            "hours": round(hours, 4),
            "per_hour": round(n_fa / hours, 1) if hours > 0 else None,
            "per_hour_95": [round(float(lo), 1), round(float(hi), 1)],
        }
    return out


def _post_rebase(metrics: dict[str, Any], end: float) -> tuple[int, float, int, float]:
    """False alarms and seconds after the payload's re-base and after the bias's.

    The payload's span is ``[its first kg re-base, SECOND)``, the bias's ``[the first N·m
    re-base after SECOND, end)``; an absent re-base gives an empty span.
    """
    times = [float(x) for x in metrics["false_alarms"]["times"]]
    done = metrics.get("rebases", [])
    pay = next((float(r["time"]) for r in done if r["unit"] == "kg"), SECOND)
    bias = next((float(r["time"]) for r in done if r["unit"] != "kg" and r["time"] > SECOND), end)
    pay = min(pay, SECOND)
    n_pay = sum(pay <= x < SECOND for x in times)
    n_bias = sum(bias <= x < end for x in times)
    return n_pay, SECOND - pay, n_bias, end - bias


def put_down(base: fdi.Scenario, fit: Fitted, runs: int, seed: int) -> dict[str, Any]:
    """The payload family's pick-up and put-down, re-based on both."""
    faults = (
        FaultSpec(type=FaultType.PAYLOAD, t=PICK_UP, duration=PUT_DOWN - PICK_UP, size=PAYLOAD_KG),
    )
    scenarios = [
        base.replace(name=f"putdown-{i}", seed=s, faults=faults)
        for i, s in enumerate(_seeds(seed + 1, runs))
    ]
    dt = base.dt
    false, free_s, blind, ratios, rebases = 0, 0.0, [], [], []
    for run in fdi.simulate(scenarios, fitted=fit):
        m = run.metrics
        false += int(m["false_alarms"]["count"])
        free_s += float(m["false_alarms"]["fault_free_s"])
        blind.append(m["diagnosis"][0]["blind_s"])
        done = m.get("rebases", [])
        rebases.append([(r["class"], r["joint"], round(r["estimate"], 4)) for r in done])
        r = np.asarray(run.residual)
        ref = np.sqrt(np.mean(r[int(0.5 / dt) : int(PICK_UP / dt)] ** 2, axis=0))
        # after each re-base: to the next re-base, the put-down, or the run's end
        changes = sorted({*(x["time"] for x in done), PUT_DOWN, float(run.t[-1]) + dt})
        per = []
        for x in done:
            end = min(c for c in changes if c > x["time"] + 1e-9)
            k0, k1 = int(round((x["time"] + SETTLE) / dt)), int(round(end / dt))
            if k1 > k0:
                per.append(np.sqrt(np.mean(r[k0:k1] ** 2, axis=0)) / ref)
        ratios.append([[round(float(v), 3) for v in p] for p in per])
    hours = free_s / 3600.0
    lo, hi = poisson_interval(false, hours)
    flat = [v for per in ratios for p in per for v in p]
    return {
        "runs": runs,
        "rebases_per_run": [len(x) for x in rebases],
        "rebases_first_run": rebases[0] if rebases else None,
        "estimates_kg": {
            "pick_up": _span([x[0][2] for x in rebases if x and x[0][0] == "model_change"]),
            "put_down": _span(
                [x[1][2] for x in rebases if len(x) > 1 and x[1][0] == "model_change"]
            ),
        },
        "put_down_isolated_as_payload": sum(
            len(x) > 1 and x[1][0] == "model_change" and x[1][1] in (0, "none") for x in rebases
        ),
        "false_alarms": false,
        "fault_free_hours": round(hours, 4),
        "per_hour": round(false / hours, 1) if hours > 0 else None,
        "per_hour_95": [round(float(lo), 1), round(float(hi), 1)],
        "blind_s": _span(blind),
        "residual_rms_after_rebase_over_before": _span(flat),
    }


def _span(values: list[float]) -> list[float] | None:
    """``[min, max]`` rounded, or ``None`` when empty."""
    return [round(min(values), 4), round(max(values), 4)] if values else None


def main() -> None:
    """Fit, run both cases and print the JSON report."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--robot", default="arm2dof", choices=["arm2dof", "ur5"])
    parser.add_argument("--runs", type=int, default=20, help="runs per joint and per case")
    parser.add_argument("--seed", type=int, default=2600, help="the first noise seed's source")
    parser.add_argument(
        "--cases", nargs="+", default=["second", "putdown"], choices=["second", "putdown"]
    )
    parser.add_argument(
        "--families", nargs="+", default=["payload"],
        help="operation families whose motion the second fault runs on (payload: the task)",
    )  # fmt: skip
    parser.add_argument(
        "--diagnosis", type=Path, default=None,
        help="a TOML file whose [diagnosis] table is merged over the campaign's",
    )  # fmt: skip
    args = parser.parse_args()
    if args.runs < 1:
        parser.error(f"--runs must be >= 1, got {args.runs}")
    t0 = time.perf_counter()
    commit = _commit()
    extra = read_toml(args.diagnosis).get("diagnosis") or {} if args.diagnosis else None
    with tempfile.TemporaryDirectory() as tmp:
        bases = templates(args.robot, extra, Path(tmp), args.families)
        base, fit = bases["payload"]
        report: dict[str, Any] = {
            "benchmark": "rebase",
            "commit": commit,
            "command": " ".join(["python", *sys.argv]),
            "python": platform.python_version(),
            "robot": args.robot,
            "scenario": base.name,
            "primary": base.diagnosis.primary,
            "rebase_delay_s": base.diagnosis.rebase.delay,
            "diagnosis_overrides": extra or {},
            "seed": args.seed,
        }
        if "second" in args.cases:
            report["second_fault"] = second_fault(base, fit, args.runs, args.seed)
            for k, fam in enumerate(f for f in args.families if f != "payload"):
                seed = args.seed + 7 + k  # other noise seeds than the task's runs
                report[f"second_fault_{fam}"] = second_fault(*bases[fam], args.runs, seed)
        if "putdown" in args.cases:
            report["put_down"] = put_down(base, fit, args.runs, args.seed)
    report["wall_s"] = round(time.perf_counter() - t0, 1)
    print(json.dumps(report, indent=1))


if __name__ == "__main__":
    main()
