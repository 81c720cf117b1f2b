"""Time of ``fdi dataset report`` on a dataset of 10 s runs, printed as JSON.

Builds (or reuses, under ``--cache``) a campaign of ``--runs`` runs of 10 s at 1 kHz on
arm2dof: every fault type on every joint at four sizes (in σ of the fault-free
residual where the type has one) and three onsets, and fault-free runs, full
diagnosis (four detectors calibrated once, every run logged); ``--runs N`` takes
the campaign's deterministic sample of N that keeps every type and the fault-free
runs in proportion (the whole campaign is 1,000 runs). Then times
:func:`fdi.analysis.dataset_report.write_report` on it in this process: wall and
CPU seconds, seconds per stage (reading the logs, replaying and scoring the
detectors over the threshold factors, tables, figures, HTML), and the peak
resident memory (``resource.getrusage``), which stays flat in the number of runs.

    python benchmarks/report.py [--runs 1000] [--cache DIR] [--factors 0.5,1,2] [--workers 1]
                                [--build-only]
"""

from __future__ import annotations

import argparse
import cProfile
import json
import os
import pstats
import resource
import sys
import time
from pathlib import Path

for _var in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_var, "1")

from fdi.analysis.dataset_report import DEFAULT_FACTORS, write_report  # noqa: E402
from fdi.campaign import run_campaign  # noqa: E402

#: 16 types x 2 joints x 4 sizes x 3 onsets x 2 seeds (fewer for the types without a size
#: or a joint) = 612 faulty runs, and 388 fault-free ones: 1,000 runs.
SPEC = """
name = "report-bench"
description = "every fault type and joint of arm2dof at 4 sizes, and fault-free runs, 10 s each"
scenario = "arm2dof-nominal"
duration = 10.0
seed = 7

[faults]
types = ["all"]
joints = []
unit = "sigma"
sizes = { log = [0.5, 64.0], n = 4 }
onset = [1.0, 8.5]
onsets = 3
repeats = 2
duration = 0.3

[faults.by_type.actuator_saturation]
unit = "fraction"
sizes = { log = [0.01, 0.8], n = 4 }

[faults.by_type.loss_of_effectiveness]
unit = "natural"
sizes = { log = [0.002, 0.8], n = 4 }

[faults.by_type.sensor_gain]
unit = "natural"
sizes = { log = [3e-6, 1e-2], n = 4 }

[faults.by_type.friction]
unit = "natural"
sizes = { log = [0.005, 10.0], n = 4 }

[faults.options.sensor_drift]
duration = 1.0

[faults.options.sensor_dropout]
duration = 0.1

[faults.options.external_impulse]
duration = 0.05

[faults.options.external_sine]
frequency = 2.0

[nominal]
runs = 388

[diagnosis]
calibration_runs = 10

[split]
test_fraction = 0.0
"""


def build(cache: Path, runs: int, workers: int) -> Path:
    """The dataset of ``runs`` runs under ``cache`` (made, or completed, by the campaign)."""
    cache.mkdir(parents=True, exist_ok=True)
    spec = cache / "report-bench.toml"
    spec.write_text(SPEC)
    out = cache / f"report-bench-{runs}"
    run_campaign(spec, out, workers=workers, limit=runs, progress=sys.stderr.isatty())
    return out


def _top(profiler: cProfile.Profile, n: int) -> dict[str, float]:
    """The ``n`` functions of ``fdi`` with the most cumulative time (s, under the profiler)."""
    stats = pstats.Stats(profiler).stats  # type: ignore[attr-defined]
    rows = []
    for (file, line, name), (_, _, _, cum, _) in stats.items():
        if "/fdi/" in file:
            rows.append((cum, f"{file[file.rindex('/fdi/') + 1 :]}:{line}({name})"))
    return {k: round(v, 2) for v, k in sorted(rows, reverse=True)[:n]}


def main() -> None:
    """Build or reuse the dataset, time its report, print JSON."""
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--runs", type=int, default=1000, help="runs of the dataset (default 1000)")
    p.add_argument(
        "--cache",
        type=Path,
        default=Path(os.environ.get("TMPDIR", "/tmp")) / "fdi-report-bench",
        help="folder the datasets are kept in between calls",
    )
    p.add_argument("--workers", type=int, default=1, help="processes building the dataset")
    p.add_argument(
        "--factors",
        default=",".join(f"{f:g}" for f in DEFAULT_FACTORS),
        help="threshold factors the ROC sweeps (default: the report's)",
    )
    p.add_argument(
        "--profile",
        type=int,
        default=0,
        metavar="N",
        help="run under cProfile and add the N fdi functions of most cumulative time",
    )
    p.add_argument("--build-only", action="store_true", help="make the dataset, time nothing")
    args = p.parse_args()
    dataset = build(args.cache, args.runs, args.workers)
    if args.build_only:
        print(json.dumps({"dataset": str(dataset)}))
        return
    t0, c0 = time.perf_counter(), time.process_time()
    factors = [float(x) for x in args.factors.split(",")]
    profiler = cProfile.Profile() if args.profile else None
    if profiler is not None:
        profiler.enable()
    result = write_report(dataset, dataset / "report", factors=factors)
    if profiler is not None:
        profiler.disable()
    wall, cpu = time.perf_counter() - t0, time.process_time() - c0
    peak_mb = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024  # KiB on Linux
    s = result.summary
    out = {
        "dataset": str(dataset),
        "runs": s["runs"],
        "fault_free_runs": s["fault_free_runs"],
        "run_seconds": 10.0,
        "factors": s["factors"],
        "seconds": round(wall, 2),
        "cpu_seconds": round(cpu, 2),
        "target_seconds": 60.0,
        "stages_s": {k: round(v, 2) for k, v in result.timings.items()},
        "peak_rss_mb": round(peak_mb, 1),
        "report": str(result.index),
    }
    if profiler is not None:
        out["profile_cumulative_s"] = _top(profiler, args.profile)
    print(json.dumps(out, indent=2))


if __name__ == "__main__":
    main()
