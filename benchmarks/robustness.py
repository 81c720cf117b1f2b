"""False alarms on motions and friction the fit never saw, and a 3 % step on them (prints JSON).

The shipped workflow on ``arm2dof-nominal``: the model identified on fault-free
runs of its ellipse (``diagnosis.identification_runs``), the detectors calibrated
on ``--calibration-runs`` fault-free runs of it; both files are then reused (the
scenarios' ``diagnosis.model`` and ``diagnosis.calibration`` point at them,
``calibration_check = false``) on fault-free runs of motions the fit never saw:

- ``calibration``: the calibration ellipse itself, new noise seeds;
- ``phase90_0.8x``: the ellipse started 90 degrees later at 0.8 times the rate;
- ``small_ellipse``: a smaller ellipse in another region of the workspace;
- ``line_move``: one rest-to-rest S-curve move along a line (start, stop, rest);
- ``friction_-5%`` / ``friction_+5%``: the calibration ellipse on an arm whose
  viscous and Coulomb friction (``[plant.mismatch]``) are scaled by 0.95 / 1.05.

Printed per residual evaluation (``--variants``: ``baseline``, the plain residual,
the base's adaptation, normalisation and re-basing off (the shipped base has all
three on, its normalisation coefficients fitted as ``motion`` fits them);
``motion``: the motion-scaled normalisation, fitted on fault-free runs of three
training motions none of the above is, :func:`training_motions`;
``adapt``: online adaptation of offset and friction; ``motion+adapt``: both; see
``docs/robustness.md``) and motion: the primary detector's false alarms per hour
with the exact 95 % Poisson interval (:func:`fdi.detect.rates.poisson_interval`),
and the fraction of runs in which an actuator step of 3 % of the elbow's effort at
``t = 5 s`` is detected within 200 ms, with the median delay. Then (``--rebase-runs``)
the re-basing case: a 0.5 kg payload at 3 s and the same step at 6 s, with
``[diagnosis.rebase]`` on: the payload estimates, blind times, primary alarms
between the re-base and the step (false alarms of the new state), and the step
found within 200 ms.

``--robot ur5`` fits the motion normalisation of the UR5 on its own training motions
(:data:`TRAINING_LINES`; none is a family of ``datasets/campaigns/ur5-operation.toml``)
and needs ``--normalisation-only``: the evaluation motions above are arm2dof's.
``--normalisation-only`` prints the fitted coefficients (the ``[diagnosis.normalisation]``
table of ``benchmarks/configs/robust-<robot>.toml``) and evaluates nothing.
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
from pathlib import Path
from typing import Any

import numpy as np

import fdi
from fdi.detect.rates import poisson_interval
from fdi.faults import FaultSpec, FaultType
from fdi.monitor.spec import DiagnosisSpec
from fdi.scenario import PathKind, Scenario, TimingKind
from fdi.sim.fit import calibrate_scenario
from fdi.sim.identification import identify_scenario

BASES = {"arm2dof": "arm2dof-nominal", "ur5": "ur5-nominal"}
#: Per robot, the training line move (m, base frame): inside the task ellipse's box,
#: disjoint from every family of the robot's operation campaign.
TRAINING_LINES = {
    "arm2dof": ((0.74, 0.0, 0.10), (0.62, 0.0, -0.06)),
    "ur5": ((0.53, 0.15, 0.33), (0.38, 0.15, 0.38)),
}
DEADLINE = 0.2
STEP_FRACTION = 0.03
STEP_JOINT = 2
STEP_ONSET = 5.0


def motions(base: Scenario) -> dict[str, Scenario]:
    """The motions and arms of the evaluation, by name (see the module docstring)."""
    traj = base.trajectory
    mm = base.plant.mismatch
    omega = float(traj.omega or 0.0)

    def friction(scale: float) -> Scenario:
        m = dataclasses.replace(
            mm,
            viscous=tuple(scale * x for x in mm.viscous),
            coulomb=tuple(scale * x for x in mm.coulomb),
        )
        return base.replace(plant=dataclasses.replace(base.plant, mismatch=m))

    line = dataclasses.replace(
        traj,
        path=PathKind.LINE,
        points=((0.64, 0.0, -0.12), (0.76, 0.0, 0.12)),
        timing=TimingKind.SCURVE,
        omega=None,
        v_max=0.08,
        a_max=0.5,
        j_max=5.0,
    )
    return {
        "calibration": base,
        "phase90_0.8x": base.replace(
            trajectory=dataclasses.replace(traj, phase_deg=traj.phase_deg + 90.0, omega=0.8 * omega)
        ),
        "small_ellipse": base.replace(
            trajectory=dataclasses.replace(traj, center=(0.74, 0.0, 0.08), semi_axes=(0.04, 0.08))
        ),
        "line_move": base.replace(trajectory=line),
        "friction_-5%": friction(0.95),
        "friction_+5%": friction(1.05),
    }


def training_motions(base: Scenario, robot: str = "arm2dof") -> dict[str, Scenario]:
    """Fault-free motions the motion normalisation is fitted on (none is evaluated).

    The base (the calibration ellipse), the same ellipse at 1.2x its rate, and one
    slow rest-to-rest S-curve line move (:data:`TRAINING_LINES`).
    """
    traj = base.trajectory
    line = dataclasses.replace(
        traj,
        path=PathKind.LINE,
        points=TRAINING_LINES[robot],
        timing=TimingKind.SCURVE,
        omega=None,
        v_max=0.06,
        a_max=0.3,
        j_max=3.0,
    )
    return {
        "calibration": base,
        "fast_1.2x": base.replace(
            trajectory=dataclasses.replace(traj, omega=1.2 * float(traj.omega or 0.0))
        ),
        "line_train": base.replace(trajectory=line),
    }


def fit_motion(base: Scenario, runs: int, seed: int, tmp: Path, robot: str = "arm2dof") -> Any:
    """The motion normalisation fitted on fault-free runs of :func:`training_motions`."""
    from fdi.monitor.normalise import fit_normalisation
    from fdi.monitor.wiring import warmup_steps

    cal = calibrate_scenario(base, cache=False)
    path = tmp / "calibration-training.toml"
    cal.save(path)
    diag = dataclasses.replace(base.diagnosis, calibration=str(path), calibration_check=False)
    scen = [
        s.replace(name=f"train-{name}-{i}", seed=seed + 1000 + i, diagnosis=diag)
        for name, s in training_motions(base, robot).items()
        for i in range(runs)
    ]
    done = fdi.simulate(scen, batch_size=len(scen))
    spec = base.diagnosis
    return fit_normalisation(
        [r.residual for r in done],
        [r.v_meas for r in done],
        dt=base.dt,
        kdt=spec.momentum_gain * base.dt,
        skip=warmup_steps(spec, base.dt),
    )


def variant(spec: DiagnosisSpec, name: str, motion: Any) -> DiagnosisSpec:
    """The diagnosis settings of a residual evaluation variant."""
    from fdi.monitor.adaptation import AdaptationSpec

    if name == "baseline":
        return spec
    if name == "motion":
        return dataclasses.replace(spec, normalisation=motion)
    if name == "adapt":
        return dataclasses.replace(spec, adaptation=AdaptationSpec(enabled=True))
    if name == "motion+adapt":
        return dataclasses.replace(
            spec, normalisation=motion, adaptation=AdaptationSpec(enabled=True)
        )
    raise SystemExit(f"unknown variant {name!r}")


def rebase_case(base: Scenario, runs: int, seed: int, batch: int, tmp: Path) -> dict[str, Any]:
    """A 0.5 kg payload at 3 s, then a 3 % actuator step on the elbow at 6 s, re-basing on."""
    from fdi.monitor.rebase import RebaseSpec

    spec = dataclasses.replace(base.diagnosis, rebase=RebaseSpec(enabled=True))
    cal = calibrate_scenario(base.replace(diagnosis=spec), cache=False)
    path = tmp / "calibration-rebase.toml"
    cal.save(path)
    spec = dataclasses.replace(spec, calibration=str(path), calibration_check=False)
    robot = fdi.Robot.load(base.robot)
    step = STEP_FRACTION * float(robot.effort_max[STEP_JOINT - 1])
    faults = (
        FaultSpec(type=FaultType.PAYLOAD, t=3.0, size=0.5),
        FaultSpec(type=FaultType.ACTUATOR_BIAS, t=6.0, joint=STEP_JOINT, size=step),
    )
    seeds = np.random.default_rng(seed + 7).integers(0, 2**31, size=runs)
    done = fdi.simulate(
        [
            base.replace(name=f"rebase-{i}", seed=int(s), diagnosis=spec, faults=faults)
            for i, s in enumerate(seeds)
        ],
        batch_size=batch,
    )
    primary = spec.primary
    hits, delays, blind, between, masses, watched = 0, [], [], 0, [], 0.0
    for r in done:
        rebases = r.metrics.get("rebases", [])
        first = [x for x in rebases if 3.0 <= x["detection_time"] < 6.0]
        masses += [x["estimate"] for x in first if x["unit"] == "kg"]
        blind.append(r.metrics["diagnosis"][0]["blind_s"])  # the payload's time in alarm
        watch = first[0]["time"] if first else math.inf
        watched += max(0.0, 6.0 - watch)
        # primary detections of the new state before the second fault: false alarms
        dets = [
            e.time
            for e in r.events
            if e.kind == "detection" and e.message.startswith(f"{primary}:")
        ]
        between += sum(watch < t < 6.0 for t in dets)
        after = [t - 6.0 for t in dets if t >= 6.0 and t >= watch]
        if after:
            delays.append(after[0])
            hits += after[0] <= DEADLINE + 1e-9
    lo, hi = poisson_interval(between, watched / 3600.0) if watched > 0 else (math.nan, math.nan)
    return {
        "runs": runs,
        "payload_kg": 0.5,
        "payload_estimate_kg": [round(min(masses), 4), round(max(masses), 4)] if masses else None,
        "blind_s": [round(min(blind), 3), round(max(blind), 3)] if blind else None,
        "second_fault_within_200ms": round(hits / runs, 3),
        "second_fault_median_delay_ms": (
            round(1e3 * float(np.median(delays)), 1) if delays else None
        ),
        "false_alarms_between": between,
        "watched_hours_between": round(watched / 3600.0, 4),
        "per_hour_between_95": [round(lo, 1), round(hi, 1)],
    }


def evaluate(
    base: Scenario, runs: int, seed: int, batch: int, tmp: Path
) -> dict[str, dict[str, Any]]:
    """Calibrate on ``base``, then the fault-free and faulty runs of every motion."""
    cal = calibrate_scenario(base, cache=False)
    path = tmp / f"calibration-{len(list(tmp.iterdir()))}.toml"
    cal.save(path)
    diag = dataclasses.replace(base.diagnosis, calibration=str(path), calibration_check=False)
    robot = fdi.Robot.load(base.robot)
    step = STEP_FRACTION * float(robot.effort_max[STEP_JOINT - 1])
    seeds = np.random.default_rng(seed).integers(0, 2**31, size=2 * runs)
    out: dict[str, dict[str, Any]] = {}
    for name, scen in motions(base.replace(diagnosis=diag)).items():
        free = [
            scen.replace(name=f"{name}-free-{i}", seed=int(s)) for i, s in enumerate(seeds[:runs])
        ]
        fault = FaultSpec(type=FaultType.ACTUATOR_BIAS, t=STEP_ONSET, joint=STEP_JOINT, size=step)
        faulty = [
            scen.replace(name=f"{name}-step-{i}", seed=int(s), faults=(fault,))
            for i, s in enumerate(seeds[runs:])
        ]
        done = fdi.simulate(free + faulty, batch_size=batch)
        count = sum(int(r.metrics["false_alarms"]["count"]) for r in done[:runs])
        hours = sum(float(r.metrics["duration_s"]) for r in done[:runs]) / 3600.0
        lo, hi = poisson_interval(count, hours)
        delays = []
        for r in done[runs:]:
            (e,) = r.metrics["diagnosis"]
            delays.append(float(e["delay"]) if e["detected"] else math.inf)
        d = np.array(delays)
        hit = d <= DEADLINE + 1e-9
        out[name] = {
            "hours": round(hours, 4),
            "false_alarms": count,
            "per_hour": round(count / hours, 1),
            "per_hour_95": [round(lo, 1), round(hi, 1)],
            "step_runs": len(d),
            "step_within_200ms": round(float(hit.mean()), 3),
            "step_median_delay_ms": (
                round(1e3 * float(np.median(d[np.isfinite(d)])), 1)
                if np.isfinite(d).any()
                else None
            ),
        }
    return out


def main() -> None:
    """Identify once, then calibrate and evaluate each variant; print the JSON report."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument(
        "--runs", type=int, default=12, help="fault-free and faulty runs per motion"
    )
    parser.add_argument("--calibration-runs", type=int, default=20)
    parser.add_argument("--duration", type=float, default=10.0, help="run length, s")
    parser.add_argument("--variants", default="baseline,motion,adapt")
    parser.add_argument("--seed", type=int, default=2025)
    parser.add_argument(
        "--rebase-runs", type=int, default=20, help="runs of the payload-then-step case (0: none)"
    )
    parser.add_argument("--batch", type=int, default=64)
    parser.add_argument("--robot", default="arm2dof", choices=sorted(BASES))
    parser.add_argument(
        "--normalisation-only", action="store_true",
        help="fit and print the motion normalisation only (no evaluation)",
    )  # fmt: skip
    args = parser.parse_args()
    if args.robot != "arm2dof" and not args.normalisation_only:
        parser.error(f"--robot {args.robot} needs --normalisation-only (the motions are arm2dof's)")
    t0 = time.perf_counter()
    base = Scenario.load(BASES[args.robot])
    # every variant from the plain residual: the shipped adaptation, normalisation and
    # re-basing off, so that the normalisation is fitted on the residual as it is
    plain = dataclasses.replace(base.diagnosis.plain(), calibration_runs=args.calibration_runs)
    base = base.replace(duration=args.duration, diagnosis=plain)
    # the model identified once on the calibration ellipse, reused by every variant
    folder = Path(tempfile.mkdtemp(prefix="fdi-robustness-"))
    model = identify_scenario(base).save(folder / "model.toml")
    base = base.replace(diagnosis=dataclasses.replace(base.diagnosis, model=str(model)))
    report: dict[str, Any] = {
        "benchmark": "robustness",
        "robot": args.robot,
        "scenario": BASES[args.robot],
        "model": "identified on the calibration ellipse",
        "calibration_runs": args.calibration_runs,
        "runs_per_motion": args.runs,
        "duration_s": args.duration,
        "step": f"actuator_bias {STEP_FRACTION:.0%} of joint {STEP_JOINT}'s effort at "
        f"{STEP_ONSET} s",
        "primary": base.diagnosis.primary,
        "variants": {},
    }
    with tempfile.TemporaryDirectory() as tmp:
        names = [] if args.normalisation_only else [n for n in args.variants.split(",") if n]
        motion = None
        if args.normalisation_only or any("motion" in n for n in names):
            runs = max(2, args.runs // 3)
            motion = fit_motion(base, runs, args.seed, Path(tmp), args.robot)
            report["motion_normalisation"] = {
                "fitted_on": list(training_motions(base, args.robot)),
                "runs_per_motion": runs,
                "training_line": [list(p) for p in TRAINING_LINES[args.robot]],
                "velocity": [round(c, 4) for c in motion.velocity],
                "acceleration": [round(c, 4) for c in motion.acceleration],
            }
        for name in names:
            v = base.replace(diagnosis=variant(base.diagnosis, name, motion))
            report["variants"][name] = evaluate(v, args.runs, args.seed, args.batch, Path(tmp))
        if args.rebase_runs and not args.normalisation_only:
            report["rebase"] = rebase_case(base, args.rebase_runs, args.seed, args.batch, Path(tmp))
    report["seconds"] = round(time.perf_counter() - t0, 1)
    report["python"] = platform.python_version()
    json.dump(report, sys.stdout, indent=2)
    print()


if __name__ == "__main__":
    main()
