"""A campaign's fits: each distinct base scenario fitted once, in the parent, with ``fdi.fit``.

Every run is fitted on its *fit scenario* (:func:`fit_scenario`):

- without a fitting scenario (:attr:`~fdi.campaign.plan.CampaignPlan.fit`), the
  run's own scenario with the campaign's fit name, the base scenario's seed and no
  faults. A fit depends on neither the name, the seed nor the faults
  (:func:`fdi.sim.fitted.fit_record`), so the runs of one controller share one fit,
  whatever their seeds and faults, and the fit's fault-free copies draw their noise
  from the base's seed whichever runs a ``--limit`` keeps;
- with one, the fitting scenario with the run's controller: every run of every
  motion family takes that fit. A run that differs from it in what a fit depends
  on (another motion or arm) takes it on purpose: its
  ``diagnosis.calibration_check`` is turned off, which
  :meth:`~fdi.sim.fitted.Fitted.check` then accepts for a run of the same robot,
  control period and detectors.

:class:`fdi.sim.fit.Fitter` makes each distinct fit once (one per
:attr:`~fdi.sim.fitted.Fitted.fingerprint`) and keeps it in the fit cache
(:class:`fdi.sim.fit.FitCache`): a second campaign on the same base fits nothing.
The runs' scenarios keep what they ask for (``"identified"``, ``"calibrated"``, no
calibration file); the workers get each run's :class:`~fdi.sim.fitted.Fitted`
with it (:class:`fdi.campaign.worker.TaskItem`) and fit nothing. Each fit is also
written into the dataset folder as ``fits/<fingerprint>.json``
(:func:`fdi.load_fitted` reads it back), the record of what the runs ran on.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Iterable
from dataclasses import dataclass, field
from pathlib import Path
from typing import TextIO

from fdi.campaign.plan import CampaignPlan, PlannedRun
from fdi.scenario import Scenario
from fdi.sim.fit import Fitter, fits_anything
from fdi.sim.fitted import Fitted, fit_fingerprint, fit_record

__all__ = ["FITS", "CampaignFits", "fit_campaign", "fit_scenario"]

#: The dataset folder's subfolder of the fits its runs ran on.
FITS = "fits"


def fit_scenario(plan: CampaignPlan, run: PlannedRun) -> Scenario:
    """The scenario ``run``'s diagnosis is fitted on (see the module docstring)."""
    if plan.fit is not None:
        return plan.fit.replace(controller=run.scenario.controller)
    return run.scenario.replace(name=f"{plan.spec.name}-fit", seed=plan.base.seed, faults=())


@dataclass(frozen=True)
class CampaignFits:
    """The fits of a campaign's runs.

    Attributes:
        plan: The plan, its runs that take another scenario's fit with
            ``diagnosis.calibration_check`` off.
        fitted: Run id -> the fit it runs on (the runs fitted for; a run of another
            call's ``only`` is absent).
        made: Fits made on fault-free copies in this call.
        cached: Fits read from the fit cache in this call.
        files: The fits written into the dataset folder, one per fingerprint.
    """

    plan: CampaignPlan
    fitted: dict[str, Fitted] = field(default_factory=dict)
    made: int = 0
    cached: int = 0
    files: tuple[Path, ...] = ()


def fit_campaign(
    plan: CampaignPlan,
    root: Path | None = None,
    *,
    only: Iterable[str] | None = None,
    cache: bool = True,
    stream: TextIO | None = None,
) -> CampaignFits:
    """Fit every distinct fit scenario of the plan once; hand each run its fit.

    Args:
        plan: The campaign's plan.
        root: The dataset folder to write ``fits/<fingerprint>.json`` into (``None``:
            nothing written).
        only: Fit for these run ids only (the runs still to do); default every run.
        cache: Read and write the fit cache; ``False`` refits.
        stream: Where a line per fit goes (``None``: nowhere).

    Returns:
        The plan (with ``calibration_check`` off where a run takes another
        scenario's fit) and each run's fit.

    Raises:
        FdiError: A fit that fails (every copy diverged, an identification refused, a
            saved calibration of another scenario), naming the key.
    """
    wanted = None if only is None else set(only)
    fitter = Fitter(cache=cache)
    fitted: dict[str, Fitted] = {}
    by_fp: dict[str, Fitted] = {}
    made = cached = 0
    runs = []
    # runs that differ only in name, seed and faults (what no fit reads) share one lookup
    known: dict[Scenario, tuple[Fitted, bool]] = {}
    for r in plan.runs:
        if wanted is not None and r.run_id not in wanted:
            runs.append(r)
            continue
        key = r.scenario.replace(name="", seed=0, faults=())
        if key not in known:
            on = fit_scenario(plan, r)
            fp = fit_fingerprint(fit_record(on))
            if fp not in by_fp:
                hits = _hits(fitter)
                by_fp[fp] = fitter(on)
                if _hits(fitter) > hits:
                    how = "read from the fit cache"
                    cached += 1
                elif fits_anything(on):
                    how = "fitted on fault-free copies"
                    made += 1
                else:
                    how = "read from the files the scenario names"
                if stream is not None:
                    kind = r.scenario.controller.kind.value
                    print(f"campaign: fit {fp} ({kind}): {how}", file=stream, flush=True)
            fit = by_fp[fp]
            on_purpose = fit.fingerprint != fit_fingerprint(fit_record(r.scenario))
            if on_purpose:  # before any run: a fit that cannot serve the run is refused
                fit.check(_unchecked(r.scenario))
            known[key] = (fit, on_purpose)
        fit, on_purpose = known[key]
        if on_purpose:  # another scenario's fit, taken on purpose
            r = dataclasses.replace(r, scenario=_unchecked(r.scenario))
        fitted[r.run_id] = fit
        runs.append(r)
    files: list[Path] = []
    if root is not None:
        for fp, fit in by_fp.items():
            path = root / FITS / f"{fp}.json"
            if not path.is_file():
                fit.save(path)
            files.append(path)
    return CampaignFits(
        plan=dataclasses.replace(plan, runs=tuple(runs)),
        fitted=fitted,
        made=made,
        cached=cached,
        files=tuple(files),
    )


def _unchecked(scenario: Scenario) -> Scenario:
    """``scenario`` with ``diagnosis.calibration_check`` off (it takes a fit on purpose)."""
    diag = dataclasses.replace(scenario.diagnosis, calibration_check=False)
    return scenario.replace(diagnosis=diag)


def _hits(fitter: Fitter) -> int:
    return fitter.cache.hits if fitter.cache is not None else 0
