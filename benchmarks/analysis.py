"""Offline replay throughput of every shipped detector, printed as JSON.

The calibrations come from one short run of the nominal arm; the inputs are
fault-free-like series drawn from each detector's noise model
(``x = offset + scale · N(0, 1)``, and ``χ²(dof)`` NIS for the χ² test), for
``--runs`` runs of ``--steps`` steps. A sample is one channel of one run at one
step and one threshold: samples/s = steps × runs × channels × thresholds / s.
Measured at the calibrated threshold alone and over a sweep of thresholds,
best of ``--repeat``, in one process with BLAS pinned to one thread, as wall
time and as the process's CPU time (which a busy machine inflates less).

    python benchmarks/analysis.py [--runs 512] [--steps 8000] [--sweep 4] [--repeat 3]
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import os
import sys
import time

for _var in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_var, "1")

import numpy as np  # noqa: E402

import fdi  # noqa: E402
from fdi.analysis.replay import ReplayInput, replay, replay_input  # noqa: E402


def _inputs(template: ReplayInput, runs: int, steps: int, seed: int) -> list[ReplayInput]:
    rng = np.random.default_rng(seed)
    noise = template.calibration.noise
    offset, scale = np.asarray(noise.offset), np.asarray(noise.scale)
    c = template.x.shape[1]
    out = []
    for b in range(runs):
        if template.joints == (0,) * c:  # a NIS: χ²(dof) samples
            dof = int(getattr(template.calibration.detector, "dof", 1))
            x = rng.chisquare(dof, (steps, c)) * scale
        else:
            x = offset + scale * rng.standard_normal((steps, c))
        out.append(dataclasses.replace(template, run=f"run-{b:04d}", x=x))
    return out


def _best(fn, repeat: int) -> tuple[float, float]:
    """Best wall and best CPU seconds of ``repeat`` calls."""
    wall = cpu = float("inf")
    for _ in range(repeat):
        t0, c0 = time.perf_counter(), time.process_time()
        fn()
        wall = min(wall, time.perf_counter() - t0)
        cpu = min(cpu, time.process_time() - c0)
    return wall, cpu


def _rate(samples: int, seconds: tuple[float, float]) -> dict:
    wall, cpu = seconds
    return {
        "seconds": round(wall, 4),
        "samples_per_s": round(samples / wall),
        "cpu_seconds": round(cpu, 4),
        "samples_per_cpu_s": round(samples / cpu),
    }


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--runs", type=int, default=512)
    p.add_argument("--steps", type=int, default=8000)
    p.add_argument("--sweep", type=int, default=4, help="thresholds in the sweep")
    p.add_argument("--repeat", type=int, default=3, help="best of this many timings")
    args = p.parse_args(argv)

    run = fdi.simulate(fdi.Scenario.load("arm2dof-nominal").replace(duration=1.0))
    factors = np.geomspace(0.5, 2.0, args.sweep)
    result: dict = {
        "load_average_start": [round(x, 2) for x in os.getloadavg()],
        "runs": args.runs,
        "steps_per_run": args.steps,
        "sweep_thresholds": args.sweep,
        "target_samples_per_s": 20_000_000,
        "detectors": {},
    }
    for i, name in enumerate(run.detectors):
        inputs = _inputs(replay_input(run, name), args.runs, args.steps, seed=i)
        channels = inputs[0].x.shape[1]
        samples = args.runs * (args.steps - inputs[0].warmup) * channels
        one = _best(lambda inputs=inputs, name=name: replay(inputs, name), args.repeat)
        sweep = _best(
            lambda inputs=inputs, name=name: replay(inputs, name, factors=factors), args.repeat
        )
        result["detectors"][name] = {
            "channels": channels,
            "config": fdi.detect.detector_config_to_dict(inputs[0].calibration.detector),
            "calibrated_threshold": _rate(samples, one),
            "sweep": _rate(samples * args.sweep, sweep),
        }
    result["load_average_end"] = [round(x, 2) for x in os.getloadavg()]
    result["python"] = sys.version.split()[0]
    result["numpy"] = np.__version__
    json.dump(result, sys.stdout, indent=2)
    sys.stdout.write("\n")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
