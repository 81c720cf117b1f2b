"""Draw-to-draw spread of the calibrated thresholds of a base (prints JSON).

For each training draw (``[diagnosis.training] seed``: other noise seeds of the same
training runs; the identified model and the Kalman intensity keep their own), the base
is fitted once (``fdi.fit(..., cache=False)``) and the pooled training series the
calibration was fitted on are kept; every tail-fit variant (``--variants PEAKS,MARGIN``,
:class:`fdi.detect.tail.TailSpec`) then recalibrates the detectors on those same series
(:func:`fdi.monitor.wiring.calibrate_series`), so the variants are compared on the same
draws. Printed per variant and detector: each channel's threshold per draw and its min,
median, max and coefficient of variation; per draw the fit's wall time. See
``docs/calibration-spread.md``::

    python benchmarks/threshold_spread.py --draws 0 1 2 3 4 5 --runs 15 --variants 20,0 60,0 60,1
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import platform
import time
from collections.abc import Sequence
from typing import Any

import numpy as np

import fdi
import fdi.sim.training as training
from fdi.detect.tail import TailSpec
from fdi.monitor.wiring import calibrate_series
from fdi.robot import Robot
from fdi.sim.calibration import sensor_model


def draw_series(base: str, draw: int, runs: int | None) -> tuple[Any, dict, Any, float]:
    """Fit ``base`` on training draw ``draw``; the pooled series its thresholds were fitted on."""
    scenario = fdi.Scenario.load(base)
    spec = scenario.diagnosis
    train = dataclasses.replace(spec.training, seed=draw, runs=runs or spec.training.runs)
    scenario = scenario.replace(diagnosis=dataclasses.replace(spec, training=train))
    kept: dict[str, Any] = {}
    pooled = training.pooled

    def keep(runs_: Any, spec_: Any, dt: float) -> dict[str, np.ndarray]:
        out = pooled(runs_, spec_, dt)
        kept.update(series=out, spec=spec_)
        return out

    training.pooled = keep  # the fit's own call, observed: its result is returned unchanged
    try:
        t0 = time.perf_counter()
        fdi.fit(scenario, cache=False)
        wall = time.perf_counter() - t0
    finally:
        training.pooled = pooled
    if "series" not in kept:
        raise SystemExit(f"{base} does not calibrate on training motions")
    return scenario, kept["series"], kept["spec"], wall


def thresholds(scenario: Any, series: dict, spec: Any, tail: TailSpec) -> dict[str, list[float]]:
    """Each detector's thresholds per channel, calibrated on ``series`` with ``tail``."""
    robot = Robot.load(scenario.robot)
    cal = calibrate_series(
        dataclasses.replace(spec, tail=tail),
        series,
        dt=scenario.dt,
        robot=robot.name,
        joint_names=tuple(robot.joint_names),
        fingerprint="spread",
        sensors=sensor_model(scenario),
    )
    out = {}
    for name, c in cal.detectors.items():
        th = getattr(c.detector, "threshold", None)
        if th is not None:
            out[name] = [float(x) for x in np.atleast_1d(th)]
    return out


def summary(rows: list[list[float]]) -> dict[str, list[float]]:
    a = np.asarray(rows)
    return {
        "min": a.min(0).round(3).tolist(),
        "median": np.median(a, 0).round(3).tolist(),
        "max": a.max(0).round(3).tolist(),
        "cv": (a.std(0, ddof=1) / a.mean(0)).round(3).tolist() if len(a) > 1 else [],
    }


def main(argv: Sequence[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--base", default="arm2dof-nominal")
    parser.add_argument("--draws", type=int, nargs="+", default=[0, 1, 2, 3, 4, 5])
    parser.add_argument("--runs", type=int, default=None, help="training runs per motion")
    parser.add_argument("--variants", nargs="+", default=["20,0"], help="PEAKS,MARGIN each")
    args = parser.parse_args(argv)
    tails = {v: TailSpec(int(v.split(",")[0]), float(v.split(",")[1])) for v in args.variants}
    rows: dict[str, dict[str, list[list[float]]]] = {v: {} for v in tails}
    walls = []
    for draw in args.draws:
        scenario, series, spec, wall = draw_series(args.base, draw, args.runs)
        walls.append(round(wall, 1))
        for v, tail in tails.items():
            for name, th in thresholds(scenario, series, spec, tail).items():
                rows[v].setdefault(name, []).append(th)
    report = {
        "base": args.base,
        "draws": args.draws,
        "runs": args.runs,
        "fit_wall_s": walls,
        "python": platform.python_version(),
        "variants": {
            v: {name: {"per_draw": r, **summary(r)} for name, r in by.items()}
            for v, by in rows.items()
        },
    }
    print(json.dumps(report, indent=1))


if __name__ == "__main__":
    main()
