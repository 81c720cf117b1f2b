"""Fault-tolerant control on arm2dof-nominal: what adapt and compensate buy, and what they cost.

Prints JSON. Every case runs four ways on the same seeds: ``none``, ``adapt``,
``compensate`` and ``both`` (``[diagnosis.tolerance]``, defaults otherwise:
``gain_boost = 2``, ``full_boost_at = 0.1``).

``tolerance``: one actuator fault (``actuator_bias`` and
``loss_of_effectiveness`` at 5 % and 20 %, see :func:`fdi.faults.sizing.fault_size`,
on each joint) at ``t0 = 2 s`` for 1.5 s of a 4 s run. Per mode, the mean over
seeds of the tool-point tracking RMSE (m) before the fault (``rmse_before_m``,
``[t0 - 1, t0)``), in the transient after the isolation
(``rmse_transient_m``, ``[t0 + 0.05, t0 + 0.5)``), once settled
(``rmse_after_m``, the run metric's ``[t0 + 0.5, t1)``) and after the fault ends
(``rmse_end_m``, ``[t1, t1 + 0.5)``); the peak error over the fault; the
detection delay of the primary detector (s); how often the fault was isolated
on its joint as an actuator or external fault (the trigger of both actions); and the
masking measures: ``residual_z``, the mean normalised momentum residual
``|r - offset| / scale`` of the faulted joint over ``[t0 + 0.1, t1)`` (in
standard deviations of the fault-free residual; the threshold detector alarms
at ``threshold_z``), and ``error_ratio``, the mean tracking error over the same
window relative to ``none`` (what a tracking-error monitor would still see).

``second_fault``: a first ``actuator_bias`` of 20 % on a joint from ``t = 1.5 s``
to the end, then a second ``actuator_bias`` of 5 % at ``t = 2.5 s`` for 1 s,
on the same or on the other joint; per mode and detector the rate at which the
second fault is detected and its mean delay (s).

Usage: ``python benchmarks/tolerance.py [--seeds N]`` (default 3 seeds: 7, 8, 9).
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import platform
import sys
import time
from typing import Any

import numpy as np

import fdi
from fdi.faults import FaultSpec, FaultType
from fdi.faults.sizing import fault_size
from fdi.monitor.spec import ToleranceSpec

MODES = {
    "none": ToleranceSpec(),
    "adapt": ToleranceSpec(adapt=True),
    "compensate": ToleranceSpec(compensate=True),
    "both": ToleranceSpec(adapt=True, compensate=True),
}
TYPES = (FaultType.ACTUATOR_BIAS, FaultType.LOSS_OF_EFFECTIVENESS)
FRACTIONS = (0.05, 0.2)
T0, LENGTH, DURATION = 2.0, 1.5, 4.0


def _scenario(base: fdi.Scenario, name: str, seed: int, mode: str, faults: tuple[FaultSpec, ...]):
    diagnosis = dataclasses.replace(base.diagnosis, tolerance=MODES[mode])
    return base.replace(name=name, seed=seed, faults=faults, diagnosis=diagnosis)


def _rms(x: np.ndarray) -> float | None:
    return float(np.sqrt(np.mean(x * x))) if x.size else None


def _mean(values: list[Any]) -> float | None:
    v = [float(x) for x in values if x is not None]
    return float(np.mean(v)) if v else None


def _window(run: fdi.Run, a: float, b: float) -> np.ndarray:
    return (run.t >= a - 1e-9) & (run.t < b - 1e-9)


def _tolerance_case(run: fdi.Run, joint: int) -> dict[str, Any]:
    d = run.metrics["diagnosis"][0]
    err = np.linalg.norm(run.ee_error, axis=1)
    t1 = T0 + LENGTH
    cal = run.metadata["diagnosis"]["detectors"]["threshold"]
    offset = np.asarray(cal["offset"], dtype=float)[joint - 1]
    scale = np.asarray(cal["scale"], dtype=float)[joint - 1]
    steady = _window(run, T0 + 0.1, t1)
    z = np.abs(run.residual[steady, joint - 1] - offset) / scale
    return {
        "rmse_before_m": _rms(err[_window(run, T0 - 1.0, T0)]),
        "rmse_transient_m": _rms(err[_window(run, T0 + 0.05, T0 + 0.5)]),
        "rmse_after_m": d["rmse_after_m"],
        "rmse_end_m": _rms(err[_window(run, t1, t1 + 0.5)]),
        "peak_m": float(err[_window(run, T0, t1)].max()),
        "delay_s": d["delay"],
        "diagnosed": bool(
            d["isolated_joint"] == run.joint_names[joint - 1]
            and d["isolated_class"] in ("actuator", "external")
        ),
        "residual_z": float(z.mean()),
        "threshold_z": float(np.asarray(cal["threshold"], dtype=float).reshape(-1)[0]),
        "mean_error_m": float(err[steady].mean()),
    }


def tolerance(base: fdi.Scenario, robot: fdi.Robot, seeds: list[int]) -> list[dict[str, Any]]:
    """Single actuator faults, four modes: tracking, delay and masking (module docstring)."""
    cases, scenarios = [], []
    for ft in TYPES:
        for frac in FRACTIONS:
            for j in (1, 2):
                size = fault_size(ft, frac, robot, j)
                fault = FaultSpec(type=ft, joint=j, t=T0, duration=LENGTH, size=size)
                cases.append((ft, frac, j, size))
                for mode in MODES:
                    for seed in seeds:
                        name = f"{ft}-{frac}-j{j}-{mode}-s{seed}"
                        scenarios.append(_scenario(base, name, seed, mode, (fault,)))
    runs = {r.name: r for r in fdi.simulate(scenarios)}
    out = []
    for ft, frac, j, size in cases:
        modes: dict[str, dict[str, Any]] = {}
        for mode in MODES:
            rows = [_tolerance_case(runs[f"{ft}-{frac}-j{j}-{mode}-s{s}"], j) for s in seeds]
            agg = {k: _mean([r[k] for r in rows]) for k in rows[0] if k != "diagnosed"}
            agg["diagnosed_rate"] = _mean([r["diagnosed"] for r in rows])
            modes[mode] = agg
        ref = modes["none"]["mean_error_m"]
        for agg in modes.values():
            agg["error_ratio"] = agg.pop("mean_error_m") / ref if ref else None
        entry = {"type": ft, "fraction": frac, "joint": j, "size": size, "modes": modes}
        out.append(entry)
    return out


def second_fault(base: fdi.Scenario, robot: fdi.Robot, seeds: list[int]) -> list[dict[str, Any]]:
    """A 5 % bias after a compensated 20 % bias, on the same or the other joint, four modes."""
    ft = FaultType.ACTUATOR_BIAS
    cases, scenarios = [], []
    for j1 in (1, 2):
        for j2 in (j1, 3 - j1):
            first = FaultSpec(type=ft, joint=j1, t=1.5, size=fault_size(ft, 0.2, robot, j1))
            second = FaultSpec(
                type=ft, joint=j2, t=2.5, duration=1.0, size=fault_size(ft, 0.05, robot, j2)
            )
            cases.append((j1, j2))
            for mode in MODES:
                for seed in seeds:
                    name = f"second-j{j1}-j{j2}-{mode}-s{seed}"
                    scenarios.append(_scenario(base, name, seed, mode, (first, second)))
    runs = {r.name: r for r in fdi.simulate(scenarios)}
    out = []
    for j1, j2 in cases:
        modes: dict[str, dict[str, Any]] = {}
        for mode in MODES:
            rs = [runs[f"second-j{j1}-j{j2}-{mode}-s{s}"] for s in seeds]
            per: dict[str, Any] = {}
            for det in rs[0].metrics["detectors"]:
                found = [bool(r.metrics["detectors"][det]["detected"][1]) for r in rs]
                delays = [r.metrics["detectors"][det]["delay"][1] for r in rs]
                per[det] = {"detected_rate": _mean(found), "delay_s": _mean(delays)}
            first_iso = [
                r.metrics["diagnosis"][0]["isolated_joint"] == r.joint_names[j1 - 1] for r in rs
            ]
            per["first_diagnosed_rate"] = _mean(first_iso)
            per["rmse_after_second_m"] = _mean(
                [r.metrics["diagnosis"][1]["rmse_after_m"] for r in rs]
            )
            modes[mode] = per
        out.append({"first_joint": j1, "second_joint": j2, "modes": modes})
    return out


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seeds", type=int, default=3, help="seeds per case (from 7)")
    args = parser.parse_args()
    seeds = list(range(7, 7 + args.seeds))
    robot = fdi.Robot.load("arm2dof")
    base = fdi.Scenario.load("arm2dof-nominal").replace(duration=DURATION)
    t_start = time.perf_counter()
    single = tolerance(base, robot, seeds)
    t_single = time.perf_counter() - t_start
    double = second_fault(base, robot, seeds)
    result = {
        "benchmark": "tolerance",
        "scenario": base.name,
        "duration_s": DURATION,
        "seeds": seeds,
        "modes": {k: dataclasses.asdict(v) for k, v in MODES.items()},
        "tolerance": single,
        "second_fault": double,
        "wall_s": {
            "tolerance": round(t_single, 2),
            "second_fault": round(time.perf_counter() - t_start - t_single, 2),
        },
        "python": sys.version.split()[0],
        "machine": platform.machine(),
    }
    json.dump(result, sys.stdout, indent=1)
    print()


if __name__ == "__main__":
    main()
