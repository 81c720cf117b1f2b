"""Campaign throughput and dataset loading speed, printed as JSON.

N runs of 10 s at 1 kHz on arm2dof (random faults of the whole taxonomy plus
fault-free runs, full diagnosis: momentum observer, Kalman observer, four
detectors calibrated once, isolation; every run logged) on a local process
pool, then the time to open the dataset and load every run's momentum residual.
Reports wall time split into the parent's fits, the batches (first handed out to
last back) and the manifest; CPU time (user + system) of the parent, of the pool's
workers (their rusage once they have ended) and of the batches as the workers
measured them; runs/s, run-steps/s per wall second and per CPU second of the
batches; the peak resident memory of the parent and of a worker, the dataset's
size on disk, the load average before and after, and the loading rate in
samples/s (one sample = one joint value at one step). The fits go through the
fit cache (``$FDI_CACHE_DIR``): point it at an empty folder to time a cold fit.
With the campaign package's cost model (:mod:`fdi.campaign.estimate`), the
estimate made before the run and its source are printed too, and a finished run
stores this machine's figures there.

    python benchmarks/campaign.py [--runs 1000 4000] [--workers 2] [--batch-size N]
        [--batch-steps N] [--duration 10]

Throughput of the default batches against the 300,000-run-step cap, in one sitting:

    python benchmarks/campaign.py --runs 200 --duration 5 --workers 2 --batch-steps 300000
    python benchmarks/campaign.py --runs 200 --duration 5 --workers 2
"""

from __future__ import annotations

import argparse
import json
import os
import resource
import shutil
import sys
import tempfile
import time
from pathlib import Path

for _var in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_var, "1")

import fdi.datasets  # noqa: E402
from fdi.campaign import load_campaign, make_plan, run_campaign  # noqa: E402
from fdi.io import git_revision  # noqa: E402

SPEC = """
name = "bench-{runs}"
scenario = "arm2dof-nominal"
duration = {duration}
seed = 1

[faults]
types = ["all"]
sizes = [0.02, 0.05, 0.2]
onset = [{onset_lo}, {onset_hi}]
duration = {window}

[sampling]
mode = "random"
count = {faulty}
seed = 1

[nominal]
runs = {nominal}

[diagnosis]
calibration_runs = {calibration}
"""


def _dir_bytes(path: Path) -> int:
    return sum(p.stat().st_size for p in path.rglob("*") if p.is_file())


def _cpu(usage: resource.struct_rusage) -> float:
    return usage.ru_utime + usage.ru_stime


def _estimate(plan, workers: int, batch_size: int | None) -> dict:  # noqa: ANN001
    """The plan's estimate before the run, where the package has the cost model."""
    try:
        from fdi.campaign.estimate import estimate, step_cost
    except ImportError:
        return {}
    try:
        step_cost("?", 2)
    except Exception:  # noqa: BLE001 - an older package: no cost model to print
        return {}
    est = estimate(plan, workers, batch_size=batch_size)
    return {
        "estimate_s": round(est.seconds, 1),
        "estimate_source": est.cost.source,
        "estimate_batches": est.batches,
    }


def bench(
    runs: int,
    workers: int,
    batch_size: int | None,
    duration: float,
    calibration: int,
    tmp: Path,
    batch_steps: int | None = None,
) -> dict:
    nominal = max(1, runs // 50)
    spec_path = tmp / f"bench-{runs}.toml"
    spec_path.write_text(
        SPEC.format(
            runs=runs,
            duration=duration,
            faulty=runs - nominal,
            nominal=nominal,
            calibration=calibration,
            onset_lo=round(0.2 * duration, 3),
            onset_hi=round(0.8 * duration, 3),
            window=round(0.2 * duration, 3),
        )
    )
    plan = make_plan(load_campaign(spec_path))
    before = _estimate(plan, workers, batch_size)
    out = tmp / f"bench-{runs}"
    self0 = resource.getrusage(resource.RUSAGE_SELF)
    kids0 = resource.getrusage(resource.RUSAGE_CHILDREN)
    load0 = os.getloadavg()
    t0 = time.perf_counter()
    result = run_campaign(
        spec_path,
        out,
        workers=workers,
        batch_size=batch_size,
        batch_steps=batch_steps,
        progress=False,
    )
    wall = time.perf_counter() - t0
    # CPU (user + system), s: this process, and the pool's workers once they have ended
    parent_cpu = _cpu(resource.getrusage(resource.RUSAGE_SELF)) - _cpu(self0)
    children_cpu = _cpu(resource.getrusage(resource.RUSAGE_CHILDREN)) - _cpu(kids0)
    load1 = os.getloadavg()
    size = _dir_bytes(out)
    t1 = time.perf_counter()
    ds = fdi.datasets.open(out)
    opened = time.perf_counter() - t1
    name = "residual" if "residual" in fdi.datasets.dataset._sources() else "tau_cmd"
    t2 = time.perf_counter()
    series = ds.series(name)
    loaded = time.perf_counter() - t2
    samples = sum(int(a.size) for a in series.values())
    shutil.rmtree(out)
    return {
        "runs": len(plan),
        "run_duration_s": duration,
        "workers": workers,
        "batch_size": batch_size,
        "batch_steps": batch_steps,
        "calibration_runs_in_parent": calibration,
        "ok": result.ok,
        "diverged": result.diverged,
        "failed": result.failed,
        "wall_s": round(wall, 2),
        **before,
        "fits_made": result.fits_made,
        "fits_cached": result.fits_cached,
        "fit_s": round(result.fit_s, 2),
        "runs_s": round(result.runs_s, 2),
        "manifest_s": round(result.manifest_s, 2),
        "parent_cpu_s": round(parent_cpu, 2),
        "workers_cpu_s": round(children_cpu, 2),
        "batches_cpu_s": round(result.worker_cpu_s, 2),
        "runs_per_s": round(len(plan) / wall, 2),
        "run_steps_per_s": round(plan.run_steps / wall),
        "run_steps_per_s_in_runs": round(plan.run_steps / result.runs_s),
        "run_steps_per_cpu_s": round(plan.run_steps / result.worker_cpu_s),
        "load_average_before": [round(x, 2) for x in load0],
        "load_average_after": [round(x, 2) for x in load1],
        "parent_peak_rss_mb": round(result.parent_peak_rss_bytes / 2**20, 1),
        "worker_peak_rss_mb": round(result.worker_peak_rss_bytes / 2**20, 1),
        "dataset_bytes": size,
        "dataset_mb_per_run": round(size / len(plan) / 1e6, 3),
        "open_s": round(opened, 4),
        "load_series": name,
        "load_s": round(loaded, 3),
        "load_samples": samples,
        "load_samples_per_s": round(samples / loaded),
    }


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("--runs", type=int, nargs="+", default=[1000])
    p.add_argument("--workers", type=int, default=os.cpu_count() or 1)
    p.add_argument("--batch-size", type=int, default=None, help="default: the runner's choice")
    p.add_argument("--batch-steps", type=int, default=None, help="default: the runner's choice")
    p.add_argument("--duration", type=float, default=10.0)
    p.add_argument("--tmp", type=Path, default=None, help="folder for the datasets")
    p.add_argument(
        "--calibration-runs",
        type=int,
        default=4,
        help="fault-free runs the parent calibrates on (diagnosis.calibration_runs, >= 1)",
    )
    args = p.parse_args()
    with tempfile.TemporaryDirectory(dir=args.tmp) as tmp:
        results = [
            bench(
                n,
                args.workers,
                args.batch_size,
                args.duration,
                args.calibration_runs,
                Path(tmp),
                args.batch_steps,
            )
            for n in args.runs
        ]
    out = {
        "benchmark": "campaign",
        "git_revision": git_revision(),
        "cpus": os.cpu_count(),
        "load_average": os.getloadavg(),
        "results": results,
    }
    json.dump(out, sys.stdout, indent=2)
    sys.stdout.write("\n")


if __name__ == "__main__":
    main()
