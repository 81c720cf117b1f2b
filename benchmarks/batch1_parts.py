"""Where the CPU time of a warm batch-1 run goes, per part of the loop; printed as JSON.

Two measurements, each after a first call has filled the fit cache
and loaded the compiled kernels:

- ``simulate``: ``fdi.simulate`` of the two runs a ``fdi run arm2dof-nominal
  --fault actuator_bias:joint=2,t=4,size=5`` makes (the fuzzy PID and the fixed-gain
  PID, 10 s each, batch 1, logs written), its CPU seconds and run-steps per CPU
  second; with ``--timers``, the CPU seconds of each part of the loop (each method
  of a part wrapped by a process-CPU timer, which adds about 1 µs per call: the
  parts sum to more than the untimed loop).
- ``run``: the phases of one warm ``fdi run`` of that command, in a fresh process
  after a first one has filled the fit cache (imports, building the diagnosis, the
  loop, the rest of ``fdi.simulate``, the figures), timed by the process CPU clock
  around the functions that do them.

A ``digest`` of every array of the runs and their events checks that two checkouts
computed the same runs (equal digests: the same bits).

    python benchmarks/batch1_parts.py [--timers] [--only simulate run] [--out DIR]

The fit cache is ``FDI_CACHE_DIR`` as set (the user's by default).
"""

from __future__ import annotations

import argparse
import contextlib
import dataclasses
import hashlib
import io
import json
import os
import subprocess
import sys
import tempfile
import time
from collections.abc import Callable
from typing import Any

for _var in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_var, "1")

import numpy as np  # noqa: E402

SCENARIO = "arm2dof-nominal"
FAULT = "actuator_bias:joint=2,t=4,size=5"

_cpu = time.process_time


class _Timers:
    """CPU seconds per label, from wrapped callables."""

    def __init__(self) -> None:
        self.seconds: dict[str, float] = {}

    def wrap(self, owner: Any, name: str, label: str) -> None:
        f = getattr(owner, name)
        seconds = self.seconds

        def timed(*args: Any, **kwargs: Any) -> Any:
            t = _cpu()
            try:
                return f(*args, **kwargs)
            finally:
                seconds[label] = seconds.get(label, 0.0) + _cpu() - t

        setattr(owner, name, timed)

    def rounded(self) -> dict[str, float]:
        items = sorted(self.seconds.items(), key=lambda kv: -kv[1])
        return {k: round(v, 3) for k, v in items}


def _variants() -> list[Any]:
    import fdi
    from fdi._paper import controller_variants

    base = fdi.Scenario.load(SCENARIO)
    base = base.replace(faults=base.faults + (fdi.parse_fault(FAULT),))
    return [base.replace(name=f"{base.name}-{base.controller.kind.value}")] + (
        controller_variants(base)
    )


def _digest(runs: list[Any]) -> str:
    h = hashlib.sha256()
    for run in runs:
        for f in dataclasses.fields(run):
            x = getattr(run, f.name)
            if isinstance(x, np.ndarray):
                h.update(f.name.encode())
                h.update(np.ascontiguousarray(x).tobytes())
        h.update(repr(run.events).encode())
    return h.hexdigest()[:16]


def _time_parts(timers: _Timers) -> Callable[[Any], None]:
    """A hook that wraps the parts of a batch in ``timers`` before its loop runs."""

    def hook(parts: Any) -> None:
        w = timers.wrap
        w(parts.controller, "step", "controller")
        w(parts.controller, "step_estimated", "controller")
        w(parts.sensors, "measure", "joint sensors")
        w(parts.plant, "step", "plant (friction, ABA, Euler)")
        if parts.torque_sensing is not None:
            w(parts.torque_sensing, "measure", "torque sensing")
        if parts.diagnosis is not None:
            for m in ("measure", "command", "check_validity"):
                w(parts.diagnosis, m, "diagnosis (fdi.monitor)")
        if parts.tolerance is not None:
            w(parts.tolerance, "update", "fault tolerance")
        if parts.estimate is not None:
            w(parts.estimate, "update", "state estimate")

    return hook


def measure_simulate(timers_on: bool) -> dict[str, Any]:
    """CPU of ``fdi.simulate`` of the two runs, and per part with ``timers_on``."""
    import fdi
    import fdi.sim.drive as drive
    import fdi.sim.execute as execute
    import fdi.sim.loop as loop

    variants = _variants()
    timers = _Timers()
    hook = _time_parts(timers) if timers_on else None
    run_batch = execute.run_batch

    def timed_run_batch(parts: Any, reference: Any) -> Any:
        if hook is not None:
            hook(parts)
        t = _cpu()
        try:
            return run_batch(parts, reference)
        finally:
            timers.seconds["loop (run_batch)"] = (
                timers.seconds.get("loop (run_batch)", 0.0) + _cpu() - t
            )

    with tempfile.TemporaryDirectory() as tmp:
        fdi.simulate(variants, log_dir=tmp)  # fit cache and kernels
        execute.run_batch = timed_run_batch
        if timers_on:
            timers.wrap(loop._Actuators, "__call__", "actuators (faults, saturation)")
            timers.wrap(loop._Divergence, "check", "divergence check")
            timers.wrap(drive.Drive, "__call__", "drive")
        t0, w0 = _cpu(), time.perf_counter()
        runs = fdi.simulate(variants, log_dir=tmp)
        cpu, wall = _cpu() - t0, time.perf_counter() - w0
    steps = sum(v.n_steps for v in variants)
    return {
        "runs": [v.name for v in variants],
        "run_steps": steps,
        "cpu_s": round(cpu, 3),
        "wall_s": round(wall, 3),
        "run_steps_per_cpu_s": round(steps / cpu),
        "timers": timers_on,
        "parts_cpu_s": timers.rounded(),
        "digest": _digest(list(runs)),
    }


def measure_run(out: str) -> dict[str, Any]:
    """The phases of one warm ``fdi run`` in this process (a fresh one).

    A first ``fdi run`` of the command, in a child process, fills the fit cache.
    """
    argv = ["run", SCENARIO, "--fault", FAULT, "--out", out]
    fill = "import sys; from fdi.cli import main; sys.exit(main(sys.argv[1:]))"
    subprocess.run([sys.executable, "-c", fill, *argv], check=True, capture_output=True)
    t0, w0 = _cpu(), time.perf_counter()
    import fdi.analysis as analysis
    import fdi.cli as cli
    import fdi.sim.execute as execute
    import fdi.sim.simulate as simulate

    imports = _cpu() - t0
    timers = _Timers()
    timers.wrap(simulate, "simulate", "fdi.simulate (both runs)")
    timers.wrap(execute, "make_diagnosis", "of which: building the diagnosis")
    timers.wrap(execute, "run_batch", "of which: the loop")
    timers.wrap(analysis, "write_figures", "figures")
    with contextlib.redirect_stdout(io.StringIO()):
        rc = cli.main(argv)
    phases = {"imports (fdi.cli, fdi.sim, fdi.analysis)": round(imports, 3)}
    phases.update(timers.rounded())
    return {
        "argv": argv,
        "exit": rc,
        "cpu_s": round(_cpu() - t0, 3),
        "wall_s": round(time.perf_counter() - w0, 3),
        "phases_cpu_s": phases,
    }


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--timers", action="store_true", help="time each part of the loop")
    p.add_argument("--only", nargs="+", choices=("simulate", "run"), default=["simulate", "run"])
    p.add_argument("--out", default=None, help="fdi run's output folder (default: a new one)")
    args = p.parse_args(argv)
    report: dict[str, Any] = {"load_start": list(os.getloadavg())}
    if "simulate" in args.only:
        report["simulate"] = measure_simulate(args.timers)
    if "run" in args.only and "simulate" in args.only:
        # a fresh process: this one has loaded the modules and kernels
        cmd = [sys.executable, __file__, "--only", "run", *(["--out", args.out] * bool(args.out))]
        child = subprocess.run(cmd, check=True, capture_output=True, text=True)
        report["run"] = json.loads(child.stdout)["run"]
    elif "run" in args.only:
        with tempfile.TemporaryDirectory() as tmp:
            report["run"] = measure_run(args.out or tmp)
    report["load_end"] = list(os.getloadavg())
    json.dump(report, sys.stdout, indent=1)
    print()
    return 0


if __name__ == "__main__":
    sys.exit(main())
