"""Fault-injection campaigns: a grid or a random sample of scenarios, run into a dataset.

::

    spec = fdi.campaign.load_campaign("arm2dof-faults")   # datasets/campaigns/*.toml
    plan = fdi.campaign.make_plan(spec)                   # every run, checked
    result = fdi.campaign.run_campaign(spec, "out/arm2dof-faults", workers=2)
    print(result.summary())

The runs go to any :class:`concurrent.futures.Executor` (a local process pool by
default, ``dask.distributed.Client(address).get_executor(pure=False)`` for a
cluster); see :mod:`fdi.campaign.runner` for resuming and crash safety and
:mod:`fdi.datasets` for the dataset it writes.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

from fdi._lazy import lazy_names

if TYPE_CHECKING:
    from fdi.campaign.estimate import Estimate, estimate
    from fdi.campaign.executors import dask_executor, default_workers, local_executor
    from fdi.campaign.plan import CampaignPlan, PlannedRun, make_plan
    from fdi.campaign.progress import Progress
    from fdi.campaign.result import CampaignResult
    from fdi.campaign.runner import run_campaign
    from fdi.campaign.spec import (
        CampaignSpec,
        FaultGrid,
        NominalSpec,
        SamplingMode,
        SamplingSpec,
        SplitSpec,
        available_campaigns,
        load_campaign,
    )

# name -> its module, imported on first access: `fdi --help` builds the campaign
# commands' parser (fdi.campaign.cli) without loading the simulator behind them
_LAZY = {
    **dict.fromkeys(("Estimate", "estimate"), "fdi.campaign.estimate"),
    **dict.fromkeys(
        ("dask_executor", "default_workers", "local_executor"), "fdi.campaign.executors"
    ),
    **dict.fromkeys(("CampaignPlan", "PlannedRun", "make_plan"), "fdi.campaign.plan"),
    "Progress": "fdi.campaign.progress",
    "CampaignResult": "fdi.campaign.result",
    "run_campaign": "fdi.campaign.runner",
    **dict.fromkeys(
        (
            "CampaignSpec",
            "FaultGrid",
            "NominalSpec",
            "SamplingMode",
            "SamplingSpec",
            "SplitSpec",
            "available_campaigns",
            "load_campaign",
        ),
        "fdi.campaign.spec",
    ),
}


__all__ = [
    "CampaignPlan",
    "CampaignResult",
    "CampaignSpec",
    "Estimate",
    "FaultGrid",
    "NominalSpec",
    "PlannedRun",
    "Progress",
    "SamplingMode",
    "SamplingSpec",
    "SplitSpec",
    "available_campaigns",
    "dask_executor",
    "default_workers",
    "estimate",
    "load_campaign",
    "local_executor",
    "make_plan",
    "run_campaign",
]

__getattr__, __dir__ = lazy_names(__name__, _LAZY, __all__)
