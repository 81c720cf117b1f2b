"""Closed-loop throughput of the paper scenario (fuzzy PID), printed as JSON.

Run-steps per second at batch 1 and at a large batch, with logging off and on,
with the full diagnosis (observers, detectors, isolation; the default) and
without it, the logging cost per run-step on its own, and the cost of the bare Pinocchio
calls one step needs, one state per call and through the batched kernels
(measured in the same process, so the ratios hold on a noisy machine). One
process, one core: BLAS threads are pinned to 1.

The paper scenario runs the described loop (the fuzzy PID on the Kalman
observer's error rate, gains adapted from the diagnosis); ``batch_N_measured_rate``
is the same batch on the measured error rate without the adaptation (and
``batch_N_described_over_measured_rate`` the CPU ratio of the two, run in turn), and the
runs without the diagnosis read the measured error rate too. The runs of a batch
are one physical arm (the scenario's, its seed pinned) with other noise seeds, as
in a campaign; ``--ideal`` runs the exact model instead.

    python benchmarks/throughput.py [--batch 256] [--duration 8] [--repeat 3] [--pairs 6]
                                    [--ideal]
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import os
import sys
import tempfile
import time

for _var in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_var, "1")

import numpy as np  # noqa: E402
import pinocchio as pin  # noqa: E402

import fdi  # noqa: E402
from fdi.control import SignalSource  # noqa: E402
from fdi.robot import Robot  # noqa: E402


def _scenarios(
    batch: int,
    duration: float,
    diagnosis: bool = True,
    measured: bool = False,
    ideal: bool = False,
) -> list[fdi.Scenario]:
    base = fdi.Scenario.load("paper").pin_arm().replace(duration=duration)
    if ideal:
        base = base.ideal()
    if measured or not diagnosis:
        # the loop of before: the fuzzy PID reads the measured error rate, no adaptation
        # (the observer's estimate needs the diagnosis)
        controller = dataclasses.replace(base.controller, error_rate=SignalSource.MEASURED)
        tolerance = dataclasses.replace(base.diagnosis.tolerance, adapt=False)
        diag = dataclasses.replace(base.diagnosis, tolerance=tolerance)
        base = base.replace(controller=controller, diagnosis=diag)
    if not diagnosis:
        base = base.replace(diagnosis=dataclasses.replace(base.diagnosis, enabled=False))
    return [base.replace(name=f"paper-{i:04d}", seed=base.seed + i) for i in range(batch)]


def _best(fn, repeat: int) -> float:
    best = float("inf")
    for _ in range(repeat):
        t0 = time.perf_counter()
        fn()
        best = min(best, time.perf_counter() - t0)
    return best


def _loop_rate(scenarios, repeat: int, log: bool) -> dict:
    steps = sum(s.n_steps for s in scenarios)
    with tempfile.TemporaryDirectory() as tmp:
        seconds = _best(lambda: fdi.simulate(scenarios, log_dir=tmp if log else None), repeat)
    return {"seconds": round(seconds, 4), "run_steps_per_s": round(steps / seconds)}


def _paired_cost(a, b, pairs: int) -> dict:
    """CPU time of simulating ``a`` over that of ``b``, the two in turn.

    Each pair's ratio is taken on the process's CPU clock, so a change of the machine's
    speed between pairs cancels; the pairs alternate which runs first (A B, B A, ...),
    since the first of a pair pays for memory the second reuses. The median is the figure.
    """
    ratios = []
    for i in range(pairs):
        cpu = {}
        for name in "ab" if i % 2 == 0 else "ba":
            t0 = time.process_time()
            fdi.simulate(a if name == "a" else b)
            cpu[name] = time.process_time() - t0
        ratios.append(cpu["a"] / cpu["b"])
    ratios.sort()
    return {
        "pairs": pairs,
        "cpu_ratio_median": round(float(np.median(ratios)), 4),
        "cpu_ratio_min": round(ratios[0], 4),
        "cpu_ratio_max": round(ratios[-1], 4),
    }


def _pinocchio_per_step(robot: Robot, gravity: bool, n: int = 20000) -> float:
    """µs per run-step of the Pinocchio calls alone: ABA for the plant (+ g for the controller)."""
    rng = np.random.default_rng(0)
    q = rng.uniform(-1, 1, (n, robot.nv))
    v = rng.uniform(-1, 1, (n, robot.nv))
    tau = rng.uniform(-10, 10, (n, robot.nv))
    model, data = robot.model, robot.data
    t0 = time.perf_counter()
    for i in range(n):
        pin.aba(model, data, q[i], v[i], tau[i])
        if gravity:
            pin.computeGeneralizedGravity(model, data, q[i])
    return (time.perf_counter() - t0) / n * 1e6


def _pinocchio_batched_per_step(robot: Robot, gravity: bool, batch: int, n: int = 200) -> float:
    """µs per run-step of the same calls through the batched kernels the loop uses."""
    rng = np.random.default_rng(0)
    q = rng.uniform(-1, 1, (batch, robot.nv))
    v = rng.uniform(-1, 1, (batch, robot.nv))
    tau = rng.uniform(-10, 10, (batch, robot.nv))
    robot.forward_dynamics(q, v, tau)
    t0 = time.perf_counter()
    for _ in range(n):
        robot.forward_dynamics(q, v, tau)
        if gravity:
            robot.gravity(q)
    return (time.perf_counter() - t0) / (n * batch) * 1e6


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--batch", type=int, default=256)
    p.add_argument("--duration", type=float, default=8.0, help="simulated seconds per run")
    p.add_argument("--repeat", type=int, default=3, help="best of this many timings")
    p.add_argument("--ideal", action="store_true", help="the exact model as the plant")
    p.add_argument(
        "--pairs", type=int, default=6, help="alternated pairs for the described loop's cost"
    )
    args = p.parse_args(argv)

    one = _scenarios(1, args.duration, ideal=args.ideal)
    many = _scenarios(args.batch, args.duration, ideal=args.ideal)
    bare_one = _scenarios(1, args.duration, diagnosis=False, ideal=args.ideal)
    bare_many = _scenarios(args.batch, args.duration, diagnosis=False, ideal=args.ideal)
    # warm caches (URDF, rule base, surface) and fit the detector calibration once
    t0 = time.perf_counter()
    fdi.simulate(one)
    calibration_s = time.perf_counter() - t0

    rep = max(1, args.repeat - 1)
    b1_off = _loop_rate(one, args.repeat, log=False)
    b1_on = _loop_rate(one, args.repeat, log=True)
    bn_off = _loop_rate(many, rep, log=False)
    bn_on = _loop_rate(many, rep, log=True)
    bare_b1_on = _loop_rate(bare_one, args.repeat, log=True)
    bare_bn_off = _loop_rate(bare_many, rep, log=False)
    bare_bn_on = _loop_rate(bare_many, rep, log=True)
    measured = _scenarios(args.batch, args.duration, measured=True, ideal=args.ideal)
    measured_bn_off = _loop_rate(measured, rep, False)
    described_cost = _paired_cost(many, measured, args.pairs)

    runs = fdi.simulate(many[: min(32, args.batch)])
    steps = sum(r.n_steps for r in runs)
    with tempfile.TemporaryDirectory() as tmp:
        log_s = _best(lambda: [fdi.write_run(r, f"{tmp}/{r.name}.mcap") for r in runs], 3)

    robot = Robot.load("arm2dof")
    gravity = bool(one[0].controller.gravity_compensation)
    pin_batched = _pinocchio_batched_per_step(robot, gravity, args.batch)
    result = {
        "scenario": "paper",
        "arm": "ideal" if args.ideal else "true (plant.mismatch)",
        "controller": one[0].controller.kind.value,
        "duration_s": args.duration,
        "steps_per_run": one[0].n_steps,
        "diagnosis": "momentum + Kalman observers, threshold/CUSUM/GLR/chi2, isolation",
        "first_run_with_calibration_s": round(calibration_s, 3),
        "batch_1": {"logging_off": b1_off, "logging_on": b1_on},
        f"batch_{args.batch}": {"logging_off": bn_off, "logging_on": bn_on},
        # the fuzzy PID on the measured error rate, without the adaptation: the loop of before
        f"batch_{args.batch}_measured_rate": {"logging_off": measured_bn_off},
        # the described loop's CPU over the loop of before, in turn (target: <= 1.05)
        f"batch_{args.batch}_described_over_measured_rate": described_cost,
        "without_diagnosis": {
            "batch_1": {"logging_on": bare_b1_on},
            f"batch_{args.batch}": {"logging_off": bare_bn_off, "logging_on": bare_bn_on},
        },
        "logging_us_per_run_step": round(log_s / steps * 1e6, 3),
        "pinocchio_us_per_run_step": round(_pinocchio_per_step(robot, gravity), 3),
        f"pinocchio_batched_us_per_run_step_at_batch_{args.batch}": round(pin_batched, 3),
        "pinocchio_calls_per_run_step": "aba + computeGeneralizedGravity" if gravity else "aba",
        # the loop's cost per run-step over that of the batched Pinocchio calls it
        # needs, both measured here: how far the loop is from the dynamics' own floor
        "ratio_to_pinocchio_batched": {
            "with_diagnosis_and_logs": round(1e6 / bn_on["run_steps_per_s"] / pin_batched, 2),
            "without_diagnosis_with_logs": round(
                1e6 / bare_bn_on["run_steps_per_s"] / pin_batched, 2
            ),
        },
        "targets_run_steps_per_s": {
            "batch_1_logging_on_with_diagnosis": 20000,
            f"batch_{args.batch}_logging_on_with_diagnosis": 200000,
        },
        "python": sys.version.split()[0],
        "numpy": np.__version__,
        "pinocchio": pin.__version__,
    }
    json.dump(result, sys.stdout, indent=2)
    sys.stdout.write("\n")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
