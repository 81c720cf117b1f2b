"""How long a campaign will take here, from a cost model of a lockstep batch step.

Nothing is simulated or fitted for an estimate. A lockstep batch of ``rows``
runs of ``n`` steps costs ``n (c0 + c1 rows) + c2 rows`` seconds in one worker
process (simulation, full diagnosis and logs): a
fixed cost per step, a cost per run-step, and a cost per run (its preparation
and the fixed part of its assembly and log), with the figures ``(c0, c1, c2)``
from:

- this machine's latest measurement for the robot, in the user cache
  (``<cache>/step_costs.json``): ``campaign``, by the last campaign on it that
  finished (:func:`fdi.campaign.runner.run_campaign` scales the figures it had
  to its batches' wall times), stated within 30 %; or ``probe``, by ``fdi
  campaign plan --measure`` (:func:`measure`: fault-free copies at three batch
  shapes, nothing fitted), within 50 %;
- else ``shipped``: the figures of ``step_costs.toml`` for the robot's joint
  count, measured once on the project's 2-core machine (interpolated between
  joint counts), within a factor 2 on another machine or load.

The plan's runs are cut into batches as the runner cuts them
(:func:`batch_rows`) and the batches are dealt to the
workers longest first. Before the runs, the parent fits on fault-free copies
(:func:`fitting_copies`, the fitting chain's known counts and lengths) at the
same cost, one batch per fit; a fit found in the caches or the dataset folder
costs nothing, so that part is an upper bound.
"""

from __future__ import annotations

import json
import math
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import tomllib

from fdi.campaign.plan import CampaignPlan

__all__ = [
    "MAX_BATCH_ROWS",
    "MAX_BATCH_STEPS",
    "Estimate",
    "FittingCopies",
    "StepCost",
    "batch_rows",
    "estimate",
    "fitting_copies",
    "fitting_steps",
    "measure",
    "record_batches",
    "record_cost",
    "step_cost",
]

#: Stated relative uncertainty of each source of figures.
UNCERTAINTY = {"campaign": 0.3, "probe": 0.5, "shipped": 1.0}
_SHIPPED = Path(__file__).with_name("step_costs.toml")
_CACHE_FILE = "step_costs.json"

#: Largest lockstep batch the runner makes by itself, rows.
MAX_BATCH_ROWS = 512
#: Largest batch by itself in run-steps (rows x steps): 512 runs of 10 s at 1 kHz (the
#: memory bound of a batch: a worker of 500 arm2dof runs of 10 s peaked at 4.1 GB).
MAX_BATCH_STEPS = 5_120_000


def batch_rows(runs: int, steps: int, slots: int, batch_steps: int | None = None) -> int:
    """Rows per batch of a group of ``runs`` runs of ``steps`` steps over ``slots`` workers.

    Runs of one group (:attr:`fdi.campaign.plan.PlannedRun.group`) run in lockstep,
    and a batch's step costs ``c0 + c1 rows`` (:class:`StepCost`), so wider batches
    are cheaper per run-step (arm2dof, full diagnosis and logs: 0.37 ms + 6.5 us rows
    per step on one core, so 30 rows cost 18.8 us a run-step and 250 rows 8.0 us).
    The cap is ``min(MAX_BATCH_ROWS, MAX_BATCH_STEPS / steps, batch_steps / steps)``
    rows (at least 1). The group is cut into ``b`` batches, ``b`` the smallest
    multiple of ``min(slots, runs)`` that keeps every batch within the cap (so that
    no worker idles at the end), and ``ceil(runs / b)`` rows each: 200 runs of 5 s
    on 2 workers make 2 batches of 100; 1,100 runs of 10 s make 4 of 275.
    """
    steps = max(1, steps)
    work = MAX_BATCH_STEPS if batch_steps is None else min(MAX_BATCH_STEPS, batch_steps)
    cap = max(1, min(MAX_BATCH_ROWS, work // steps))
    share = max(1, min(slots, runs))
    batches = share * math.ceil(math.ceil(runs / cap) / share)
    return max(1, min(cap, math.ceil(runs / batches)))


@dataclass(frozen=True)
class StepCost:
    """Wall time of a batch of ``rows`` runs of ``n`` steps: ``n (c0 + c1 rows) + c2 rows``.

    Attributes:
        c0: Cost of a step whatever the width, s.
        c1: Cost per run of a step, s.
        c2: Cost per run whatever its length, s.
        source: ``"campaign"``, ``"probe"`` or ``"shipped"`` (module docstring).
        detail: Where the figures come from, for the user.
        uncertainty: Stated relative uncertainty of a time from them.
    """

    c0: float
    c1: float
    c2: float
    source: str
    detail: str
    uncertainty: float

    def batch_s(self, rows: int, steps: int) -> float:
        """Seconds of one batch of ``rows`` runs of ``steps`` steps."""
        return steps * (self.c0 + self.c1 * rows) + self.c2 * rows


@dataclass(frozen=True)
class FittingCopies:
    """Fault-free copies one fit of the chain runs, in one batch.

    Attributes:
        what: ``"identification"``, ``"kalman intensity"`` or ``"calibration"``.
        copies: Copies per fit.
        steps: Steps of each copy.
        fits: How many such fits (one per controller kind).
    """

    what: str
    copies: int
    steps: int
    fits: int


@dataclass(frozen=True)
class Estimate:
    """A time estimate.

    Attributes:
        runs: Runs of the plan.
        run_steps: Control steps over every run.
        simulated_s: Simulated seconds over every run.
        workers: Processes the runs are spread over (at most one per batch).
        batches: Lockstep batches of the runs.
        run_steps_per_s: Rate of one process at the plan's mean batch width.
        fitting_steps: Control steps of the fault-free copies fitted on before
            the runs (in the parent process; none when the fits are cached).
        fitting_s: Their estimated time, s.
        seconds: Estimated wall time, s (the fits, then the runs).
        low_s: ``seconds / (1 + uncertainty)``.
        high_s: ``seconds * (1 + uncertainty)``.
        cost: The figures used.
    """

    runs: int
    run_steps: int
    simulated_s: float
    workers: int
    batches: int
    run_steps_per_s: float
    fitting_steps: int
    fitting_s: float
    seconds: float
    low_s: float
    high_s: float
    cost: StepCost


def fitting_copies(plan: CampaignPlan) -> list[FittingCopies]:
    """The fault-free copies the campaign's parent fits on before its runs.

    On the fitting scenario (:attr:`CampaignPlan.fit`, else the base): for a
    ``"identified"`` model, ``identification_runs`` copies plus 2 held-out ones
    with ``identification.validate``, each ``period x periods`` s; for a
    ``"calibrated"`` Kalman intensity, ``calibration_runs`` copies of the scenario's
    length; for the detectors (unless a calibration file is given),
    ``calibration_runs`` copies of the scenario's length (a detector short of
    data retries on longer copies: :func:`fdi.sim.calibration.fitting_durations`),
    or with ``calibration_motions = "training"`` (and for a motion normalisation
    left to the fit) ``training.runs`` copies of each training motion. Each once
    per controller kind: one :func:`fdi.fit` per kind (:mod:`fdi.campaign.fits`).
    None without a diagnosis.
    """
    from fdi.monitor.spec import MODEL_IDENTIFIED
    from fdi.observers.kalman import CALIBRATED
    from fdi.sim.prepare import diagnosis_enabled

    scenario = plan.fit if plan.fit is not None else plan.base
    if not diagnosis_enabled(scenario):
        return []
    spec = scenario.diagnosis
    kinds = len({r.scenario.controller.kind for r in plan.runs})
    out: list[FittingCopies] = []
    if spec.model == MODEL_IDENTIFIED:
        ident = spec.identification
        copies = spec.identification_runs + (2 if ident.validate else 0)
        steps = round(ident.duration / scenario.dt)
        out.append(FittingCopies("identification", copies, steps, kinds))
    if spec.kalman.disturbance_intensity == CALIBRATED:
        out.append(
            FittingCopies("kalman intensity", spec.calibration_runs, scenario.n_steps, kinds)
        )
    on_training = spec.calibrates_on_training and not spec.calibration
    training = spec.normalisation.to_fit or on_training
    if training:  # fdi.sim.training: runs copies of each training motion
        copies = spec.training.runs * len(spec.training.motions)
        out.append(FittingCopies("training motions", copies, scenario.n_steps, kinds))
    if not spec.calibration and not on_training:
        out.append(FittingCopies("calibration", spec.calibration_runs, scenario.n_steps, kinds))
    return out


def fitting_steps(plan: CampaignPlan) -> int:
    """Control steps of every copy of :func:`fitting_copies`."""
    return sum(f.copies * f.steps * f.fits for f in fitting_copies(plan))


def _cache_path() -> Path:
    from fdi.sim.disk_cache import default_cache_dir

    return default_cache_dir() / _CACHE_FILE


def _shipped(nv: int) -> tuple[float, float, float, str]:
    """``(c0, c1, c2)`` of ``step_costs.toml`` for ``nv`` joints, interpolated, and its note."""
    import numpy as np

    table = tomllib.loads(_SHIPPED.read_text())
    points = sorted((int(k), v) for k, v in table["joints"].items())
    # linear between the two nearest joint counts, the end figures outside them
    c0, c1, c2 = (
        float(np.interp(nv, [n for n, _ in points], [v[key] for _, v in points]))
        for key in ("c0_us", "c1_us", "c2_ms")
    )
    return c0 * 1e-6, c1 * 1e-6, c2 * 1e-3, str(table["measured"])


def _read_cache() -> dict[str, Any]:
    try:
        data = json.loads(_cache_path().read_text())
    except (OSError, ValueError):
        return {}
    return data if isinstance(data, dict) else {}


def step_cost(robot: str, nv: int) -> StepCost:
    """The best figures for ``robot`` (``nv`` joints): this machine's, else the shipped ones."""
    entry = _read_cache().get(robot)
    if isinstance(entry, dict):
        try:
            source = str(entry["source"])
            return StepCost(
                float(entry["c0"]),
                float(entry["c1"]),
                float(entry["c2"]),
                source,
                f"measured on this machine by {entry['what']} on {entry['when']}",
                UNCERTAINTY[source],
            )
        except (KeyError, TypeError, ValueError):
            pass  # an unreadable entry: the shipped figures
    c0, c1, c2, note = _shipped(nv)
    return StepCost(
        c0, c1, c2, "shipped", f"shipped figures for {nv} joint(s) ({note})", UNCERTAINTY["shipped"]
    )


def record_cost(robot: str, cost: tuple[float, float, float], source: str, what: str) -> None:
    """Store this machine's figures for ``robot`` in the user cache (a read-only one is skipped).

    Args:
        robot: The robot's name.
        cost: ``(c0, c1, c2)`` (:class:`StepCost`), s.
        source: ``"campaign"`` or ``"probe"``.
        what: What measured them, e.g. ``"campaign small (20 runs)"``.
    """
    from fdi._output import write_text

    if not all(math.isfinite(c) and c >= 0 for c in cost) or not cost[1] > 0:
        return
    data = _read_cache()
    data[robot] = {
        "c0": cost[0],
        "c1": cost[1],
        "c2": cost[2],
        "source": source,
        "what": what,
        "when": time.strftime("%Y-%m-%d %H:%M UTC", time.gmtime()),
    }
    try:
        _cache_path().parent.mkdir(parents=True, exist_ok=True)
        write_text(_cache_path(), json.dumps(data, indent=1, sort_keys=True))
    except OSError:
        pass


def record_batches(plan: CampaignPlan, timings: list[tuple[int, int, float]], slots: int) -> None:
    """Store the figures of a campaign's batches ``(rows, steps, s)`` for the next estimates.

    The figures :func:`step_cost` had for the robot are fitted to (or scaled by)
    the batches' wall times (:func:`fit_cost`).
    """
    base = plan.base
    cost = fit_cost(timings, step_cost(base.robot, _joints(plan)))
    runs = sum(t[0] for t in timings)
    what = f"campaign {plan.spec.name} ({runs} runs in {len(timings)} batches, {slots} workers)"
    record_cost(base.robot, cost, "campaign", what)


def _joints(plan: CampaignPlan) -> int:
    """Joints of the plan's arm."""
    from fdi.robot import Robot

    opts = plan.base.robot_options
    return Robot.load(plan.base.robot, ee_frame=opts.tool_frame, locked=opts.locked_map).nv


def fit_cost(samples: list[tuple[int, int, float]], prior: StepCost) -> tuple[float, float, float]:
    """``(c0, c1, c2)`` from batches ``(rows, steps, seconds)`` (least squares on time).

    With batch shapes that determine the three figures, they are fitted (on
    relative residuals, so that every batch counts alike); otherwise, or when a
    fitted figure comes out negative, the prior's figures are scaled by one
    factor to the measured time.
    """
    import numpy as np

    rows = np.array([s[0] for s in samples], dtype=float)
    steps = np.array([s[1] for s in samples], dtype=float)
    secs = np.array([s[2] for s in samples], dtype=float)
    design = np.stack([steps, steps * rows, rows], axis=1) / secs[:, None]
    if len(samples) >= 3 and np.linalg.matrix_rank(design) == 3:
        (c0, c1, c2), *_ = np.linalg.lstsq(design, np.ones_like(secs), rcond=None)
        if c0 >= 0 and c1 > 0 and c2 >= 0:
            return float(c0), float(c1), float(c2)
    model = np.array([prior.batch_s(int(r), int(n)) for r, n in zip(rows, steps, strict=True)])
    scale = float(secs.sum() / model.sum())
    return prior.c0 * scale, prior.c1 * scale, prior.c2 * scale


def estimate(plan: CampaignPlan, workers: int, *, batch_size: int | None = None) -> Estimate:
    """The plan's wall time on ``workers`` processes from :func:`step_cost` (nothing runs).

    Args:
        plan: The plan.
        workers: Worker processes.
        batch_size: The campaign's ``batch_size`` (default: the runner's batches).
    """
    cost = step_cost(plan.base.robot, _joints(plan))
    groups: dict[tuple[Any, ...], list[int]] = {}
    for r in plan.runs:
        groups.setdefault(r.group, []).append(r.scenario.n_steps)
    batches: list[tuple[int, int]] = []  # (rows, steps)
    for lengths in groups.values():
        size = batch_size or batch_rows(len(lengths), lengths[0], workers)
        batches += [(len(lengths[i : i + size]), lengths[0]) for i in range(0, len(lengths), size)]
    loads = [0.0] * max(1, min(workers, len(batches)))
    for rows, steps in sorted(batches, key=lambda b: -cost.batch_s(*b)):
        loads[loads.index(min(loads))] += cost.batch_s(rows, steps)  # longest first
    fits = fitting_copies(plan)
    fit_s = sum(f.fits * cost.batch_s(f.copies, f.steps) for f in fits)
    seconds = max(loads) + fit_s
    mean_rows = plan.run_steps / max(1, sum(n for _, n in batches))  # runs per batch step
    u = cost.uncertainty
    return Estimate(
        runs=len(plan),
        run_steps=plan.run_steps,
        simulated_s=plan.simulated_seconds,
        workers=len(loads),
        batches=len(batches),
        run_steps_per_s=1.0 / (cost.c0 / max(mean_rows, 1.0) + cost.c1),
        fitting_steps=sum(f.copies * f.steps * f.fits for f in fits),
        fitting_s=fit_s,
        seconds=seconds,
        low_s=seconds / (1 + u),
        high_s=seconds * (1 + u),
        cost=cost,
    )


def measure(
    plan: CampaignPlan,
    *,
    shapes: tuple[tuple[int, float], ...] = ((1, 0.2), (12, 0.2), (12, 0.6)),
) -> StepCost:
    """Time fault-free copies of the base at a few batch shapes here, and store the figures.

    Each shape is ``(rows, simulated seconds)``. The copies run the diagnosis's
    observers on the nominal model with no detector (nothing is identified,
    fitted or calibrated) and write their logs to a temporary folder, after a
    one-copy warm-up. Stored for the base's robot (:func:`record_cost`, source
    ``"probe"``), so that later plans use them.
    """
    import dataclasses
    import tempfile

    from fdi.io import write_run
    from fdi.monitor.spec import MODEL_NOMINAL
    from fdi.observers.kalman import CALIBRATED
    from fdi.sim.assemble import make_run
    from fdi.sim.execute import run_group
    from fdi.sim.prepare import RobotCache, diagnosis_enabled, prepare

    base = plan.base
    diag = base.diagnosis
    if diagnosis_enabled(base):
        kalman = diag.kalman
        if kalman.disturbance_intensity == CALIBRATED:
            # the cost per step does not depend on the intensity, (N m)^2/s
            kalman = dataclasses.replace(kalman, disturbance_intensity=1e-3)
        diag = dataclasses.replace(diag, model=MODEL_NOMINAL, kalman=kalman, calibration="")
    robots = RobotCache()

    def timed(rows: int, seconds: float, folder: str) -> tuple[int, int, float]:
        duration = round(math.ceil(max(seconds, 10 * base.dt) / base.dt) * base.dt, 9)
        scenarios = [
            base.replace(
                name=f"probe-{i}",
                seed=i,
                duration=duration,
                disturbances=(),
                faults=(),
                diagnosis=diag,
            )
            for i in range(rows)
        ]
        t0 = time.perf_counter()
        prepared = prepare(scenarios, robots)
        result = run_group(prepared, robots)
        nominal = robots(base.robot, options=base.robot_options)
        for i, p in enumerate(prepared):
            write_run(make_run(p, nominal, result, i), f"{folder}/{p.scenario.name}.mcap")
        return rows, scenarios[0].n_steps, time.perf_counter() - t0

    with tempfile.TemporaryDirectory() as tmp:
        timed(max(r for r, _ in shapes), 0.02, tmp)  # warm-up: robots, kernels, pools
        samples = [timed(rows, seconds, tmp) for rows, seconds in shapes]
    nv = _joints(plan)
    cost = fit_cost(samples, step_cost(base.robot, nv))
    shown = ", ".join(f"{r} x {n} steps" for r, n, _ in samples)
    record_cost(base.robot, cost, "probe", f"a probe ({shown})")
    return step_cost(base.robot, nv)
