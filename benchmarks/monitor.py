"""Per-step latency of :meth:`fdi.Monitor.step` on the Panda (7 joints), printed as JSON.

The monitor is fitted as :func:`fdi.simulate` fits ``panda-nominal`` (its
calibration from the cache, or fitted once); its samples are the measured
positions, velocities and commands of one simulated run of the same arm of
``--steps`` steps (the simulation's own diagnosis off), with an actuator bias
on joint 2 from 60 % of the run on, so that the steps that detect and isolate
it are among those timed. Each call is timed alone, as wall time
(``time.perf_counter_ns``) and as the thread's CPU time (``time.thread_time_ns``,
which a busy machine's preemption does not inflate), one process, BLAS pinned to
one thread, the garbage collector as a user's process has it::

    python benchmarks/monitor.py [--quick] [--steps 100000] [--scenario panda-nominal]
        [--no-compiled] [--simulate SECONDS] [--compile-cost] [--parts]

``--quick`` times 10,000 steps. ``cpu_us_by_phase`` splits the CPU per step by phase:
before the fault, from its onset on, and the steps that evaluate ``M(q)``.
``--no-compiled`` runs the diagnosis's numpy reference instead of its compiled kernels
(``[diagnosis] compiled = false``, :mod:`fdi.monitor.compiled`). ``build_s`` is the
construction of the monitor (it loads the kernels from numba's cache, or compiles them
when there is none). ``--simulate`` also times one warm :func:`fdi.simulate` of the
scenario with its faults replaced by the bias, its diagnosis on and its run log written,
batch 1, ``SECONDS`` long: ``simulate.run_steps_per_s``. ``--compile-cost`` also times,
in fresh processes, ``import numba`` and the import of the kernel modules (the Kalman
observer's, the detectors', then the terms', momentum observer's, adaptation's, step
glue's, regular step's and window filter's together, ``step_kernels_s``; importing
compiles them or loads them from the cache) with an empty ``NUMBA_CACHE_DIR`` (cold) and
again on the cache that run wrote (cached). ``--parts`` times the parts of the step in a
second pass over the same samples (each call of the methods in :data:`PARTS` wrapped in
a wall-clock timer, ``time.perf_counter_ns``, which adds about 0.2 us to each):
``parts_us`` gives per part its calls, its time per step of the run (``per_step``, which
a preempted call inflates) and its p50 per call (which preemption does not move),
inclusive of the parts it calls. ``slowest_steps`` lists the five slowest steps and the
events each returned.

Each step's involuntary context switches (``getrusage(RUSAGE_THREAD).ru_nivcsw``, read
between the timed calls) mark the steps the scheduler preempted: ``preemption`` gives
how many steps were, how many of the steps over the p99 were preempted in the step or in
the one before (the caches the process finds cold after another ran), and the CPU
percentiles of the steps neither was (``cpu_us_unpreempted``). ``--fifo PRIORITY`` times
the steps under ``SCHED_FIFO`` at that priority (as a real-time control loop runs; the
kernel's real-time throttling still leaves 5 % of each second to the other processes),
and ``--cpu N`` pins the process to core ``N``.
Targets (a 1 kHz control loop with margin): p99 <= 100 us, max <= 1 ms.
"""

from __future__ import annotations

import argparse
import collections
import dataclasses
import functools
import importlib
import json
import os
import resource
import subprocess
import sys
import tempfile
import time

for _var in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_var, "1")

import numpy as np  # noqa: E402

import fdi  # noqa: E402
from fdi.faults import parse_fault  # noqa: E402
from fdi.monitor.fitted import fit_scenario  # noqa: E402
from fdi.monitor.pipeline import IsolationEvent  # noqa: E402
from fdi.monitor.rebase import RebaseEvent  # noqa: E402
from fdi.monitor.spec import DiagnosisSpec  # noqa: E402

#: Latency targets, µs.
TARGET_P99_US, TARGET_MAX_US = 100.0, 1000.0

#: The parts ``--parts`` times: (module, class, method) -> label.
PARTS = {
    ("fdi.monitor.online", "Monitor", "step"): "Monitor.step",
    ("fdi.monitor.pipeline", "BatchDiagnosis", "measure"): "diagnosis.measure",
    ("fdi.monitor.pipeline", "BatchDiagnosis", "command"): "diagnosis.command",
    ("fdi.monitor.pipeline", "BatchDiagnosis", "_watch"): "detectors and onsets",
    ("fdi.detect.base", "BatchDetector", "update"): "detector update",
    ("fdi.detect.base", "BatchDetector", "update_buffer"): "detector update",
    ("fdi.monitor.pipeline", "BatchDiagnosis", "_onsets"): "onsets",
    ("fdi.observers.base", "ObserverBank", "measure"): "observers.measure",
    ("fdi.observers.terms", "DynamicsTerms", "measure"): "terms (RNEA, M(q))",
    ("fdi.observers.terms", "DynamicsTerms", "_mass"): "M(q)",
    ("fdi.observers.momentum", "MomentumObserver", "step"): "momentum observer",
    ("fdi.observers.kalman", "KalmanObserver", "step"): "Kalman observer",
    ("fdi.monitor.fused", "FusedObservers", "measure"): "observers, fused (terms, RNEA, kernel)",
    ("fdi.monitor.fused", "FusedObservers", "command"): "command, fused",
    ("fdi.monitor.fused", "FusedDetectors", "step"): "detectors, fused",
    ("fdi.monitor.regular", "RegularStep", "measure"): "regular measure (intake, RNEA, kernel)",
    ("fdi.monitor.regular", "RegularStep", "command"): "regular command (kernel)",
    ("fdi.observers.base", "ObserverBank", "command"): "observers.command",
    ("fdi.monitor.adaptation", "ModelAdaptation", "update"): "adaptation.update",
    ("fdi.monitor.adaptation", "ModelAdaptation", "torque"): "adaptation.torque",
    ("fdi.monitor.adaptation", "ExcursionHold", "update"): "adaptation hold",
    ("fdi.monitor.rebase", "Rebaser", "correct"): "re-base correction",
    ("fdi.monitor.history", "History", "write"): "isolation history",
    ("fdi.monitor.pipeline", "BatchDiagnosis", "check_validity"): "validity check",
    ("fdi.monitor.pipeline", "BatchDiagnosis", "_isolate"): "isolation (its first stage)",
    ("fdi.monitor.pipeline", "BatchDiagnosis", "_advance"): "isolation (a later stage)",
    ("fdi.monitor.pipeline", "BatchDiagnosis", "_rebase"): "re-basing (its first stage)",
    ("fdi.monitor.pipeline", "BatchDiagnosis", "_advance_rebases"): "re-basing (a later stage)",
    ("fdi.monitor.jacobians", "JacobianCache", "add"): "window Jacobians, kept",
    ("fdi.monitor.online", "Monitor", "_new"): "events returned",
}


def _time_parts(fit: object, t: list[float], q: np.ndarray, v: np.ndarray, tau: np.ndarray) -> dict:
    """Wall time of each part of :data:`PARTS` over one more pass of the samples, µs."""
    spent: dict[str, list[int]] = collections.defaultdict(list)
    saved = []
    for (module, cls_name, method), label in PARTS.items():
        cls = getattr(importlib.import_module(module), cls_name)
        original = cls.__dict__.get(method)
        if original is None:  # not in this version of the package
            continue
        saved.append((cls, method, original))

        def timed(*a, _f=original, _out=spent[label], **kw):  # noqa: ANN002, ANN003, ANN202
            start = time.perf_counter_ns()
            try:
                return _f(*a, **kw)
            finally:
                _out.append(time.perf_counter_ns() - start)

        setattr(cls, method, functools.wraps(original)(timed))
    try:
        monitor = fdi.Monitor(fit)
        for k in range(len(t)):
            monitor.step(t[k], q[k], v[k], tau[k])
    finally:
        for cls, method, original in saved:
            setattr(cls, method, original)
    out = {}
    for label, calls in sorted(spent.items(), key=lambda kv: -sum(kv[1])):
        if not calls:
            continue
        us = np.asarray(calls) / 1e3
        out[label] = {
            "calls": len(us),
            "per_step": float(us.sum() / len(t)),
            "p50_per_call": float(np.median(us)),
            "max": float(us.max()),
        }
    return out


def _phases(cpu_us: np.ndarray, mass_every: int) -> dict[str, dict[str, float]]:
    """p50/p99/max of the CPU per step, µs, by phase of the run (:func:`_samples`)."""
    n = len(cpu_us)
    k = np.arange(n)
    mass = (k % mass_every == 0) if mass_every else np.zeros(n, dtype=bool)
    onset = int(0.6 * n)
    phases = {
        "before_fault": (k < onset) & ~mass,
        "from_fault": (k >= onset) & ~mass,
        "mass_matrix_steps": mass,
    }
    out = {}
    for name, sel in phases.items():
        x = cpu_us[sel]
        if x.size:
            out[name] = {
                "steps": int(x.size),
                "p50": float(np.percentile(x, 50)),
                "p99": float(np.percentile(x, 99)),
                "max": float(x.max()),
            }
    return out


def _schedule(fifo: int, cpu: int) -> dict[str, object]:
    """Pin to core ``cpu`` (>= 0) and run under ``SCHED_FIFO`` at ``fifo`` (> 0); what was set."""
    out: dict[str, object] = {"policy": "SCHED_OTHER", "cpu": None}
    if cpu >= 0:
        os.sched_setaffinity(0, {cpu})
        out["cpu"] = cpu
    if fifo > 0:
        try:
            os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(fifo))
        except PermissionError as exc:
            out["fifo_refused"] = str(exc)
        else:
            out.update(policy="SCHED_FIFO", priority=fifo)
    return out


def _preemption(cpu_us: np.ndarray, switches: np.ndarray) -> dict[str, object]:
    """The steps preempted (an involuntary context switch in them) and the tail they make."""
    hit = switches > 0
    near = hit | np.r_[False, hit[:-1]]  # preempted in the step or in the one before
    tail = cpu_us > np.percentile(cpu_us, 99)
    clean = cpu_us[~near]
    return {
        "preempted_steps": int(hit.sum()),
        "steps_over_p99": int(tail.sum()),
        "over_p99_preempted_in_or_before": int((tail & near).sum()),
        "cpu_us_unpreempted": {
            "steps": int(clean.size),
            **{f"p{q:g}": float(np.percentile(clean, q)) for q in (50, 90, 99, 99.9)},
            "max": float(clean.max()) if clean.size else float("nan"),
        },
    }


def _work_steps(monitor: fdi.Monitor, spec: DiagnosisSpec, cpu_us: np.ndarray) -> list[dict]:
    """The CPU of the steps that ran each isolation and re-base: from its due step to its event.

    An isolation is due ``isolation_delay`` after its detection, a re-base
    ``rebase.delay`` after it; each is returned at the step that took it (the last of
    its stages), whose index is found from the steps' events.
    """
    dt = monitor.dt
    out = []
    for e in monitor.events:
        if not isinstance(e, IsolationEvent | RebaseEvent):
            continue
        name = type(e).__name__
        delay = spec.isolation_delay if name == "IsolationEvent" else spec.rebase.delay
        due = round((e.detection_time + delay) / dt)
        taken = max(due, round(e.time / dt))
        for k in range(due, min(due + 16, len(cpu_us))):  # the step that returned it
            if e in _returned.get(k, ()):
                taken = k
                break
        out.append(
            {
                "event": name,
                "due_step": due,
                "taken_at_step": taken,
                "cpu_us": [round(float(x), 1) for x in cpu_us[due : taken + 1]],
            }
        )
    return out


#: Step -> the events it returned (filled by :func:`main`'s timed loop).
_returned: dict[int, list[object]] = {}


def _samples(scenario: fdi.Scenario, steps: int) -> fdi.Run:
    """One run of ``steps`` steps of the scenario's arm, an actuator bias from 60 % on."""
    duration = round(steps * scenario.dt, 9)
    fault = parse_fault(f"actuator_bias:joint=2,t={0.6 * duration:g},size=5")
    run_of = scenario.replace(
        duration=duration,
        faults=(fault,),
        diagnosis=dataclasses.replace(scenario.diagnosis, enabled=False),
    )
    return fdi.simulate(run_of)


def _simulate_rate(scenario: fdi.Scenario, seconds: float) -> dict[str, float]:
    """Run-steps/s of one warm ``fdi.simulate`` (batch 1, diagnosis on, log written)."""
    fault = parse_fault(f"actuator_bias:joint=2,t={0.6 * seconds:g},size=5")
    one = scenario.replace(duration=seconds, faults=(fault,))
    with tempfile.TemporaryDirectory() as logs:
        fdi.simulate(one, log_dir=logs)  # warm: its fits cached, the kernels loaded
        start, start_cpu = time.perf_counter(), time.process_time()
        run = fdi.simulate(one, log_dir=logs)
        wall, cpu = time.perf_counter() - start, time.process_time() - start_cpu
    n = len(run.t)
    return {
        "seconds": seconds,
        "steps": n,
        "wall_s": wall,
        "cpu_s": cpu,
        "run_steps_per_s": n / wall,
        "run_steps_per_cpu_s": n / cpu,
        "detections": sum(e.kind == "detection" for e in run.events),
    }


#: Run in a fresh process: the import times of numba and of the kernel modules, s.
_LOAD = """
import json, time
t0 = time.perf_counter(); import fdi; t1 = time.perf_counter()
import numba; t2 = time.perf_counter()
import fdi.observers._kalman_kernel; t3 = time.perf_counter()
import fdi.detect._kernels; t4 = time.perf_counter()
import fdi.observers._terms_kernel, fdi.observers._momentum_kernel
import fdi.monitor._adaptation_kernel, fdi.monitor._step_kernel
import fdi.monitor._regular_kernel, fdi.isolate._filter_kernel; t5 = time.perf_counter()
print(json.dumps({"import_fdi_s": t1 - t0, "import_numba_s": t2 - t1,
                  "kalman_kernels_s": t3 - t2, "detector_kernels_s": t4 - t3,
                  "step_kernels_s": t5 - t4}))
"""


def _compile_cost() -> dict[str, dict[str, float]]:
    """The kernels' load in fresh processes: cold (an empty cache), then cached."""
    out = {}
    with tempfile.TemporaryDirectory() as cache:
        env = {**os.environ, "NUMBA_CACHE_DIR": cache}
        for label in ("cold", "cached"):
            done = subprocess.run(
                [sys.executable, "-c", _LOAD], env=env, capture_output=True, text=True, check=True
            )
            out[label] = json.loads(done.stdout)
    return out


def main(argv: list[str] | None = None) -> int:
    """Time the monitor; print the JSON."""
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--scenario", default="panda-nominal")
    ap.add_argument("--steps", type=int, default=100_000)
    ap.add_argument("--quick", action="store_true", help="10,000 steps")
    ap.add_argument(
        "--compiled",
        action=argparse.BooleanOptionalAction,
        default=True,
        help="the compiled kernels (default) or the numpy reference",
    )
    ap.add_argument(
        "--simulate", type=float, default=0.0, metavar="SECONDS", help="also time fdi.simulate"
    )
    ap.add_argument("--compile-cost", action="store_true", help="also time the kernels' load")
    ap.add_argument("--parts", action="store_true", help="also time the parts of the step")
    ap.add_argument(
        "--fifo", type=int, default=0, metavar="PRIORITY", help="time under SCHED_FIFO (1-99)"
    )
    ap.add_argument("--cpu", type=int, default=-1, metavar="N", help="pin to core N")
    args = ap.parse_args(argv)
    steps = 10_000 if args.quick else args.steps

    scenario = fdi.Scenario.load(args.scenario)
    scenario = scenario.replace(
        diagnosis=dataclasses.replace(scenario.diagnosis, compiled=args.compiled)
    )
    t0 = time.perf_counter()
    fit = fit_scenario(scenario)
    fit_s = time.perf_counter() - t0
    t0 = time.perf_counter()
    run = _samples(scenario, steps)
    sim_s = time.perf_counter() - t0

    t0 = time.perf_counter()
    monitor = fdi.Monitor(fit)
    build_s = time.perf_counter() - t0
    t, q, v, tau = run.t.tolist(), run.q_meas, run.v_meas, run.tau_cmd
    lat = np.empty(steps, dtype=np.int64)
    cpu = np.empty(steps, dtype=np.int64)
    switches = np.empty(steps, dtype=np.int64)
    n_events = 0
    raised: dict[int, list[str]] = {}
    clock, thread = time.perf_counter_ns, time.thread_time_ns
    usage, me = resource.getrusage, resource.RUSAGE_THREAD
    scheduling = _schedule(args.fifo, args.cpu)
    try:
        for k in range(steps):
            before = usage(me).ru_nivcsw
            start, start_cpu = clock(), thread()
            found = monitor.step(t[k], q[k], v[k], tau[k])
            cpu[k] = thread() - start_cpu
            lat[k] = clock() - start
            switches[k] = usage(me).ru_nivcsw - before
            if found:
                n_events += len(found)
                raised[k] = [type(e).__name__ for e in found]
                _returned[k] = list(found)
    finally:
        if args.fifo:
            os.sched_setscheduler(0, os.SCHED_OTHER, os.sched_param(0))
    us, cpu_us = lat / 1e3, cpu / 1e3
    worst = int(np.argmax(lat))
    p = {f"p{q:g}": float(np.percentile(us, q)) for q in (50, 90, 99, 99.9)}
    p_cpu = {f"p{q:g}": float(np.percentile(cpu_us, q)) for q in (50, 90, 99, 99.9)}
    kinds = [type(e).__name__ for e in monitor.events]
    out = {
        "benchmark": "monitor",
        "scenario": scenario.name,
        "robot": fit.robot.name,
        "nv": fit.robot.nv,
        "steps": steps,
        "compiled": args.compiled,
        "latency_us": {**p, "max": float(us.max()), "mean": float(us.mean())},
        # the thread's CPU time per step: the latency less the time the process was
        # not running (a busy machine's preemption)
        "cpu_us": {**p_cpu, "max": float(cpu_us.max()), "mean": float(cpu_us.mean())},
        "worst_step": {
            "k": worst,
            "t": t[worst],
            "us": float(us[worst]),
            "cpu_us": float(cpu_us[worst]),
        },
        "slowest_steps": [
            {
                "k": int(k),
                "us": float(us[k]),
                "cpu_us": float(cpu_us[k]),
                "raised": raised.get(k, []),
                "preempted": bool(switches[k] or (k > 0 and switches[k - 1])),
            }
            for k in np.argsort(cpu)[::-1][:5].tolist()
        ],
        # the thread's CPU per step before the fault's onset and from it on (alarms,
        # isolation, re-basing and its correction), and on the steps that evaluate M(q)
        "cpu_us_by_phase": _phases(cpu_us, monitor.diagnosis.bank.terms.mass_every),
        "work_steps": _work_steps(monitor, fit.spec, cpu_us),
        "preemption": _preemption(cpu_us, switches),
        "scheduling": scheduling,
        "steps_over_100us": int((us > 100.0).sum()),
        "cpu_steps_over_100us": int((cpu_us > 100.0).sum()),
        "cpu_steps_over_1ms": int((cpu_us > 1000.0).sum()),
        "steps_over_1ms": int((us > 1000.0).sum()),
        "events": n_events,
        "event_kinds": {k: kinds.count(k) for k in sorted(set(kinds))},
        "targets_us": {"p99": TARGET_P99_US, "max": TARGET_MAX_US},
        "meets": {"p99": p["p99"] <= TARGET_P99_US, "max": float(us.max()) <= TARGET_MAX_US},
        "first_step_us": float(us[0]),
        "fit_s": fit_s,
        "build_s": build_s,
        "simulate_s": sim_s,
        "loadavg_1min": os.getloadavg()[0],
        "cpus": os.cpu_count(),
    }
    if args.simulate > 0.0:
        out["simulate"] = _simulate_rate(scenario, args.simulate)
    if args.compile_cost:
        out["compile_cost_s"] = _compile_cost()
    if args.parts:
        out["parts_us"] = _time_parts(fit, t[:steps], q, v, tau)
    json.dump(out, sys.stdout, indent=2)
    print()
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
