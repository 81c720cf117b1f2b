"""The speed table through the calls a user makes, printed as JSON (``--markdown``: a page).

Each row is timed through the public entry points, not the loop alone:

- ``batch_1``: :func:`fdi.simulate` of one ``paper`` run (``--duration-1`` s) with the
  full diagnosis (observers, detectors, isolation) and its log (``log_dir``);
- ``batch_256``: the same with ``--batch`` runs of ``--duration-n`` s each, other noise
  seeds of one arm, as :mod:`benchmarks.throughput` builds them;
- ``batch_256_no_diagnosis``: the same batch with the diagnosis off and the fuzzy PID on
  the measured error rate, logs on;
- ``fdi_run_warm``: ``fdi run arm2dof-nominal --fault actuator_bias:joint=2,t=4,size=5
  --out DIR`` (both controllers, figures) as a fresh process, with the fit cache filled
  by one run of the same command before;
- ``ur5_cold``: a fresh process that imports :mod:`fdi` and calls :func:`fdi.simulate`
  on ``ur5-nominal`` with one actuator fault and a log, with an empty fit cache
  (``FDI_CACHE_DIR``) and an empty numba cache (``NUMBA_CACHE_DIR``): cold is the fit of
  the scenario (identification, Kalman intensity, calibration) plus the compilation of
  every numba kernel; ``ur5_cold_fit`` is the same with numba's cache as installed
  (warm) and the fit cache empty;
- ``glr_replay``: the offline GLR replay (:func:`fdi.analysis.replay.replay`) of
  ``--replay-runs`` × ``--replay-steps`` fault-free-like samples at the calibrated
  threshold, as in :mod:`benchmarks.analysis`;
- ``import``: ``import fdi`` over ``import pinocchio``, fresh processes in turn
  (median of ``--repeat`` ratios).
- ``log_threads``: ``fdi.simulate(..., log_dir=DIR)`` of ``--ab-batch`` runs of
  ``--duration-n`` s (logs written in threads) against ``fdi.simulate`` without logs
  followed by ``fdi.write_run`` of each run in turn (the same bytes, written serially),
  in alternated pairs (A B, B A, ...): the median wall and CPU ratios.

In-process rows are the best of ``--repeat`` after a first call that fills the fit
cache (a new folder of the measurement's own, ``FDI_CACHE_DIR``) and the caches of the
URDF and the rule base (warm); each states wall and CPU
seconds (the process's CPU clock, which a busy machine inflates less) and run-steps
per second of each. BLAS threads are pinned to 1. The machine's load average is
recorded at the start and the end.

    python benchmarks/speed.py [--batch 256] [--repeat 2] [--only ROW ...] [--out FILE]
    python benchmarks/speed.py --from before.json after.json --markdown docs/speed.md
"""

from __future__ import annotations

import argparse
import importlib
import json
import os
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

for _var in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_var, "1")

HERE = Path(__file__).resolve().parent
ROOT = HERE.parent
sys.path.insert(0, str(ROOT))  # measure this checkout's fdi

import numpy as np  # noqa: E402

RUN = ["run", "arm2dof-nominal", "--fault", "actuator_bias:joint=2,t=4,size=5"]
UR5_FAULT = "actuator_bias:joint=2,t=4,size=5"
ROWS = (
    "batch_1",
    "batch_256",
    "batch_256_no_diagnosis",
    "fdi_run_warm",
    "ur5_cold",
    "ur5_cold_fit",
    "glr_replay",
    "import",
    "log_threads",
)
#: The issue's targets, per row: (figure, at least / at most, value).
TARGETS: dict[str, tuple[str, str, float]] = {
    "batch_1": ("run_steps_per_s", ">=", 20_000),
    "batch_256": ("run_steps_per_s", ">=", 200_000),
    "batch_256_no_diagnosis": ("run_steps_per_s", ">=", 300_000),
    "fdi_run_warm": ("wall_s", "<=", 5.0),
    "ur5_cold": ("wall_s", "<=", 10.0),
    "glr_replay": ("samples_per_s", ">=", 20_000_000),
    "import": ("ratio_fdi_over_pinocchio", "<=", 1.5),
}
BEGIN, END = "<!-- speed:begin -->", "<!-- speed:end -->"

_UR5_COLD = f"""
import sys, tempfile, time
t0 = time.perf_counter()
import fdi
from fdi.faults import parse_fault
s = fdi.Scenario.load("ur5-nominal")
s = s.replace(faults=s.faults + (parse_fault({UR5_FAULT!r}, key="fault", source="benchmark"),))
with tempfile.TemporaryDirectory() as tmp:
    fdi.simulate(s, log_dir=tmp)
print(time.perf_counter() - t0)
"""


def _module(name: str) -> Any:
    """A benchmark beside this one (``throughput``, ``analysis``), imported by its name."""
    if str(HERE) not in sys.path:
        sys.path.insert(0, str(HERE))
    return importlib.import_module(name)


def _commit() -> str:
    done = subprocess.run(
        ["git", "-C", str(ROOT), "rev-parse", "--short", "HEAD"], capture_output=True, text=True
    )
    dirty = subprocess.run(
        ["git", "-C", str(ROOT), "status", "--porcelain", "--", "fdi"],
        capture_output=True,
        text=True,
    )
    head = done.stdout.strip() or "unknown"
    return head + ("+dirty" if dirty.stdout.strip() else "")


def _env() -> dict[str, str]:
    """This process's environment, with this checkout first on ``PYTHONPATH``."""
    path = os.environ.get("PYTHONPATH", "")
    return {**os.environ, "PYTHONPATH": f"{ROOT}{os.pathsep}{path}" if path else str(ROOT)}


def _simulate_row(scenarios: list[Any], repeat: int) -> dict[str, Any]:
    import fdi

    steps = sum(s.n_steps for s in scenarios)
    wall = cpu = float("inf")
    with tempfile.TemporaryDirectory() as tmp:
        fdi.simulate(scenarios[:1], log_dir=tmp)  # warm: the fit cache, URDF, rule base
        for _ in range(repeat):
            t0, c0 = time.perf_counter(), time.process_time()
            fdi.simulate(scenarios, log_dir=tmp)
            wall = min(wall, time.perf_counter() - t0)
            cpu = min(cpu, time.process_time() - c0)
    return {
        "runs": len(scenarios),
        "steps_per_run": scenarios[0].n_steps,
        "wall_s": round(wall, 3),
        "cpu_s": round(cpu, 3),
        "run_steps_per_s": round(steps / wall),
        "run_steps_per_cpu_s": round(steps / cpu),
    }


def _wall(cmd: list[str], env: dict[str, str]) -> tuple[float, str]:
    t0 = time.perf_counter()
    done = subprocess.run(cmd, capture_output=True, text=True, env=env, check=False)
    seconds = time.perf_counter() - t0
    if done.returncode != 0:
        raise SystemExit(f"{cmd} exited {done.returncode}: {done.stderr[-2000:]}")
    return seconds, done.stdout


def _fdi_run_warm(repeat: int) -> dict[str, Any]:
    cli = [sys.executable, "-c", "import sys; from fdi.cli import main; sys.exit(main())"]
    with tempfile.TemporaryDirectory() as tmp:
        env = {**_env(), "FDI_CACHE_DIR": f"{tmp}/cache"}
        fill, _ = _wall([*cli, *RUN, "--out", f"{tmp}/fill"], env)
        walls = [_wall([*cli, *RUN, "--out", f"{tmp}/warm{i}"], env)[0] for i in range(repeat)]
    return {
        "command": " ".join(["fdi", *RUN, "--out", "DIR"]),
        "wall_s": round(statistics.median(walls), 2),
        "walls_s": [round(w, 2) for w in walls],
        "first_run_filling_the_cache_s": round(fill, 2),
    }


def _ur5_cold(numba_cold: bool) -> dict[str, Any]:
    with tempfile.TemporaryDirectory() as tmp:
        env = {**_env(), "FDI_CACHE_DIR": f"{tmp}/fits"}
        if numba_cold:
            env["NUMBA_CACHE_DIR"] = f"{tmp}/numba"
        wall, out = _wall([sys.executable, "-c", _UR5_COLD], env)
    return {
        "call": f'fdi.simulate(ur5-nominal + "{UR5_FAULT}", log_dir=DIR)',
        "cold": "fit cache and numba cache empty" if numba_cold else "fit cache empty",
        "wall_s": round(wall, 2),
        "inside_the_process_s": round(float(out.split()[-1]), 2),
    }


def _glr_replay(runs: int, steps: int, repeat: int) -> dict[str, Any]:
    import fdi
    from fdi.analysis.replay import replay, replay_input

    analysis = _module("analysis")
    run = fdi.simulate(fdi.Scenario.load("arm2dof-nominal").replace(duration=1.0))
    name = next(n for n in run.detectors if "glr" in n)
    inputs = analysis._inputs(replay_input(run, name), runs, steps, seed=0)
    samples = runs * (steps - inputs[0].warmup) * inputs[0].x.shape[1]
    wall, cpu = analysis._best(lambda: replay(inputs, name), repeat)
    return {
        "detector": name,
        "runs": runs,
        "steps_per_run": steps,
        "channels": inputs[0].x.shape[1],
        "wall_s": round(wall, 4),
        "cpu_s": round(cpu, 4),
        "samples_per_s": round(samples / wall),
        "samples_per_cpu_s": round(samples / cpu),
    }


def _imports(repeat: int) -> dict[str, Any]:
    env = _env()
    pin_s, fdi_s = [], []
    for _ in range(repeat):  # in turn, so that a drift of the machine hits both alike
        pin_s.append(_wall([sys.executable, "-c", "import pinocchio"], env)[0])
        fdi_s.append(_wall([sys.executable, "-c", "import fdi"], env)[0])
    return {
        "import_pinocchio_s": round(statistics.median(pin_s), 3),
        "import_fdi_s": round(statistics.median(fdi_s), 3),
        "ratio_fdi_over_pinocchio": round(
            statistics.median(f / p for f, p in zip(fdi_s, pin_s, strict=True)), 2
        ),
    }


def _log_threads(batch: int, duration: float, pairs: int) -> dict[str, Any]:
    import fdi
    import fdi.sim.simulate
    from fdi.robot import Robot
    from fdi.sim.scene import scene_batches

    # a checkout that writes its logs serially compares serial with serial
    log_threads = getattr(fdi.sim.simulate, "LOG_THREADS", 0)
    scenarios = _module("throughput")._scenarios(batch, duration)
    robot = Robot.load(scenarios[0].robot)
    with tempfile.TemporaryDirectory() as tmp:
        fdi.simulate(scenarios[:1], log_dir=tmp)  # warm

        def threads() -> None:
            fdi.simulate(scenarios, log_dir=tmp)

        def serial() -> None:
            for r in fdi.simulate(scenarios):
                fdi.write_run(r, f"{tmp}/{r.name}.mcap", extra=scene_batches(r, robot))

        times: dict[str, list[tuple[float, float]]] = {"threads": [], "serial": []}
        for i in range(pairs):
            for name in ("threads", "serial") if i % 2 == 0 else ("serial", "threads"):
                t0, c0 = time.perf_counter(), time.process_time()
                (threads if name == "threads" else serial)()
                times[name].append((time.perf_counter() - t0, time.process_time() - c0))
    a, b = times["threads"], times["serial"]
    wall = [x[0] / y[0] for x, y in zip(a, b, strict=True)]
    cpu = [x[1] / y[1] for x, y in zip(a, b, strict=True)]
    return {
        "runs": batch,
        "steps_per_run": scenarios[0].n_steps,
        "log_threads": log_threads,
        "pairs": pairs,
        "wall_s_threads": [round(w, 2) for w, _ in a],
        "wall_s_serial": [round(w, 2) for w, _ in b],
        "cpu_s_threads": [round(c, 2) for _, c in a],
        "cpu_s_serial": [round(c, 2) for _, c in b],
        "wall_ratio_median": round(statistics.median(wall), 3),
        "cpu_ratio_median": round(statistics.median(cpu), 3),
    }


def run(args: argparse.Namespace) -> dict[str, Any]:
    """Measure the rows asked for."""
    tp = _module("throughput")
    rows = args.only or list(ROWS)
    report: dict[str, Any] = {
        "commit": _commit(),
        "load_average_start": [round(x, 2) for x in os.getloadavg()],
        "cpus": os.cpu_count(),
        "rows": {},
    }
    t_start = time.perf_counter()
    # a fit cache of this measurement's own, filled by each row's first call
    os.environ["FDI_CACHE_DIR"] = tempfile.mkdtemp(prefix="fdi-speed-")
    for row in rows:
        if row == "batch_1":
            out = _simulate_row(tp._scenarios(1, args.duration_1), args.repeat)
        elif row == "batch_256":
            out = _simulate_row(tp._scenarios(args.batch, args.duration_n), args.repeat)
        elif row == "batch_256_no_diagnosis":
            scenarios = tp._scenarios(args.batch, args.duration_n, diagnosis=False)
            out = _simulate_row(scenarios, args.repeat)
        elif row == "fdi_run_warm":
            out = _fdi_run_warm(args.repeat)
        elif row == "ur5_cold":
            out = _ur5_cold(numba_cold=True)
        elif row == "ur5_cold_fit":
            out = _ur5_cold(numba_cold=False)
        elif row == "log_threads":
            out = _log_threads(args.ab_batch, args.duration_n, args.pairs)
        elif row == "glr_replay":
            out = _glr_replay(args.replay_runs, args.replay_steps, args.repeat + 1)
        else:
            out = _imports(2 * args.repeat + 1)
        if row in TARGETS:
            out["target"] = " ".join(map(str, TARGETS[row]))
        report["rows"][row] = out
        print(f"{row}: {json.dumps(out)}", file=sys.stderr)
        if args.out is not None:  # the rows so far, should a later one not finish
            partial = {**report, "load_average_end": [round(x, 2) for x in os.getloadavg()]}
            args.out.write_text(json.dumps(partial, indent=1) + "\n", encoding="utf-8")
    report["load_average_end"] = [round(x, 2) for x in os.getloadavg()]
    report["wall_s"] = round(time.perf_counter() - t_start, 1)
    report["python"] = sys.version.split()[0]
    report["numpy"] = np.__version__
    return report


# -- the page -------------------------------------------------------------------------------
_LABELS = {
    "batch_1": "full diagnosis + logs, batch 1, `fdi.simulate` (run-steps/s)",
    "batch_256": "full diagnosis + logs, batch 256, `fdi.simulate` (run-steps/s)",
    "batch_256_no_diagnosis": "no diagnosis + logs, batch 256, `fdi.simulate` (run-steps/s)",
    "fdi_run_warm": "warm `fdi run arm2dof-nominal --fault …` (s)",
    "ur5_cold": "UR5 `fdi.simulate`, one fault, cold: fits + numba (s)",
    "ur5_cold_fit": "UR5 `fdi.simulate`, one fault, cold fits, numba cached (s)",
    "glr_replay": "GLR replay (samples/s)",
    "import": "`import fdi` / `import pinocchio`",
    "log_threads": "logs in threads / written after, wall (CPU) ratio, batch 64",
}


def _figure(row: str, r: dict[str, Any] | None) -> str:
    if r is None:
        return "—"
    if row.startswith("batch"):
        return f"{r['run_steps_per_s']:,} ({r['run_steps_per_cpu_s']:,} per CPU s)"
    if row == "glr_replay":
        return f"{r['samples_per_s'] / 1e6:.1f} M ({r['samples_per_cpu_s'] / 1e6:.1f} M per CPU s)"
    if row == "log_threads":
        return f"{r['wall_ratio_median']:.2f} ({r['cpu_ratio_median']:.2f})"
    if row == "import":
        return (
            f"{r['ratio_fdi_over_pinocchio']:.2f}× ({r['import_fdi_s']:.2f} s / "
            f"{r['import_pinocchio_s']:.2f} s)"
        )
    return f"{r['wall_s']:.1f}"


def markdown(reports: list[dict[str, Any]]) -> str:
    """One table, a column per report (before, after, ...), a row per measure."""
    head = "| measure | " + " | ".join(f"`{r['commit']}`" for r in reports) + " | target |"
    out = [
        ", ".join(
            f"`{r['commit']}`: load average {r['load_average_start'][0]:g} → "
            f"{r['load_average_end'][0]:g} on {r['cpus']} cores"
            for r in reports
        )
        + ".",
        "",
        head,
        "|---" * (len(reports) + 2) + "|",
    ]
    for row in ROWS:
        if not any(row in r["rows"] for r in reports):
            continue
        t = TARGETS.get(row)
        target = "—" if t is None else f"{'≥' if t[1] == '>=' else '≤'} {t[2]:,.10g}"
        cells = " | ".join(_figure(row, r["rows"].get(row)) for r in reports)
        out.append(f"| {_LABELS[row]} | {cells} | {target} |")
    out.append("")
    return "\n".join(out)


def write_page(page: Path, reports: list[dict[str, Any]]) -> None:
    """Replace what lies between the page's markers with the table of ``reports``."""
    _module("operation").write_between(page, BEGIN, END, markdown(reports))


def main(argv: list[str] | None = None) -> int:
    """Measure (or render ``--from`` reports) and print the JSON."""
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--batch", type=int, default=256)
    p.add_argument("--duration-1", type=float, default=8.0, help="s per run at batch 1")
    p.add_argument("--duration-n", type=float, default=2.0, help="s per run at --batch")
    p.add_argument("--repeat", type=int, default=2, help="best (or median) of this many")
    p.add_argument("--ab-batch", type=int, default=64, help="runs of the log_threads pairs")
    p.add_argument("--pairs", type=int, default=2, help="alternated pairs of log_threads")
    p.add_argument("--replay-runs", type=int, default=512)
    p.add_argument("--replay-steps", type=int, default=8000)
    p.add_argument("--only", nargs="+", choices=ROWS, default=None, help="only these rows")
    p.add_argument("--out", type=Path, default=None, help="also write the JSON here")
    p.add_argument("--markdown", type=Path, default=None, help="page to write the table in")
    p.add_argument(
        "--from", dest="inputs", type=Path, nargs="+", default=None,
        help="render these JSON reports (columns, in order) instead of measuring",
    )  # fmt: skip
    args = p.parse_args(argv)
    if args.inputs:
        reports = [json.loads(x.read_text(encoding="utf-8")) for x in args.inputs]
    else:
        reports = [run(args)]
        print(json.dumps(reports[0], indent=1))
        if args.out is not None:
            args.out.write_text(json.dumps(reports[0], indent=1) + "\n", encoding="utf-8")
    if args.markdown is not None:
        write_page(args.markdown, reports)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
