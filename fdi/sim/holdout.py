"""Fault-free copies of a scenario: those a calibration is fitted on, and held-out ones.

:func:`fault_free_outputs` runs fault-free copies of a scenario in one batch:
the copies a calibration is fitted on, or (``holdout``) copies on another seed
sequence that the fit never sees (:func:`fdi.sim.fit.holdout_rates` counts each
calibrated detector's false alarms on them).
"""

from __future__ import annotations

import dataclasses
from typing import TYPE_CHECKING

import numpy as np

from fdi.errors import ConfigError
from fdi.scenario import Injection, Scenario
from fdi.sim.execute import run_group
from fdi.sim.prepare import RobotCache, prepare

if TYPE_CHECKING:
    from fdi.sim.fitted import Fitted

__all__ = ["copy_seeds", "fault_free_outputs"]

#: Tags of the seed sequences of the fault-free copies: the fit's and the held-out check's.
_FIT_TAG = 0xCA11B
_HOLDOUT_TAG = 0x401D0


def copy_seeds(scenario: Scenario, runs: int, *, holdout: bool = False) -> np.ndarray:
    """Noise seeds of ``runs`` fault-free copies: the calibration's, or the held-out ones."""
    tag = _HOLDOUT_TAG if holdout else _FIT_TAG
    return np.random.SeedSequence([scenario.seed, tag]).generate_state(runs)


def fault_free_outputs(
    scenario: Scenario,
    robots: RobotCache,
    runs: int,
    *,
    holdout: bool = False,
    duration: float | None = None,
    fitted: Fitted | None = None,
) -> tuple[dict[str, np.ndarray], int, str]:
    """The diagnosis outputs of ``runs`` fault-free copies of ``scenario``, run in one batch.

    The copies drop the faults and the actuator and sensor disturbances (which are
    faults too), keep the reference steps (a change of set-point, which a healthy
    arm follows) and the plant (the same physical arm), and take seeds derived from
    the scenario's: the fit's copies and the held-out copies (``holdout``) draw from
    two different seed sequences, so the held-out check never sees the fit's noise.
    ``duration`` (s, default the scenario's) lengthens them: the trajectory goes on
    past the scenario's end as it would in a longer run. ``fitted`` gives the model
    and Kalman intensity the copies' observers run on (its calibration is not used);
    without it the scenario names them (a model file or ``"nominal"``, a number).

    Returns:
        Output name -> its series over the copies that did not diverge, how many
        those are, and a description of them.

    Raises:
        ConfigError: If every copy diverged.
    """
    spec = scenario.diagnosis
    seeds = copy_seeds(scenario, runs, holdout=holdout)
    length = scenario.duration if duration is None else duration
    base = scenario.pin_arm().replace(  # the copies are the same physical arm
        duration=length,
        faults=(),
        disturbances=tuple(d for d in scenario.disturbances if d.point is Injection.REFERENCE),
        diagnosis=dataclasses.replace(spec, enabled=True, calibration=""),
    )
    what = "holdout" if holdout else "calibration"
    rows = [
        base.replace(name=f"{scenario.name}-{what}-{i}", seed=int(seed))
        for i, seed in enumerate(seeds)
    ]
    if fitted is None:
        prepared = prepare(rows, robots)
    else:  # the observers alone, on the fit's model and intensity
        observers = dataclasses.replace(fitted, calibration=None)
        prepared = prepare(rows, robots, fits=lambda _: observers)
    result = run_group(prepared, robots)
    diag = result.diagnosis
    if diag is None:  # the copies have the diagnosis enabled
        raise ConfigError(f"the {what} runs recorded no diagnosis", source=scenario.name)
    ok = result.diverged_at < 0
    if not ok.any():
        raise ConfigError(
            f"every fault-free {what} run diverged; the scenario cannot be calibrated",
            key="diagnosis",
            source=scenario.name,
        )
    series = {name: a[:, ok] for name, a in diag.outputs.items()}
    n_ok = int(ok.sum())
    return series, n_ok, f"{n_ok} fault-free runs of {scenario.name} ({length:g} s each)"
