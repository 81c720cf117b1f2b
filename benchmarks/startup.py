"""Start-up and single-run wall times, as whole processes, printed as JSON.

Medians over ``--repeat`` runs of each command: ``import pinocchio``, ``import fdi``
(and their ratio, measured in the same session), ``fdi --help``, a one-line error
(``fdi run no-such-scenario``), and ``fdi run arm2dof-nominal`` with one actuator
fault (both controllers, figures) with a cold calibration cache (a new cache folder)
and a warm one (the same folder again).

    python benchmarks/startup.py [--repeat 5] [--runs 3]
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

BIN = Path(sys.executable).parent
RUN = ["run", "arm2dof-nominal", "--fault", "actuator_bias:joint=2,t=4,size=5"]


def _wall(cmd: list[str], env: dict[str, str] | None = None, ok: tuple[int, ...] = (0,)) -> float:
    t0 = time.perf_counter()
    done = subprocess.run(cmd, capture_output=True, env=env, check=False)
    seconds = time.perf_counter() - t0
    if done.returncode not in ok:
        raise SystemExit(f"{cmd} exited {done.returncode}: {done.stderr.decode()[-2000:]}")
    return seconds


def _median(cmd: list[str], repeat: int, **kw: object) -> float:
    return round(statistics.median(_wall(cmd, **kw) for _ in range(repeat)), 3)  # type: ignore[arg-type]


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--repeat", type=int, default=5, help="runs of each short command")
    p.add_argument("--runs", type=int, default=3, help="runs of each fdi run (cold and warm)")
    args = p.parse_args(argv)
    py, fdi_cmd = sys.executable, str(BIN / "fdi")

    # interleave the two imports so a drift of the machine hits both alike
    pin_s, fdi_s = [], []
    for _ in range(args.repeat):
        pin_s.append(_wall([py, "-c", "import pinocchio"]))
        fdi_s.append(_wall([py, "-c", "import fdi"]))
    result: dict[str, object] = {
        "import_pinocchio_s": round(statistics.median(pin_s), 3),
        "import_fdi_s": round(statistics.median(fdi_s), 3),
        "import_ratio_fdi_over_pinocchio": round(
            statistics.median(f / p for f, p in zip(fdi_s, pin_s, strict=True)), 2
        ),
        "fdi_help_s": _median([fdi_cmd, "--help"], args.repeat),
        "fdi_error_s": _median([fdi_cmd, "run", "no-such-scenario"], args.repeat, ok=(2,)),
    }
    cold, warm = [], []
    for _ in range(args.runs):
        with tempfile.TemporaryDirectory() as tmp:
            env = {**os.environ, "FDI_CACHE_DIR": f"{tmp}/cache"}
            cold.append(_wall([fdi_cmd, *RUN, "--out", f"{tmp}/cold"], env=env))
            warm.append(_wall([fdi_cmd, *RUN, "--out", f"{tmp}/warm"], env=env))
    result["fdi_run_arm2dof_nominal_cold_cache_s"] = round(statistics.median(cold), 2)
    result["fdi_run_arm2dof_nominal_warm_cache_s"] = round(statistics.median(warm), 2)
    result["command"] = " ".join(["fdi", *RUN, "--out", "DIR"])
    result["targets"] = {
        "import_ratio_fdi_over_pinocchio": 1.5,
        "fdi_run_warm_cache_s": 5.0,
        "fdi_run_cold_cache_s": 15.0,
    }
    result["python"] = sys.version.split()[0]
    json.dump(result, sys.stdout, indent=2)
    sys.stdout.write("\n")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
