"""How a campaign's runs are cut into lockstep batches, one task of a worker each.

Runs of one group (robot and time grid, :attr:`fdi.campaign.plan.PlannedRun.group`)
run in lockstep. A batch's loop costs about ``c0 + c1 rows`` per step
(:mod:`fdi.campaign.estimate`): a fixed number of numpy calls per step plus the
work of each row, so wider batches are cheaper per run-step (arm2dof, full
diagnosis and logs: 0.37 ms + 6.5 us rows per step on one core, so 30 rows cost
18.8 us a run-step and 250 rows 8.0 us). By default a group's runs are shared
evenly over the workers in as few batches as the caps allow (rows and memory),
the batch count a multiple of the workers so that none idles at the end; a
worker writes each run's log as soon as its batch ends and keeps the logs of
finished runs when the campaign is interrupted (:mod:`fdi.campaign.worker`).
``batch_steps`` narrows batches further, to bound what an interruption loses.
"""

from __future__ import annotations

import math

__all__ = ["MAX_BATCH_ROWS", "MAX_BATCH_STEPS", "batch_rows"]

#: Largest lockstep batch the runner makes by itself, rows.
MAX_BATCH_ROWS = 512
#: Largest batch by itself in run-steps (rows x steps): 512 runs of 10 s at 1 kHz, about
#: 1.7 GB of series in a worker (the memory bound of a batch).
MAX_BATCH_STEPS = 5_120_000


def batch_rows(runs: int, steps: int, slots: int, batch_steps: int | None = None) -> int:
    """Rows per batch of a group of ``runs`` runs of ``steps`` steps over ``slots`` workers.

    The cap is ``min(MAX_BATCH_ROWS, MAX_BATCH_STEPS / steps, batch_steps / steps)``
    rows (at least 1). The group is cut into ``b`` batches, ``b`` the smallest
    multiple of ``min(slots, runs)`` that keeps every batch within the cap, and
    ``ceil(runs / b)`` rows each: 200 runs of 5 s on 2 workers make 2 batches of
    100; 1,100 runs of 10 s make 4 of 275.
    """
    steps = max(1, steps)
    work = MAX_BATCH_STEPS if batch_steps is None else min(MAX_BATCH_STEPS, batch_steps)
    cap = max(1, min(MAX_BATCH_ROWS, work // steps))
    share = max(1, min(slots, runs))
    batches = share * math.ceil(math.ceil(runs / cap) / share)
    return max(1, min(cap, math.ceil(runs / batches)))
