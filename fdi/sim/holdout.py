"""Fault-free copies of a scenario, and the held-out check of a calibration on them.

:func:`fault_free_outputs` runs fault-free copies of a scenario in one batch:
the copies a calibration is fitted on, or (``holdout``) copies on another seed
sequence that the fit never sees. :func:`holdout_rates` counts each calibrated
detector's false alarms on held-out copies.
"""

from __future__ import annotations

import dataclasses

import numpy as np

from fdi.detect.calibration_set import CalibrationSet
from fdi.detect.events import alarm_onsets
from fdi.detect.rates import RateEstimate
from fdi.errors import ConfigError
from fdi.monitor.wiring import detector_slots, stack, warmup_steps
from fdi.scenario import Injection, Scenario
from fdi.sim.calibration_kalman import IntensityFitter
from fdi.sim.execute import run_group
from fdi.sim.identification import Identifier, ModelCache
from fdi.sim.prepare import RobotCache, prepare

__all__ = ["copy_seeds", "fault_free_outputs", "holdout_rates"]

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
) -> tuple[dict[str, np.ndarray], int, str]:
    """The diagnosis outputs of ``runs`` fault-free copies of ``scenario``, run in one batch.

    The copies drop the faults and the actuator and sensor disturbances (which are
    faults too), keep the reference steps (a change of set-point, which a healthy
    arm follows) and the plant (the same physical arm), and take seeds derived from
    the scenario's: the fit's copies and the held-out copies (``holdout``) draw from
    two different seed sequences, so the held-out check never sees the fit's noise.
    ``duration`` (s, default the scenario's) lengthens them: the trajectory goes on
    past the scenario's end as it would in a longer run.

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
    result = run_group(prepare(rows, robots), robots)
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


def holdout_rates(
    scenario: Scenario | str,
    cal: CalibrationSet,
    runs: int | None = None,
    *,
    robots: RobotCache | None = None,
    cache: bool = True,
) -> dict[str, RateEstimate]:
    """Count each calibrated detector's false alarms on fault-free runs it was not fitted on.

    The held-out copies are those of :func:`fault_free_outputs` with ``holdout``:
    the same arm, trajectory and sensors, new noise seeds. Each detector runs
    (offline, which gives the loop's alarms) on its input after the observer
    warm-up, and its alarm onsets are counted over every channel.

    Args:
        scenario: The scenario (or a shipped name or path) the set was fitted for.
        cal: The calibration set.
        runs: Held-out runs (default: the scenario's ``diagnosis.holdout_runs``), >= 1.
        robots: Robot cache to load through.
        cache: Read and write the model and Kalman-intensity disk caches; ``False`` refits.

    Returns:
        Detector name -> its alarm count and the fault-free hours it was counted on.
    """
    s = scenario if isinstance(scenario, Scenario) else Scenario.load(str(scenario))
    spec = s.diagnosis
    n_runs = spec.holdout_runs if runs is None else runs
    if n_runs < 1:
        raise ConfigError(f"must be >= 1, got {n_runs}", key="diagnosis.holdout_runs")
    robots = robots if robots is not None else RobotCache()
    # the model and the Kalman intensity the set was fitted with (cached, or fitted again)
    identifier = Identifier(robots, ModelCache() if cache else None)
    s = identifier(s)
    s = IntensityFitter(robots, use_cache=cache)(s)
    series, n_ok, _ = fault_free_outputs(s, robots, n_runs, holdout=True)
    del identifier  # its temporary model file (without a cache) is no longer read
    nominal = robots(s.robot, options=s.robot_options)
    k0 = warmup_steps(spec, s.dt)
    warm = {name: a[k0:] for name, a in series.items()}
    n = next(iter(warm.values())).shape[0]
    hours = n * n_ok * s.dt / 3600.0
    out = {}
    for slot in detector_slots(spec, nominal.nv, tuple(nominal.joint_names)):
        trace = cal.detectors[slot.name].make_detector().run(stack(slot, warm))
        alarms = int(np.count_nonzero(alarm_onsets(trace.alarms, trace.t)))
        out[slot.name] = RateEstimate(alarms=alarms, hours=hours)
    return out
