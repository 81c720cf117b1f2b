"""Time of `fdi campaign plan` on every shipped campaign, printed as JSON.

For each campaign, the whole command (imports, robot loading, planning and the
estimate of :mod:`fdi.campaign.estimate`, which simulates nothing) in a fresh
process, twice: ``cold`` with an empty cache folder (``FDI_CACHE_DIR``: no
remembered URDF check, planned reference, model or calibration), then ``warm``
with the cache the first left. A campaign sized in residual σ calibrates on
full-length copies when cold. The target is at most 2 s warm. A busy machine
inflates every figure: the load average is printed with them.

    python benchmarks/plan.py [--workers 2] [--campaigns small ur5-faults]
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
import time

from fdi.campaign import available_campaigns


def _command(name: str, workers: int, cache: str) -> tuple[float, dict]:
    t0 = time.perf_counter()
    done = subprocess.run(
        [sys.executable, "-c", "import sys; from fdi.cli import main; sys.exit(main())"]
        + ["campaign", "plan", name, "--workers", str(workers), "--json"],
        check=True,
        capture_output=True,
        text=True,
        env={**os.environ, "FDI_CACHE_DIR": cache},
    )
    return time.perf_counter() - t0, json.loads(done.stdout)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--workers", type=int, default=2)
    parser.add_argument("--campaigns", nargs="+", default=None, help="default: every shipped one")
    args = parser.parse_args()
    rows = {}
    load = os.getloadavg()
    for name in args.campaigns or available_campaigns():
        with tempfile.TemporaryDirectory() as cache:
            cold, _ = _command(name, args.workers, cache)
            warm, out = _command(name, args.workers, cache)
        est = out["estimate"]
        rows[name] = {
            "cold_s": round(cold, 2),
            "warm_s": round(warm, 2),
            "runs": out["runs"],
            "estimate_s": est["seconds"],
            "estimate_range_s": [est["low_s"], est["high_s"]],
            "estimate_source": est["source"],
        }
    print(json.dumps({"load_average": [load, os.getloadavg()], "campaigns": rows}, indent=2))


if __name__ == "__main__":
    main()
