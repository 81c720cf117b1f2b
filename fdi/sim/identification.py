"""A scenario's identified model: fitted on fault-free copies of the scenario, cached on disk.

``diagnosis.model = "identified"`` runs the observers on a model fitted
(:func:`fdi.identify.identify`) to ``diagnosis.identification_runs``
fault-free runs of the scenario's physical arm (robot and plant) under the same
controller and sensors, following an excitation trajectory designed for the
fit (or the task: ``[diagnosis.identification]``, see :func:`fit_model`), and
checked on held-out motions. :class:`Identifier`,
which :func:`fdi.sim.fit.fit` asks before the Kalman intensity and the
calibration, turns such a scenario into a private copy whose
``diagnosis.model`` is the model's file (in a temporary folder that lives as
long as the identifier), once per :func:`fingerprint` in a call (the scenarios of
a family share the model of the first).

The copies drop the faults and the actuator and sensor disturbances (faults
too), keep the reference steps of a task copy, run without the diagnosis, and take seeds
derived from the :func:`fingerprint`, not from the scenario's seed: every
scenario of one physical arm and trajectory (any noise seed, any faults) gets
the same model, so a calibration saved for one of them holds for the others.
Since the copy then names a file, its calibration copies run their
observers on that model, and the calibration's fingerprint holds the file's
content (:func:`model_digest`). The model is cached on disk as part of the
scenario's whole fit (:class:`fdi.sim.fit.FitCache`).
"""

from __future__ import annotations

import dataclasses
import functools
import hashlib
import json
import os
import tempfile
from collections.abc import Iterable
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from fdi._blas import one_blas_thread
from fdi._config import to_dict
from fdi._version import __version__
from fdi.control.factory import ControllerSpec
from fdi.control.pid_config import SignalSource
from fdi.errors import ConfigError, IdentificationError
from fdi.monitor.identification_spec import IdentificationSpec
from fdi.monitor.spec import MODEL_IDENTIFIED, MODEL_NOMINAL, DiagnosisSpec
from fdi.records import COMPLETED_STATUSES, Run
from fdi.robot import Robot
from fdi.scenario import Injection, Scenario
from fdi.sim.assemble import make_run
from fdi.sim.execute import run_group
from fdi.sim.plan import PlannedReference, plan_reference
from fdi.sim.prepare import Prepared, RobotCache, prepare
from fdi.sim.true_arm import plant_record
from fdi.trajectory.excitation import ExcitationSpec, ExcitationTrajectory, design_excitation
from fdi.trajectory.limits import require_within_limits

if TYPE_CHECKING:  # fdi.identify loads scipy: only when a model is fitted or read
    from fdi.identify.model import IdentifiedModel

__all__ = [
    "Identifier",
    "copy_seeds",
    "excitation_spec",
    "excitation_centre",
    "excitation_for",
    "excitation_plan",
    "fault_free_runs",
    "fingerprint",
    "fit_model",
    "holdout_spec",
    "identify_scenario",
    "measured_controller",
    "model_digest",
]

#: Seed salt of the identification copies (the calibration copies use another).
_SALT = 0x1DE47


def measured_controller(scenario: Scenario) -> ControllerSpec:
    """The scenario's controller reading the measured signals (no observer estimate)."""
    return _measured(scenario.controller)


@functools.lru_cache(maxsize=64)
def _measured(controller: ControllerSpec) -> ControllerSpec:
    # built once per controller: a spec's validation reads the rule-base folder, and the
    # fingerprint of every row of a batch asks for it
    measured = SignalSource.MEASURED
    return dataclasses.replace(
        controller, error_rate=measured, error=measured, observer_derivative=False
    )


def fault_free_runs(
    scenario: Scenario,
    diagnosis: DiagnosisSpec,
    seeds: Iterable[int],
    robots: RobotCache,
    what: str,
    *,
    duration: float | None = None,
    plan: PlannedReference | None = None,
    controller: ControllerSpec | None = None,
) -> list[Run]:
    """The completed runs of fault-free copies of ``scenario``: the same physical arm.

    A copy keeps the reference steps (part of the trajectory) that start within
    it and drops the faults and other disturbances. It runs without the diagnosis
    it is fitting for, so its controller reads the measured signals
    (:func:`measured_controller`), whatever ``scenario`` reads; a fit is then the
    same for every error-rate source.

    Args:
        scenario: The scenario whose arm is fitted.
        diagnosis: The copies' diagnosis table (usually disabled).
        seeds: One noise seed per copy.
        robots: Robot cache.
        what: Names the copies ``<scenario>-<what>-<i>``.
        duration: Length of the copies, s (default the scenario's).
        plan: The joint reference the copies track instead of the scenario's
            trajectory (e.g. an excitation), ``duration / dt`` samples; no
            reference step is then applied.
        controller: The copies' controller (default :func:`measured_controller`).

    Returns:
        The copies that did not diverge (a status in
        :data:`fdi.records.COMPLETED_STATUSES`), in seed order.
    """
    length = scenario.duration if duration is None else float(duration)
    steps = () if plan is not None else scenario.disturbances
    base = scenario.pin_arm().replace(
        faults=(),
        disturbances=tuple(d for d in steps if d.point is Injection.REFERENCE and d.t < length),
        diagnosis=diagnosis,
        controller=measured_controller(scenario) if controller is None else controller,
        duration=length,
    )
    rows = [
        base.replace(name=f"{scenario.name}-{what}-{i}", seed=int(seed))
        for i, seed in enumerate(seeds)
    ]
    if plan is None:
        prepared = prepare(rows, robots)
    else:
        if plan.q.shape[0] != base.n_steps:
            raise ValueError(f"plan has {plan.q.shape[0]} samples, the copies {base.n_steps}")
        prepared = []
        for row in rows:
            robots.plant(row)
            prepared.append(Prepared(row, plan, (), False, None, None, robots.arm(row)))
    result = run_group(prepared, robots)
    nominal = robots(scenario.robot, options=scenario.robot_options)
    runs = [make_run(p, nominal, result, i) for i, p in enumerate(prepared)]
    return [r for r in runs if r.status in COMPLETED_STATUSES]


def lag_checked_controller(
    scenario: Scenario, plan: PlannedReference, robot: Robot
) -> tuple[ControllerSpec, tuple[float, ...]]:
    """The copies' controller on ``plan``, each joint's PID slowed to keep its lag margin.

    The scenario's gains hold the derivative loop's margin on its task; an
    excitation can take a joint where it moves far less inertia (:mod:`fdi.control.lag`:
    the Kinova Jaco2's fourth joint, 0.27 x its task's smallest ``m_eff``, chattered at
    its effort limit on the held-out motion). A joint whose derivative step along
    ``plan`` (its smallest ``m_eff``, nominal model, about 200 samples) exceeds
    :data:`fdi.control.lag.STABILITY_SHARE` of the limit has its ``ω`` scaled down;
    the other joints, and a computed-torque controller, keep their gains.

    Returns:
        The controller (:func:`measured_controller`, with explicit gains where some
        joint was slowed) and each joint's scale of ``ω`` (1: unchanged).
    """
    from fdi.control import ControllerKind
    from fdi.control.lag import lag_checked_gains
    from fdi.control.rulebase import load_rule_base
    from fdi.control.tuning import effective_inertia

    controller = measured_controller(scenario)
    if controller.kind is ControllerKind.COMPUTED_TORQUE:
        return controller, (1.0,) * robot.nv
    gains = controller.base_gains(robot, dt=scenario.dt)
    fuzzy = controller.kind is ControllerKind.FUZZY_PID
    factor = float(load_rule_base(controller.rules).kp.max) if fuzzy else 1.0
    m_eff = effective_inertia(robot, plan.q[:: max(1, len(plan.q) // 200)])
    slowed, scale = lag_checked_gains(
        gains, m_eff, factor=factor, delay=scenario.plant.mismatch.actuator_delay, dt=scenario.dt
    )
    if np.all(scale == 1.0):
        return controller, tuple(float(x) for x in scale)
    out = dataclasses.replace(
        controller,
        gain_preset=None,
        kp=tuple(float(x) for x in slowed.kp),
        ki=tuple(float(x) for x in slowed.ki),
        kd=tuple(float(x) for x in slowed.kd),
    )
    return out, tuple(float(x) for x in scale)


def _slowed_text(scale: tuple[float, ...], names: tuple[str, ...]) -> str:
    """``"; gains slowed for the lag margin: j4 x 0.56"`` (empty where none was)."""
    parts = [f"{n} x {s:.3g}" for n, s in zip(names, scale, strict=True) if s < 1.0]
    return f"; gains slowed for the lag margin: {', '.join(parts)}" if parts else ""


def fingerprint(scenario: Scenario) -> str:
    """Hash of everything an identified model depends on.

    That is the package version, the robot, trajectory (with its reference steps; the
    held-out check runs it), controller, sensors, plant, period ``dt``,
    ``diagnosis.identification_runs`` and ``diagnosis.identification``, and the fit's
    method (the Coulomb velocity scale fitted, the Stribeck term and offset). Not the
    run's duration (the fitting runs have their own), the seed, the faults, nor the rest
    of the diagnosis (detectors, calibration).
    """
    identification = to_dict(scenario.diagnosis.identification)
    friction = identification.pop("friction", "coulomb")
    parts: dict[str, object] = {
        "version": __version__,
        "robot": scenario.robot,
        "trajectory": to_dict(scenario.trajectory),
        "controller": to_dict(measured_controller(scenario)),
        "sensors": to_dict(scenario.sensors),
        "plant": plant_record(scenario),
        "dt": scenario.dt,
        "relax_limits": scenario.relax_limits,
        "reference_steps": [
            to_dict(d) for d in scenario.disturbances if d.point is Injection.REFERENCE
        ],
        "identification_runs": scenario.diagnosis.identification_runs,
        "identification": identification,
        # the fit's method: the Coulomb scale fitted (a model cached before it had 0.01)
        "coulomb_velocity": "fitted",
    }
    if friction == "stribeck":  # the viscous + Coulomb family keeps the hashes it had
        parts["friction"] = "stribeck"
    if scenario.robot_options != type(scenario.robot_options)():  # tool frame, locked joints
        parts["robot_options"] = to_dict(scenario.robot_options)
    text = json.dumps(parts, sort_keys=True, default=str)
    return hashlib.sha256(text.encode()).hexdigest()[:16]


def model_digest(path: str | os.PathLike[str]) -> str:
    """SHA-256 of a model file's bytes (hex, 16 digits); ``"missing"`` for no such file."""
    try:
        data = Path(path).read_bytes()
    except OSError:
        return "missing"
    return hashlib.sha256(data).hexdigest()[:16]


class Identifier:
    """The model file of each scenario that asks for ``"identified"`` (see the module docstring).

    Args:
        robots: Robot cache to load through.

    Attributes:
        fits: Models identified (not found in this call) so far.
    """

    def __init__(self, robots: RobotCache) -> None:
        self.robots = robots
        self.fits = 0
        self._files: dict[str, Path] = {}
        self._tmp: tempfile.TemporaryDirectory[str] | None = None

    def __call__(self, scenario: Scenario) -> Scenario:
        """``scenario`` with ``diagnosis.model`` a model file (unchanged unless ``"identified"``).

        Raises:
            ConfigError: If the copies cannot identify a model (every one diverged,
                or the fit fails), naming the reason.
        """
        if scenario.diagnosis.model != MODEL_IDENTIFIED:
            return scenario
        fp = fingerprint(scenario)
        if fp not in self._files:
            model = fit_model(scenario, self.robots)
            self.fits += 1
            self._files[fp] = model.save(self._scratch() / f"{fp}.toml")
        diag = dataclasses.replace(scenario.diagnosis, model=str(self._files[fp]))
        return scenario.replace(diagnosis=diag)

    def _scratch(self) -> Path:
        if self._tmp is None:
            self._tmp = tempfile.TemporaryDirectory(prefix="fdi-models-")
        return Path(self._tmp.name)


def excitation_plan(
    trajectory: ExcitationTrajectory, robot: Robot, dt: float, duration: float
) -> PlannedReference:
    """An excitation sampled on ``k dt`` for ``k < duration / dt`` as a loop reference.

    Raises:
        LimitViolation: The samples leave a position or velocity limit (a design
            checked on a coarser grid than the run's).
    """
    n = int(round(duration / dt))
    ref = trajectory.sample(np.arange(n) * dt, robot)
    require_within_limits(robot, ref)
    return PlannedReference(
        q=np.asarray(ref.q),
        qd=np.asarray(ref.qd),
        qdd=np.asarray(ref.qdd),
        x_nominal=np.asarray(ref.x),
        violations=(),
        events=(),
    )


#: Designed excitations by (robot, robot options, design, centre): one per arm and spec.
_DESIGNS: dict[tuple[object, ...], ExcitationTrajectory] = {}


def excitation_centre(scenario: Scenario, robot: Robot) -> np.ndarray:
    """The rest pose of ``centre = "task"``: the task's first reference sample, moved inside.

    Clipped to 5 % of each finite range inside the design's position margin, so that
    the excitation has room on both sides.
    """
    start = plan_reference(
        scenario.replace(duration=scenario.dt, disturbances=(), faults=()), robot
    ).q[0]
    lo, hi = np.asarray(robot.q_min), np.asarray(robot.q_max)
    finite = np.isfinite(lo) & np.isfinite(hi)
    span = np.where(finite, hi - lo, 0.0)
    inside = (0.5 * ExcitationSpec().margin + 0.05) * span
    low, high = np.where(finite, lo + inside, -np.inf), np.where(finite, hi - inside, np.inf)
    return np.clip(start, low, high)


def excitation_for(
    scenario: Scenario, robot: Robot, spec: ExcitationSpec, ident: IdentificationSpec
) -> ExcitationTrajectory:
    """The excitation ``spec`` designs for ``scenario``'s arm (designed once per process)."""
    centre = excitation_centre(scenario, robot) if ident.centre == "task" else None
    where = None if centre is None else tuple(float(x) for x in centre)
    key = (scenario.robot, scenario.robot_options, spec, where)
    if key not in _DESIGNS:
        _DESIGNS[key] = design_excitation(robot, spec, q0=centre)
    return _DESIGNS[key]


def excitation_spec(ident: IdentificationSpec) -> ExcitationSpec:
    """The design of the fitting runs' excitation."""
    return ExcitationSpec(
        period=ident.period,
        harmonics=ident.harmonics,
        seed=ident.seed,
        max_amplitude=ident.amplitude,
        max_amplitude_m=0.2 * ident.amplitude,
    )


def holdout_spec(ident: IdentificationSpec) -> ExcitationSpec:
    """The held-out motion: another seed, 0.7 x the period, a random draw (not optimised)."""
    return dataclasses.replace(
        excitation_spec(ident), period=0.7 * ident.period, seed=ident.seed + 1, evaluations=1
    )


def copy_seeds(scenario: Scenario, n: int) -> np.ndarray:
    """The noise seeds of the fitting runs (the first ``identification_runs``), then held-out.

    Derived from the :func:`fingerprint` (the arm and trajectory), not the scenario's seed.
    """
    arm = int(fingerprint(scenario), 16) % 2**32
    return np.random.SeedSequence([arm, _SALT]).generate_state(n)


def fit_model(scenario: Scenario, robots: RobotCache) -> IdentifiedModel:
    """Identify ``scenario``'s arm on ``diagnosis.identification_runs`` fault-free runs.

    The runs (``diagnosis.identification``,
    :class:`~fdi.monitor.identification_spec.IdentificationSpec`) are fault-free
    runs of the scenario's physical arm, controller and sensors following the
    excitation trajectory (:mod:`fdi.trajectory.excitation`) or the task, each
    ``period x periods`` s long whatever the scenario's duration. With
    ``validate``, two more fault-free runs the fit never sees, the scenario's task
    and a second Fourier motion (:func:`holdout_spec`), check it: a model that
    predicts some joint's torque worse than the URDF is refused
    (:mod:`fdi.identify.holdout`).

    The prior is the robot's nominal model (:func:`fdi.identify.identify`'s defaults), and
    the Coulomb term's velocity scale is fitted to the runs
    (:func:`fdi.identify.fit.coulomb_velocity`): with the fixed 0.01 rad/s the elbow of
    ``paper``'s true arm (``tanh(v / 0.2)``) kept a 0.39 N·m torque error, most of it at its
    velocity reversals, which the Kalman observer took for a disturbance.

    Raises:
        ConfigError: If every fitting (or held-out) run diverged, or the fit fails or
            is refused (an :class:`~fdi.errors.IdentificationError`, e.g. too little
            excitation, or worse than the URDF on held-out runs), naming the reason.
    """
    from fdi.identify import identify

    spec = scenario.diagnosis
    ident = spec.identification
    n = spec.identification_runs
    seeds = copy_seeds(scenario, n + 2)
    copies = dataclasses.replace(spec, enabled=False, model=MODEL_NOMINAL, calibration="")
    nominal = robots(scenario.robot, options=scenario.robot_options)
    duration = ident.duration

    def runs(what: str, seed: np.ndarray, plan: PlannedReference | None) -> list[Run]:
        controller = None
        if plan is not None and ident.lag_check:  # the gains keep their lag margin on it
            controller, scale = lag_checked_controller(scenario, plan, nominal)
            slowed.append(_slowed_text(scale, nominal.joint_names))
        return fault_free_runs(
            scenario,
            copies,
            seed,
            robots,
            what,
            duration=duration,
            plan=plan,
            controller=controller,
        )

    slowed: list[str] = [""]
    if ident.trajectory == "excitation":
        design = excitation_for(scenario, nominal, excitation_spec(ident), ident)
        plan = excitation_plan(design, nominal, scenario.dt, duration)
        ok = runs("identification", seeds[:n], plan)
        what = (
            f"excitation: Fourier series of {ident.harmonics} harmonics of 1/{ident.period:g} s, "
            f"{ident.periods} period(s) per run, design seed {ident.seed}, planned condition "
            f"number {design.condition_number:.4g}{slowed[-1]}"
        )
    else:
        ok = runs("identification", seeds[:n], None)
        what = "task: the scenario's own trajectory"
    if not ok:
        raise ConfigError(
            "every fault-free identification run diverged; the arm cannot be identified",
            key="diagnosis.model",
            source=scenario.name,
        )
    held: list[Run] = []
    if ident.validate:
        other = excitation_for(scenario, nominal, holdout_spec(ident), ident)
        held = runs("holdout-task", seeds[n : n + 1], None) + runs(
            "holdout-motion",
            seeds[n + 1 : n + 2],
            excitation_plan(other, nominal, scenario.dt, duration),
        )
        if not held:
            raise ConfigError(
                "every fault-free held-out run diverged; the identified model cannot be checked",
                key="diagnosis.identification.validate",
                source=scenario.name,
            )
        if slowed[-1]:
            what += f"; held-out motion{slowed[-1]}"
    try:
        with one_blas_thread():
            return identify(
                ok,
                nominal,
                v_s=None,
                holdout=held,
                trajectory=what,
                stribeck=ident.friction == "stribeck",
            )
    except IdentificationError as e:
        raise ConfigError(
            f"identification on {len(ok)} fault-free runs failed: {e}",
            key="diagnosis.model",
            source=scenario.name,
        ) from e


def identify_scenario(scenario: Scenario | str) -> IdentifiedModel:
    """The model ``"identified"`` gives a scenario, fitted (:func:`fit_model`).

    Args:
        scenario: A :class:`fdi.Scenario`, or a shipped scenario name or path;
            its ``diagnosis.model`` is taken as ``"identified"``.
    """
    s = scenario if isinstance(scenario, Scenario) else Scenario.load(str(scenario))
    s = s.replace(diagnosis=dataclasses.replace(s.diagnosis, model=MODEL_IDENTIFIED))
    return fit_model(s, RobotCache())
