"""Time of `fdi campaign plan` on every shipped campaign, printed as JSON.

For each campaign, the whole command (imports, robot loading, planning and the
estimate of :mod:`fdi.campaign.estimate`, which simulates nothing) in a fresh
process, twice: ``cold`` with an empty cache folder (``FDI_CACHE_DIR``: no
remembered URDF check, planned reference, model or calibration), then ``warm``
with the cache the first left. A campaign sized in residual σ calibrates on
full-length copies when cold. The target is at most 2 s warm. A busy machine
inflates every wall time: the load average is printed with them, and each
command's CPU time (user + system of the child process, ``*_cpu_s``), which
a shared machine inflates far less.

    python benchmarks/plan.py [--workers 2] [--campaigns small ur5-faults]
"""

from __future__ import annotations

import argparse
import json
import os
import resource
import subprocess
import sys
import tempfile
import time

from fdi.campaign import available_campaigns


def _children_cpu() -> float:
    use = resource.getrusage(resource.RUSAGE_CHILDREN)
    return use.ru_utime + use.ru_stime


def _command(name: str, workers: int, cache: str) -> tuple[float, float, dict]:
    """Wall time, CPU time and JSON output of one ``fdi campaign plan`` process."""
    c0 = _children_cpu()
    t0 = time.perf_counter()
    done = subprocess.run(
        [sys.executable, "-c", "import sys; from fdi.cli import main; sys.exit(main())"]
        + ["campaign", "plan", name, "--workers", str(workers), "--json"],
        check=True,
        capture_output=True,
        text=True,
        env={**os.environ, "FDI_CACHE_DIR": cache},
    )
    return time.perf_counter() - t0, _children_cpu() - c0, json.loads(done.stdout)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--workers", type=int, default=2)
    parser.add_argument("--campaigns", nargs="+", default=None, help="default: every shipped one")
    args = parser.parse_args()
    rows = {}
    load = os.getloadavg()
    for name in args.campaigns or available_campaigns():
        with tempfile.TemporaryDirectory() as cache:
            cold, cold_cpu, _ = _command(name, args.workers, cache)
            warm, warm_cpu, out = _command(name, args.workers, cache)
        est = out["estimate"]
        rows[name] = {
            "cold_s": round(cold, 2),
            "warm_s": round(warm, 2),
            "cold_cpu_s": round(cold_cpu, 2),
            "warm_cpu_s": round(warm_cpu, 2),
            "runs": out["runs"],
            "estimate_s": est["seconds"],
            "estimate_range_s": [est["low_s"], est["high_s"]],
            "estimate_source": est["source"],
        }
    print(json.dumps({"load_average": [load, os.getloadavg()], "campaigns": rows}, indent=2))


if __name__ == "__main__":
    main()
