"""How long a campaign will take here: a short measured batch, scaled to the plan."""

from __future__ import annotations

import math
import tempfile
import time
from dataclasses import dataclass

from fdi.campaign.plan import CampaignPlan
from fdi.io import write_run
from fdi.sim.simulate import simulate

__all__ = ["Estimate", "estimate"]


@dataclass(frozen=True)
class Estimate:
    """A time estimate.

    Attributes:
        runs: Runs of the plan.
        run_steps: Control steps over every run.
        simulated_s: Simulated seconds over every run.
        workers: Processes the runs are spread over.
        run_steps_per_s: Measured rate of one process (simulation and logging).
        seconds: Estimated wall time, s.
    """

    runs: int
    run_steps: int
    simulated_s: float
    workers: int
    run_steps_per_s: float
    seconds: float


def estimate(
    plan: CampaignPlan, workers: int, *, batch_size: int = 64, probe_s: float = 0.25
) -> Estimate:
    """Measure one short batch of the base scenario and scale it to the plan.

    The probe simulates ``min(batch_size, runs)`` fault-free copies of the base
    scenario for ``probe_s`` seconds each and writes their logs, in this process;
    the plan's run-steps are then divided by that rate times the workers that
    its batches can keep busy. Faults and the diagnosis of each run may make the
    real rate differ by some tens of percent.
    """
    n = max(1, min(batch_size, len(plan)))
    base = plan.base
    dt = base.dt
    probe_s = max(probe_s, 10 * dt)
    duration = round(math.ceil(probe_s / dt) * dt, 9)
    probes = [
        base.replace(name=f"probe-{i}", seed=i, duration=duration, disturbances=())
        for i in range(n)
    ]
    with tempfile.TemporaryDirectory() as tmp:
        simulate(probes[:1], batch_size=1)  # warm-up: robot loading, caches
        t0 = time.perf_counter()
        runs = simulate(probes, batch_size=n)
        for r in runs:
            write_run(r, f"{tmp}/{r.name}.mcap")
        seconds = time.perf_counter() - t0
    rate = n * probes[0].n_steps / seconds
    tasks = max(1, math.ceil(len(plan) / batch_size))
    busy = max(1, min(workers, tasks))
    return Estimate(
        runs=len(plan),
        run_steps=plan.run_steps,
        simulated_s=plan.simulated_seconds,
        workers=busy,
        run_steps_per_s=rate,
        seconds=plan.run_steps / (rate * busy),
    )
