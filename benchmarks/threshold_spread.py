"""Draw-to-draw spread of the calibrated thresholds of a base (prints JSON).

For each training draw (``[diagnosis.training] seed``: other noise seeds of the same
training runs; the identified model and the Kalman intensity keep their own), the base
is fitted once (``fdi.fit(..., cache=False)``) and the pooled training series the
calibration was fitted on are kept; every tail-fit variant (``--variants PEAKS,MARGIN``,
:class:`fdi.detect.tail.TailSpec`) then recalibrates the detectors on those same series
(:func:`fdi.monitor.wiring.calibrate_series`), so the variants are compared on the same
draws. Printed per variant and detector: each channel's threshold per draw and its min,
median, max and coefficient of variation; per variant, draw and channel of the CUSUM
(``tails``) what its tail fit rests on: the excursions above the tail quantile, ``u₂``,
``β̂`` and the decades extrapolated (``None`` where the threshold is not a tail fit's
level, e.g. raised to the white-noise floor); per draw the fit's wall time. See
``docs/calibration-spread.md``::

    python benchmarks/threshold_spread.py --draws 0 1 2 3 4 5 --runs 15 --variants 20,0 60,0 60,1
    python benchmarks/threshold_spread.py --base ur5-nominal --draws 0 1 2 --runs 21 \\
        --variants 20,0 60,0 60,1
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
import fdi.detect.fitting as fitting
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


def thresholds(
    scenario: Any, series: dict, spec: Any, tail: TailSpec
) -> tuple[dict[str, list[float]], list[dict[str, Any] | None]]:
    """Each detector's thresholds per channel, calibrated on ``series`` with ``tail``.

    Returns:
        The thresholds by detector, and per CUSUM channel the tail fit whose level is
        its threshold (``excursions``, ``u2``, ``beta``, ``decades``), else ``None``.
    """
    robot = Robot.load(scenario.robot)
    made: list[Any] = []
    fit_channel = fitting.fit_channel

    def keep(*args: Any, **kw: Any) -> Any:
        out = fit_channel(*args, **kw)
        made.append(out)
        return out

    fitting.fit_channel = keep  # the calibration's own calls, observed, results unchanged
    try:
        cal = calibrate_series(
            dataclasses.replace(spec, tail=tail),
            series,
            dt=scenario.dt,
            robot=robot.name,
            joint_names=tuple(robot.joint_names),
            fingerprint="spread",
            sensors=sensor_model(scenario),
        )
    finally:
        fitting.fit_channel = fit_channel
    out = {}
    for name, c in cal.detectors.items():
        th = getattr(c.detector, "threshold", None)
        if th is not None:
            out[name] = [float(x) for x in np.atleast_1d(th)]
    tails: list[dict[str, Any] | None] = []
    for h in out.get("cusum", []):
        match = [f for f in made if f.tail_level is not None and abs(f.level - h) <= 1e-9 * h]
        f = match[0] if match else None
        tails.append(
            None
            if f is None
            else {
                "excursions": f.excursions,
                "u2": round(float(f.tail_level), 3),
                "beta": round(float(f.tail_scale), 3),
                "decades": round(f.extrapolation, 3),
            }
        )
    return out, tails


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
    fits: dict[str, list[list[dict[str, Any] | None]]] = {v: [] for v in tails}
    walls = []
    for draw in args.draws:
        scenario, series, spec, wall = draw_series(args.base, draw, args.runs)
        walls.append(round(wall, 1))
        for v, tail in tails.items():
            got, cusum_tails = thresholds(scenario, series, spec, tail)
            for name, th in got.items():
                rows[v].setdefault(name, []).append(th)
            fits[v].append(cusum_tails)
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
        "tails": fits,
    }
    print(json.dumps(report, indent=1))


if __name__ == "__main__":
    main()
