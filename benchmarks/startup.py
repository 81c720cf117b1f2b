"""Start-up, `fdi campaign plan` and single-run times, as whole processes, printed as JSON.

Each command runs as a fresh process; its wall time and its CPU time (user + system
of the process and its children, from ``getrusage``) are recorded, and the medians
over ``--repeat`` runs are printed. On a loaded machine the CPU figures are the ones
to compare. Rows:

- ``import pinocchio``, ``import fdi`` and ``import fdi`` with its first use
  (``fdi.Scenario.load("arm2dof-nominal")``, which loads the scenarios, robots,
  detector and observer registries and Pinocchio), in turn, and their ratios to
  ``import pinocchio`` (medians of the per-round ratios);
- ``fdi --help`` and a one-line error (``fdi run no-such-scenario``);
- ``fdi campaign plan NAME`` for every shipped campaign (a warm fit cache: the
  first plan of a campaign sized in σ of the residual calibrates once);
- ``fdi run arm2dof-nominal --fault actuator_bias:joint=2,t=4,size=5`` (both
  controllers, figures) with a cold fit cache (a new cache folder) and a warm one
  (the same folder again), ``--runs`` times.

    python benchmarks/startup.py [--repeat 5] [--runs 3] [--only import plan run]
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

PY = sys.executable
CLI = [PY, "-c", "import sys; from fdi.cli import main; sys.exit(main())"]
RUN = ["run", "arm2dof-nominal", "--fault", "actuator_bias:joint=2,t=4,size=5"]
FIRST_USE = "import fdi; fdi.Scenario.load('arm2dof-nominal')"
ROWS = ("import", "help", "plan", "run")


def _timed(cmd: list[str], env: dict[str, str] | None = None, ok: tuple[int, ...] = (0,)):
    """``(wall s, CPU s)`` of one process (its children included)."""
    before = os.times()
    t0 = time.perf_counter()
    done = subprocess.run(cmd, capture_output=True, env=env, check=False)
    wall = time.perf_counter() - t0
    after = os.times()
    if done.returncode not in ok:
        raise SystemExit(f"{cmd} exited {done.returncode}: {done.stderr.decode()[-2000:]}")
    cpu = (after.children_user - before.children_user) + (
        after.children_system - before.children_system
    )
    return wall, cpu


def _medians(samples: list[tuple[float, float]]) -> dict[str, float]:
    return {
        "wall_s": round(statistics.median(s[0] for s in samples), 3),
        "cpu_s": round(statistics.median(s[1] for s in samples), 3),
    }


def _imports(repeat: int) -> dict[str, object]:
    # interleaved so that a drift of the machine hits every command alike
    cmds = {
        "pinocchio": [PY, "-c", "import pinocchio"],
        "fdi": [PY, "-c", "import fdi"],
        "fdi_first_use": [PY, "-c", FIRST_USE],
    }
    got: dict[str, list[tuple[float, float]]] = {k: [] for k in cmds}
    for _ in range(repeat):
        for k, cmd in cmds.items():
            got[k].append(_timed(cmd))
    out: dict[str, object] = {f"import_{k}": _medians(v) for k, v in got.items()}
    pin = got["pinocchio"]
    for k in ("fdi", "fdi_first_use"):
        for i, what in ((0, "wall"), (1, "cpu")):
            ratios = [a[i] / b[i] for a, b in zip(got[k], pin, strict=True)]
            out[f"ratio_{k}_over_pinocchio_{what}"] = round(statistics.median(ratios), 2)
    return out


def _campaigns() -> list[str]:
    sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
    from fdi.campaign import available_campaigns

    return list(available_campaigns())


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--repeat", type=int, default=5, help="runs of each short command")
    p.add_argument("--runs", type=int, default=3, help="runs of each fdi run (cold and warm)")
    p.add_argument("--only", nargs="+", choices=ROWS, default=list(ROWS), help="rows to measure")
    args = p.parse_args(argv)
    result: dict[str, object] = {}
    if "import" in args.only:
        result.update(_imports(args.repeat))
    if "help" in args.only:
        result["fdi_help"] = _medians([_timed([*CLI, "--help"]) for _ in range(args.repeat)])
        result["fdi_error"] = _medians(
            [_timed([*CLI, "run", "no-such-scenario"], ok=(2,)) for _ in range(args.repeat)]
        )
    if "plan" in args.only:
        plans: dict[str, object] = {}
        for name in _campaigns():
            _timed([*CLI, "campaign", "plan", name])  # fills the fit cache where σ sizes need it
            plans[name] = _medians(
                [_timed([*CLI, "campaign", "plan", name]) for _ in range(max(1, args.repeat // 2))]
            )
        result["fdi_campaign_plan"] = plans
    if "run" in args.only:
        cold, warm = [], []
        for _ in range(args.runs):
            with tempfile.TemporaryDirectory() as tmp:
                env = {**os.environ, "FDI_CACHE_DIR": f"{tmp}/cache"}
                cold.append(_timed([*CLI, *RUN, "--out", f"{tmp}/cold"], env=env))
                warm.append(_timed([*CLI, *RUN, "--out", f"{tmp}/warm"], env=env))
        result["fdi_run_arm2dof_nominal_cold_cache"] = _medians(cold)
        result["fdi_run_arm2dof_nominal_warm_cache"] = _medians(warm)
        result["command"] = " ".join(["fdi", *RUN, "--out", "DIR"])
    result["targets"] = {
        "ratio_fdi_over_pinocchio": 1.5,
        "fdi_campaign_plan_s": 2.0,
        "fdi_run_warm_cache_s": 5.0,
    }
    result["load_average"] = round(os.getloadavg()[0], 2)
    result["cores"] = os.cpu_count()
    result["python"] = sys.version.split()[0]
    json.dump(result, sys.stdout, indent=2)
    sys.stdout.write("\n")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
