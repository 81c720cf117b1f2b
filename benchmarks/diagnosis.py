"""Diagnosis quality on arm2dof: a seeded fault campaign plus fault-free runs (prints JSON).

Every fault type on each joint (a payload on the tool only) at three relative
sizes (2 %, 5 % and 20 % of the effort limit or the sensor range, through
:func:`fdi.faults.sizing.fault_size`; stuck, freeze and dropout have no size
and run as often as one sized type at all three sizes) with a random onset in
``[1, 8]`` s, on ``arm2dof-nominal`` (10 s, sensor noise), each run with its own
seed; then fault-free runs of the same total simulated time. Everything goes
through :func:`fdi.simulate` in chunks (it batches by itself; the chunks bound
the memory the runs hold).

Per fault: ``impulse`` lasts 50 ms, ``payload`` and ``friction`` (model changes)
are permanent, every other fault lasts 1 s. A collision pushes at the far end of
its joint's child link (the elbow for joint 1, the tool for joint 2) along a
random world direction in the arm's x-z plane within 60 degrees of straight up
(never along gravity, where it would be a payload); a sine has a random
frequency in [0.5, 5] Hz and phase.

Printed: per detector, fault class and size, the detection rate and the median
and 95th-percentile delay (ms); per detector the false alarms per hour on the
fault-free runs; the isolation (made after the primary detector's detection)
by class, size and type with joint and class accuracy and a confusion table;
the targets checked for the best detector; a ``shortfalls`` list with reasons;
the wall time and the command. ``--quick`` runs one 5 s run per type and joint
at 5 % (onsets in [1, 3] s) and four fault-free runs (seconds).
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import math
import platform
import sys
import time
from collections import Counter, defaultdict
from typing import Any

import numpy as np

import fdi
from fdi.analysis import aggregate
from fdi.faults import FaultSpec, FaultType
from fdi.faults.sizing import fault_size

BASE = "arm2dof-nominal"
SIZES = (0.02, 0.05, 0.20)
ONSET = (1.0, 8.0)  # s
CHUNK = 256
_T = FaultType
UNSIZED = (_T.ACTUATOR_STUCK, _T.SENSOR_FREEZE, _T.SENSOR_DROPOUT)
DURATION: dict[FaultType, float | None] = {
    _T.EXTERNAL_IMPULSE: 0.05,
    # a whole second without a joint's position leaves the controller blind and the arm runs
    # away; 0.1 s is a dropout the loop survives
    _T.SENSOR_DROPOUT: 0.1,
    _T.PAYLOAD: None,
    _T.FRICTION: None,
}
#: Why a fault type can fall short on this arm and trajectory (printed with a shortfall).
REASONS: dict[str, str] = {
    "actuator_saturation": (
        "the reduced limit (1 - f) tau_max is above every torque the trajectory commands "
        "(joint 1 needs at most about half its effort), so the fault changes nothing: there "
        "is nothing to detect"
    ),
    "loss_of_effectiveness": (
        "the residual is -k tau_cmd; over the isolation window the command barely varies, so "
        "it looks like a constant torque"
    ),
    "actuator_stuck": (
        "the held torque differs from the command only as the command moves away from its "
        "value at onset (slow on this trajectory), so the residual grows from zero"
    ),
    "external_step": (
        "a constant joint torque is the same plant torque as an actuator bias: the residuals "
        "cannot tell them apart, and the isolator names the configured class (actuator)"
    ),
    "actuator_bias": (
        "a constant joint torque is the same plant torque as an external step (the tie is "
        "decided for actuator by default)"
    ),
    "external_sine": (
        "a slow sine over the short isolation window is close to a constant torque (the "
        "actuator/external tie)"
    ),
    "external_impulse": "50 ms of half-sine: small sizes stay close to the residual noise",
    "collision": (
        "a contact at the elbow loads joint 1 only: a one-joint torque like an actuator bias "
        "(the tie); at the tool it loads both joints"
    ),
    "friction": (
        "viscous = f tau_max / v_max, but the trajectory moves at a fraction of v_max, and "
        "near zero velocity the friction torque vanishes"
    ),
    "payload": "a tool mass is a force along gravity at the tool (the payload/collision tie)",
    "sensor_freeze": (
        "a frozen position reading differs from the truth only as the joint moves (slow here)"
    ),
    "sensor_gain": "y = (1 + f) q: invisible where q is near 0",
    "sensor_drift": "the drift starts from zero and grows as f R per second",
    "sensor_dropout": (
        "while the samples are lost the controller holds the last one; a long dropout lets "
        "the arm run away and the detectors keep firing after the window"
    ),
}


def _direction(rng: np.random.Generator) -> tuple[float, float, float]:
    """A world direction in the x-z plane within 60 degrees of +z."""
    a = math.radians(rng.uniform(-60.0, 60.0))
    return (round(math.sin(a), 6), 0.0, round(math.cos(a), 6))


def fault_spec(
    ft: FaultType,
    joint: int | None,
    fraction: float,
    robot: fdi.Robot,
    rng: np.random.Generator,
    onsets: tuple[float, float] = ONSET,
) -> FaultSpec:
    """One fault of type ``ft`` on ``joint`` (from 1) of relative size ``fraction``."""
    onset = round(float(rng.uniform(*onsets)), 3)
    kw: dict[str, Any] = {"type": ft, "t": onset, "duration": DURATION.get(ft, 1.0)}
    size = fault_size(ft, fraction, robot, joint)
    if ft is not _T.PAYLOAD:
        kw["joint"] = joint
    if ft is _T.FRICTION:
        kw["viscous"] = size
    elif size is not None:
        kw["size"] = size
    if ft is _T.EXTERNAL_SINE:
        kw["frequency"] = round(float(rng.uniform(0.5, 5.0)), 3)
        kw["phase"] = round(float(rng.uniform(0.0, 2.0 * math.pi)), 3)
    if ft is _T.COLLISION:
        assert joint is not None
        # the far end of the child link: the next joint's origin, or the tool point
        kw["point"] = (_link_length(robot, joint), 0.0, 0.0)
        kw["direction"] = _direction(rng)
    return FaultSpec(**kw)


def _link_length(robot: fdi.Robot, joint: int) -> float:
    """Length of joint ``joint``'s child link on arm2dof (the next joint or the tool), m."""
    from fdi.faults.sizing import tool_distance

    here = tool_distance(robot, joint - 1)
    return here - (tool_distance(robot, joint) if joint < robot.nv else 0.0)


def base_scenario(quick: bool, isolation_delay: float | None = None) -> fdi.Scenario:
    """The base scenario (5 s long with ``quick``; optionally another isolation delay, s)."""
    base = fdi.Scenario.load(BASE)
    if isolation_delay is not None:
        diag = dataclasses.replace(base.diagnosis, isolation_delay=isolation_delay)
        base = base.replace(diagnosis=diag)
    return base.replace(duration=5.0) if quick else base


def onset_range(base: fdi.Scenario) -> tuple[float, float]:
    """Onsets from 1 s to 2 s before the end (10 s base: [1, 8] s)."""
    return (ONSET[0], min(ONSET[1], base.duration - 2.0))


def cases(
    base: fdi.Scenario, robot: fdi.Robot, sizes: tuple[float, ...], reps: int, seed: int
) -> list[tuple[fdi.Scenario, dict[str, Any]]]:
    """The faulty scenarios with their labels (type, joint, size level)."""
    rng = np.random.default_rng(seed)
    out = []
    for ft in FaultType:
        joints: list[int | None] = [None] if ft is _T.PAYLOAD else list(range(1, robot.nv + 1))
        levels: list[float | None] = [None] if ft in UNSIZED else list(sizes)
        n = reps * len(sizes) if ft in UNSIZED else reps
        for joint in joints:
            for level in levels:
                for i in range(n):
                    spec = fault_spec(ft, joint, level or 0.05, robot, rng, onset_range(base))
                    tag = "n/a" if level is None else f"{round(level * 100)}%"
                    name = f"{ft.value}-j{joint or 0}-{tag}-{i}"
                    s = base.replace(name=name, faults=(spec,), seed=int(rng.integers(2**31 - 1)))
                    out.append((s, {"size_level": tag}))
    return out


def fault_free(base: fdi.Scenario, n: int, seed: int) -> list[fdi.Scenario]:
    """``n`` fault-free copies of the base with their own seeds."""
    seeds = np.random.SeedSequence([seed, 0xF4EE]).generate_state(n)
    return [base.replace(name=f"fault-free-{i}", seed=int(s)) for i, s in enumerate(seeds)]


def per_detector(run: fdi.Run, extra: dict[str, Any]) -> list[dict[str, Any]]:
    """One :func:`fdi.analysis.aggregate` input per detector of ``run``.

    The entries carry the detector's own detection and delay; the isolation is the
    run's (made after the primary detector's detection).
    """
    out = []
    base = [dict(e, **extra) for e in run.metrics["diagnosis"]]
    for name, det in run.metrics["detectors"].items():
        entries = [
            dict(e, detected=bool(det["detected"][i]), delay=det["delay"][i])
            for i, e in enumerate(base)
        ]
        out.append(
            {
                "detector": name,
                "duration": float(run.t[-1] + (run.t[1] - run.t[0])),
                "diagnosis": entries,
                "false_alarms": {"count": int(det["false_alarms"])},
            }
        )
    return out


def run_all(scenarios: list[fdi.Scenario], extras: list[dict[str, Any]]) -> list[dict[str, Any]]:
    """Simulate in chunks; keep only the per-detector figures of each run."""
    out: list[dict[str, Any]] = []
    for k in range(0, len(scenarios), CHUNK):
        runs = fdi.simulate(scenarios[k : k + CHUNK], batch_size=CHUNK)
        for run, extra in zip(runs, extras[k : k + CHUNK], strict=True):
            if run.status != "ok":
                raise RuntimeError(f"run {run.name} {run.status}")
            out.extend(per_detector(run, extra))
        del runs
    return out


def _ms(x: float | None) -> float | None:
    return None if x is None else round(1e3 * x, 1)


def _r(x: float | None, nd: int = 4) -> float | None:
    return None if x is None else round(x, nd)


def detection_table(rows: list[dict[str, Any]]) -> dict[str, Any]:
    """detector -> class or type -> size -> detection figures."""
    out: dict[str, Any] = defaultdict(lambda: defaultdict(dict))
    for row in rows:
        if row["n_faults"] == 0:
            continue
        key = row.get("type") or row["fault_class"]
        out[row["detector"]][key][row["size_level"]] = {
            "n": row["n_faults"],
            "detection_rate": _r(row["detection_rate"]),
            "median_delay_ms": _ms(row["median_delay"]),
            "p95_delay_ms": _ms(row["p95_delay"]),
        }
    return json.loads(json.dumps(out))


def isolation_table(rows: list[dict[str, Any]], primary: str) -> dict[str, Any]:
    """class or type -> size -> isolation figures of the primary detector's detections."""
    out: dict[str, Any] = defaultdict(dict)
    for row in rows:
        if row["detector"] != primary or row["n_faults"] == 0:
            continue
        key = row.get("type") or row["fault_class"]
        out[key][row["size_level"]] = {
            "n_detected": row["n_detected"],
            "n_isolated": row["n_isolated"],
            "joint_accuracy": _r(row["joint_accuracy"]),
            "class_accuracy": _r(row["class_accuracy"]),
        }
    return dict(out)


def overall(entries: list[dict[str, Any]], exclude: tuple[str, ...] = ()) -> dict[str, Any]:
    """Joint and class accuracy over the detected faults (optionally without some types)."""
    found = [e for e in entries if e["detected"] and e["type"] not in exclude]
    single = [e for e in found if e["joint"] is not None]
    return {
        "n_detected": len(found),
        "joint_accuracy": _r(sum(e["joint_correct"] is True for e in single) / len(single))
        if single
        else None,
        "class_accuracy": _r(sum(e["class_correct"] is True for e in found) / len(found))
        if found
        else None,
    }


def main() -> None:
    """Run the campaign and print the JSON report."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="a small version (seconds)")
    parser.add_argument("--reps", type=int, default=6, help="runs per type, joint and size")
    parser.add_argument("--seed", type=int, default=2024, help="campaign seed")
    parser.add_argument(
        "--isolation-delay",
        type=float,
        default=None,
        help="isolate this many s after the detection (default: the scenario's)",
    )
    args = parser.parse_args()
    t0 = time.perf_counter()
    robot = fdi.Robot.load("arm2dof")
    sizes, reps = ((0.05,), 1) if args.quick else (SIZES, args.reps)
    base = base_scenario(args.quick, args.isolation_delay)
    faulty = cases(base, robot, sizes, reps, args.seed)
    primary = base.diagnosis.primary
    n_free = 4 if args.quick else len(faulty)
    free = fault_free(base, n_free, args.seed)

    per_run = run_all([s for s, _ in faulty], [x for _, x in faulty])
    t_faulty = time.perf_counter() - t0
    per_run += run_all(free, [{} for _ in free])
    wall = time.perf_counter() - t0

    by_class = aggregate(per_run, by=("detector", "fault_class", "size_level"))
    by_type = aggregate(per_run, by=("detector", "type", "size_level"))
    free_rows = {r["detector"]: r for r in by_class if r["n_faults"] == 0}
    primary_entries = [e for r in per_run if r["detector"] == primary for e in r["diagnosis"]]
    confusion: dict[str, Counter[str]] = defaultdict(Counter)
    for e in primary_entries:
        if e["detected"]:
            confusion[e["type"]][str(e["isolated_class"])] += 1

    detectors = {}
    for name, row in free_rows.items():
        faulty_fa = sum(
            r["false_alarms"]["count"] for r in per_run if r["detector"] == name and r["diagnosis"]
        )
        detectors[name] = {
            "false_alarms_per_hour": _r(row["false_alarms_per_hour"], 3),
            "false_alarms": row["false_alarms"],
            "fault_free_hours": _r(row["fault_free_hours"], 3),
            "false_alarms_outside_fault_windows": faulty_fa,
            "outside_fault_windows_by_type": dict(
                Counter(
                    r["diagnosis"][0]["type"]
                    for r in per_run
                    if r["detector"] == name and r["diagnosis"]
                    for _ in range(r["false_alarms"]["count"])
                )
            ),
        }

    # targets: actuator and external at 5 %; the best detector meets the most
    def target(det: str) -> dict[str, Any]:
        res: dict[str, Any] = {}
        for cls in ("actuator", "external"):
            rows = [
                r
                for r in by_class
                if r["detector"] == det and r["fault_class"] == cls and r["size_level"] == "5%"
            ]
            if rows:
                res[cls] = {
                    "detection_rate": _r(rows[0]["detection_rate"]),
                    "median_delay_ms": _ms(rows[0]["median_delay"]),
                }
        res["false_alarms_per_hour"] = detectors[det]["false_alarms_per_hour"]
        return res

    def passes(t: dict[str, Any]) -> int:
        ok = sum(
            (t[c]["detection_rate"] or 0) >= 0.99 and (t[c]["median_delay_ms"] or 1e9) <= 20
            for c in ("actuator", "external")
            if c in t
        )
        return ok + int((t["false_alarms_per_hour"] or 0) <= 1.0)

    names = [d for d in detectors if d != "validity"]
    targets = {d: target(d) for d in names}

    def overall_detection(det: str) -> tuple[float, float]:
        found = [e for r in per_run if r["detector"] == det for e in r["diagnosis"]]
        delays = [e["delay"] for e in found if e["detected"]]
        rate = len(delays) / len(found) if found else 0.0
        return rate, -float(np.median(delays)) if delays else 0.0

    # the most targets met, then the most faults detected, then the shortest median delay
    best = max(names, key=lambda d: (passes(targets[d]), *overall_detection(d)))
    iso_all = overall(primary_entries)
    iso_untied = overall(primary_entries, exclude=("actuator_bias", "external_step"))

    shortfalls = []
    for cls in ("actuator", "external"):
        t = targets[best].get(cls)
        if t and (t["detection_rate"] < 0.99 or (t["median_delay_ms"] or 1e9) > 20):
            weak = [
                f"{r['type']} {r['detection_rate']:.2f}, median "
                f"{_ms(r['median_delay'])} ms: {REASONS.get(r['type'], '')}"
                for r in by_type
                if r["detector"] == best
                and r["size_level"] in ("5%", "n/a")
                and r["n_faults"]
                and _T(r["type"]).fault_class.value == cls
                and (r["detection_rate"] < 0.99 or (r["median_delay"] or 1.0) > 0.02)
            ]
            shortfalls.append(
                {
                    "target": f"{cls} faults at 5 % (and unsized): >= 99 % detected, median "
                    "delay <= 20 ms",
                    "detector": best,
                    "reached": t,
                    "types": weak,
                }
            )
    fa = targets[best]["false_alarms_per_hour"]
    if fa is not None and fa > 1.0:
        shortfalls.append({"target": "<= 1 false alarm per hour", "reached": fa})
    for key, goal in (("joint_accuracy", 0.95), ("class_accuracy", 0.90)):
        if (iso_all[key] or 0.0) < goal:
            worst = sorted(
                (
                    (row[key], f"{t} {lvl}")
                    for t, by_size in isolation_table(by_type, primary).items()
                    for lvl, row in by_size.items()
                    if row[key] is not None and row[key] < goal
                ),
            )
            shortfalls.append(
                {
                    "target": f"isolation {key} >= {goal}",
                    "reached": iso_all[key],
                    "without_the_bias_step_tie": iso_untied[key],
                    "worst": [f"{name}: {acc:.2f}" for acc, name in worst[:12]],
                    "reasons": {
                        t: REASONS[t]
                        for t in sorted({w.split()[0] for _, w in worst})
                        if t in REASONS
                    },
                }
            )

    report = {
        "benchmark": "diagnosis",
        "command": " ".join([sys.executable.rsplit("/", 1)[-1], *sys.argv]),
        "python": platform.python_version(),
        "base": BASE,
        "robot": robot.name,
        "seed": args.seed,
        "sizes": [f"{round(s * 100)}%" for s in sizes],
        "faulty_runs": len(faulty),
        "fault_free_runs": n_free,
        "run_s": base.duration,
        "simulated_s": round(base.duration * (len(faulty) + n_free), 1),
        "wall_s": round(wall, 1),
        "wall_faulty_s": round(t_faulty, 1),
        "primary": primary,
        "isolation_delay_s": base.diagnosis.isolation_delay,
        "best_detector": best,
        "targets": targets,
        "detectors": detectors,
        "detection_by_class": detection_table(by_class),
        "detection_by_type": detection_table(by_type),
        "isolation": {
            "overall": iso_all,
            "overall_without_bias_step_tie": iso_untied,
            "by_class": isolation_table(by_class, primary),
            "by_type": isolation_table(by_type, primary),
            "confusion": {t: dict(c) for t, c in confusion.items()},
        },
        "shortfalls": shortfalls,
    }
    print(json.dumps(report, indent=1))


if __name__ == "__main__":
    main()
