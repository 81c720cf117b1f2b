"""Detector step cost: microseconds per online update and per run-step at batch 256 (prints JSON).

Also times the offline pass (:meth:`BatchDetector.run`) over 60 s at 1 kHz of one run
and of a batch of 16, and a calibration on 60 s of fault-free noise.
"""

from __future__ import annotations

import json
import platform
import sys
import time
import timeit

import numpy as np

from fdi.detect import (
    CalibrationTarget,
    Chi2,
    Cusum,
    DetectorConfig,
    Glr,
    NoiseModel,
    Threshold,
    calibrate,
    make_detector,
)

DT = 1e-3
BATCH = 256

CASES: dict[str, DetectorConfig] = {
    "threshold": Threshold(),
    "threshold_debounce3_hold10": Threshold(debounce=3, hold=10),
    "cusum": Cusum(),
    "glr_window25": Glr(window=25),
    "glr_window50": Glr(window=50),
    "glr_window100": Glr(window=100),
    "chi2": Chi2(),
    "chi2_window10": Chi2(window=10),
}


def step_us(config: DetectorConfig, batch: int, nv: int, *, number: int = 500) -> float:
    rng = np.random.default_rng(0)
    x = rng.standard_normal((batch, nv))
    if isinstance(config, Chi2):
        x = x * x
    det = make_detector(config, noise=NoiseModel.identity(nv), dt=DT)
    det.reset(batch, nv)

    def step() -> None:
        det.update(x, 0.5)

    step()
    return min(timeit.repeat(step, number=number, repeat=5)) / number * 1e6


def best_s(fn, repeat: int = 3) -> float:  # type: ignore[no-untyped-def]
    times = []
    for _ in range(repeat):
        t0 = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t0)
    return min(times)


def main() -> None:
    result: dict[str, object] = {
        "unit": "microseconds",
        "batch": BATCH,
        "python": sys.version.split()[0],
        "numpy": np.__version__,
        "machine": platform.machine(),
    }
    rng = np.random.default_rng(1)
    one = rng.standard_normal((60_000, 2))
    sixteen = rng.standard_normal((60_000, 16, 2))
    for name, config in CASES.items():
        entry: dict[str, float] = {}
        for nv in (2, 6):
            per_step = step_us(config, BATCH, nv)
            entry[f"nv{nv}_per_step"] = round(per_step, 2)
            entry[f"nv{nv}_per_run_step"] = round(per_step / BATCH, 4)
        entry["batch1_nv2_per_step"] = round(step_us(config, 1, 2, number=2000), 2)
        det = make_detector(config, dt=DT)
        a = one * one if isinstance(config, Chi2) else one
        b = sixteen * sixteen if isinstance(config, Chi2) else sixteen
        entry["offline_60s_1run_s"] = round(best_s(lambda a=a, det=det: det.run(a)), 4)
        entry["offline_60s_16runs_s"] = round(best_s(lambda b=b, det=det: det.run(b), repeat=1), 4)
        entry["calibrate_60s_s"] = round(
            best_s(
                lambda a=a, config=config: calibrate(
                    a, config, dt=DT, target=CalibrationTarget(1.0)
                ),
                repeat=1,
            ),
            4,
        )
        result[name] = entry
    json.dump(result, sys.stdout, indent=2)
    sys.stdout.write("\n")


if __name__ == "__main__":
    main()
