"""Everything a scenario needs before it runs, checked up front: robots, plan, faults, diagnosis.

:func:`prepare` loads each robot once, plans every reference, resolves every
fault against its robot and run, and finds each diagnosed scenario's detector
calibration (a saved set, or one fitted here on fault-free copies of the
scenario, kept for the rest of the process). Any bad input raises before a
single step is simulated.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from fdi.errors import ConfigError
from fdi.faults.spec import FaultSpec, FaultType
from fdi.faults.validate import ResolvedFault, validate_faults
from fdi.monitor.calibration import CalibrationSet, calibrate_series, fingerprint
from fdi.robot import Robot
from fdi.scenario import Injection, Scenario
from fdi.sim.plan import PlannedReference, plan_reference

__all__ = [
    "Prepared",
    "RobotCache",
    "calibration_for",
    "diagnosis_enabled",
    "disturbance_faults",
    "prepare",
]

#: Calibration sets fitted in this process, by scenario fingerprint.
_FITTED: dict[str, CalibrationSet] = {}
#: Calibration sets read from files in this process, by (path, mtime, size).
_LOADED: dict[tuple[str, int, int], CalibrationSet] = {}


class RobotCache:
    """Robots by (name, payload kg), each loaded once."""

    def __init__(self) -> None:
        self._robots: dict[tuple[str, float], Robot] = {}

    def __call__(self, name: str, payload: float = 0.0) -> Robot:
        """The robot ``name`` carrying ``payload`` kg at its end-effector."""
        key = (name, float(payload))
        if key not in self._robots:
            self._robots[key] = Robot.load(name, payload_kg=payload)
        return self._robots[key]


@dataclass
class Prepared:
    """One scenario ready to run.

    Attributes:
        scenario: The scenario.
        plan: Its reference.
        faults: Its faults, resolved against the robot and the run, followed by
            its actuator and sensor disturbances as faults (:func:`disturbance_faults`).
        diagnosed: Whether the observers and detectors run.
        calibration: The detector calibration (``None`` when not diagnosed, or
            when the run only records the observers).
    """

    scenario: Scenario
    plan: PlannedReference
    faults: tuple[ResolvedFault, ...]
    diagnosed: bool
    calibration: CalibrationSet | None


def disturbance_faults(scenario: Scenario, nv: int) -> tuple[FaultSpec, ...]:
    """The seed's actuator and sensor step disturbances as faults of the library.

    An actuator step of ``size`` N·m is an ``actuator_bias``, a sensor step of
    ``size`` rad a ``sensor_bias`` on the measured position, on its joint or on
    every joint, with the same onset and duration; the reference step stays in
    the plan.
    """
    kinds = {Injection.ACTUATOR: FaultType.ACTUATOR_BIAS, Injection.SENSOR: FaultType.SENSOR_BIAS}
    out = []
    for d in scenario.disturbances:
        if d.point in kinds:
            joints = [d.joint] if d.joint is not None else list(range(1, nv + 1))
            out += [
                FaultSpec(type=kinds[d.point], t=d.t, duration=d.duration, joint=j, size=d.size)
                for j in joints
            ]
    return tuple(out)


def diagnosis_enabled(scenario: Scenario) -> bool:
    """Whether ``scenario``'s diagnosis runs (see :attr:`DiagnosisSpec.enabled`).

    Raises:
        ConfigError: ``diagnosis.enabled = true`` without velocity noise, which the
            Kalman observer needs as its measurement noise.
    """
    noisy = scenario.sensors.velocity_noise_std > 0
    enabled = scenario.diagnosis.enabled
    if enabled and not noisy:
        raise ConfigError(
            "the diagnosis needs sensors.velocity_noise_std > 0 (the Kalman observer's "
            "measurement noise); set it, or diagnosis.enabled = false",
            key="diagnosis.enabled",
            source=scenario.name,
        )
    return noisy if enabled is None else enabled


def prepare(
    scenarios: Sequence[Scenario], robots: RobotCache, *, calibrate: bool = True
) -> list[Prepared]:
    """Check and plan every scenario (see the module docstring).

    Args:
        scenarios: The scenarios.
        robots: Robot cache to load through.
        calibrate: Find a calibration for each diagnosed scenario; ``False``
            leaves ``calibration`` empty (observers only).

    Raises:
        FdiError: On any bad scenario, naming it and the key.
    """
    # Scenarios that differ only in what the plan does not depend on (seed, sensors,
    # controller, faults, actuator and sensor disturbances) share one plan.
    cache: dict[tuple[Any, ...], PlannedReference] = {}
    out = []
    for s in scenarios:
        nominal = robots(s.robot)
        faults = validate_faults(
            s.faults, nominal, duration=s.duration, dt=s.dt, key="faults", source=s.name
        ) + validate_faults(
            disturbance_faults(s, nominal.nv),
            nominal,
            duration=s.duration,
            dt=s.dt,
            key="disturbances",
            source=s.name,
        )
        diagnosed = diagnosis_enabled(s)
        key = (
            s.robot,
            s.trajectory,
            tuple(d for d in s.disturbances if d.point is Injection.REFERENCE),
            s.dt,
            s.n_steps,
            s.relax_limits,
        )
        if key not in cache:
            cache[key] = plan_reference(s, nominal)
        robots(s.robot, s.plant.payload_kg)
        out.append(Prepared(s, cache[key], faults, diagnosed, None))
    if calibrate:
        for p in out:
            if p.diagnosed:
                p.calibration = calibration_for(p.scenario, robots)
    return out


def calibration_for(scenario: Scenario, robots: RobotCache) -> CalibrationSet:
    """The detector calibration of ``scenario``: its saved set, or one fitted on fault-free runs.

    Raises:
        ConfigError: A saved set that is missing, unreadable, or made for another
            robot, period or set of detectors.
    """
    nominal = robots(scenario.robot)
    path = scenario.diagnosis.calibration
    if path:
        try:
            cal = _load_set(Path(path))
        except ConfigError as e:
            raise ConfigError(
                f"{e.detail} ({e.source})", key="diagnosis.calibration", source=scenario.name
            ) from e
        cal.check(scenario, nominal.nv)
        return cal
    fp = fingerprint(scenario)
    if fp not in _FITTED:
        _FITTED[fp] = fit_calibration(scenario, robots)
    return _FITTED[fp]


def _load_set(path: Path) -> CalibrationSet:
    """A saved calibration set, read once per file version in this process."""
    try:
        stat = path.stat()
    except OSError:
        return CalibrationSet.load(path)  # raises the file's error
    key = (str(path.resolve()), stat.st_mtime_ns, stat.st_size)
    if key not in _LOADED:
        _LOADED[key] = CalibrationSet.load(path)
    return _LOADED[key]


def fit_calibration(scenario: Scenario, robots: RobotCache) -> CalibrationSet:
    """Fit ``scenario``'s detectors on ``diagnosis.calibration_runs`` fault-free copies of it.

    The copies drop the faults and the actuator and sensor disturbances (which are
    faults too), keep the reference steps (a change of set-point, which a healthy
    arm follows), and take seeds derived from the scenario's (so they differ from
    the scenario's own draws).
    """
    from fdi.sim.execute import run_group  # late: the executor imports this module

    spec = scenario.diagnosis
    seeds = np.random.SeedSequence([scenario.seed, 0xCA11B]).generate_state(spec.calibration_runs)
    base = scenario.replace(
        faults=(),
        disturbances=tuple(d for d in scenario.disturbances if d.point is Injection.REFERENCE),
        diagnosis=dataclasses.replace(spec, enabled=True, calibration=""),
    )
    rows = [
        base.replace(name=f"{scenario.name}-calibration-{i}", seed=int(seed))
        for i, seed in enumerate(seeds)
    ]
    prepared = prepare(rows, robots, calibrate=False)
    result = run_group(prepared, robots)
    diag = result.diagnosis
    assert diag is not None
    nominal = robots(scenario.robot)
    ok = result.diverged_at < 0
    if not ok.any():
        raise ConfigError(
            "every fault-free calibration run diverged; the scenario cannot be calibrated",
            key="diagnosis",
            source=scenario.name,
        )
    return calibrate_series(
        spec,
        diag.residual[:, ok],
        diag.consistency[:, ok],
        diag.nis[:, ok],
        dt=scenario.dt,
        robot=nominal.name,
        joint_names=tuple(nominal.joint_names),
        fingerprint=fingerprint(scenario),
        source=f"{int(ok.sum())} fault-free runs of {scenario.name} ({scenario.duration} s each)",
    )
