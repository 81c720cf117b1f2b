"""A scenario for any arm, derived from its URDF: :meth:`fdi.Scenario.for_robot`.

Everything comes from the model's numbers and is stated in :class:`Derivation`:

- **Task trajectory**: an ellipse of the end effector around a well-conditioned
  configuration (seeded draws inside the inner 60 % of every joint range, best
  first, see :func:`_centres`), in the pair of world axes the arm moves best
  in, traced at a constant angular rate. The planner's own joint reference
  (:func:`fdi.trajectory.plan_joint_reference`, sampled every 10 ms) is checked:
  every joint stays :data:`POSITION_CLEARANCE` of its range clear of both
  limits, under :data:`VELOCITY_FRACTION` of its velocity limit, and the torque
  the true arm needs, ``τ_need = (1 + δ) |RNEA(q, q̇, q̈)| + F_v |q̇| + F_c``
  (nominal model, :data:`INERTIA_MARGIN` ``δ`` for the drawn inertial errors, the
  derived friction), under ``EFFORT_FRACTION - MIN_PID_SHARE`` of the effort
  limit. A
  period too fast for a velocity or effort check is slowed; a centre that
  fails otherwise is dropped for the next one. Where the URDF has collision
  geometry and hpp-fcl (shipped with Pinocchio) loads it, no pair of
  non-adjacent links may touch along the path (:mod:`fdi.derive_collision`).
- **Gains**: pole placement (:func:`fdi.control.tuning.pole_placement_gains`) on
  ``m_j = max_q M_jj(q)``, with the effort rule of
  :func:`fdi.control.tuning.bandwidth` given, per joint, only the effort the
  trajectory leaves: ``f_j = EFFORT_FRACTION - max_t τ_need,j / τ_max,j``, and
  divided by the rule base's largest gain factor (the fuzzy PID raises ``Kp``
  up to it), and slowed until the derivative crossover ``k Kd / m_eff`` times
  the loop's lag (actuator delay plus one sample) is at most :data:`LAG_PHASE`
  on the reference (``m_eff = 1 / (M⁻¹)_jj``).
- **True arm**: :func:`fdi.derive_mismatch.derived_mismatch`.

Sensors are the shipped bases', scaled to the arm's effort limits
(:mod:`fdi.derive_sensing`); drive and diagnosis keep the spec's defaults,
except ``diagnosis.model = "identified"`` (the true arm has friction the URDF lacks),
the calibration margin :data:`CALIBRATION_MARGIN` (thresholds fitted for a tenth of the
``false_alarms_per_hour`` target, a margin for their tail fit)
and :data:`ROBUST_DIAGNOSIS`: the friction adaptation and the re-basing of
``docs/robustness.md`` on, as on the shipped bases; the motion normalisation stays
off, its coefficients being fitted per arm and model. The gains are checked on the
task only: ``diagnosis.identification.lag_check`` is on, so that the identification's
excitations, which can take a joint where it moves far less inertia, slow that
joint's PID to keep its derivative loop's lag margin (:mod:`fdi.control.lag`).
The derivation is a scenario table (:attr:`Derivation.table`), which
:meth:`fdi.Scenario.for_robot` builds: this module sits below the scenario.
"""

from __future__ import annotations

import math
import os
from dataclasses import dataclass
from typing import Any

import numpy as np

from fdi._config import to_dict
from fdi.control import ControllerSpec
from fdi.control.rulebase import load_rule_base
from fdi.control.tuning import effective_inertia, joint_inertia, pole_placement_gains
from fdi.derive_collision import CollisionCheck, collision_check
from fdi.derive_mismatch import derived_mismatch
from fdi.derive_sensing import derived_sensors
from fdi.errors import ConfigError, FdiError
from fdi.mismatch import MismatchSpec
from fdi.robot import Robot
from fdi.trajectory import Ellipse, NativeTiming, plan_joint_reference

__all__ = [
    "CALIBRATION_MARGIN",
    "EFFORT_FRACTION",
    "INERTIA_MARGIN",
    "LAG_PHASE",
    "POSITION_CLEARANCE",
    "ROBUST_DIAGNOSIS",
    "VELOCITY_FRACTION",
    "Derivation",
    "derive_scenario",
]

#: Share of each joint's range kept clear of both of its limits.
POSITION_CLEARANCE = 0.05
#: Largest share of each joint's velocity limit the reference may use.
VELOCITY_FRACTION = 0.5
#: Largest share of each joint's effort limit the command may use (trajectory plus PID).
EFFORT_FRACTION = 0.8
#: Relative allowance on the nominal inverse dynamics for the true arm's inertial errors:
#: 2σ of the derived mass draw (5 %) and a margin for the inertia draw (10 %).
INERTIA_MARGIN = 0.2
#: Smallest share of the effort limit left for the PID's error correction.
MIN_PID_SHARE = 0.1
#: Error the proportional action must correct within its share, rad (or m): the bandwidth
#: rule's default (:func:`fdi.control.tuning.bandwidth`).
EXPECTED_ERROR = 0.05
#: Phase the loop's lag may cost at the derivative crossover, rad (about 29 degrees): with
#: ``ω_c = k Kd / m_eff`` (``m_eff = 1 / (M⁻¹)_jj``, the inertia the joint alone moves
#: against, its smallest on the reference; ``k`` the rule base's largest gain factor) and
#: the lag ``(d + 1) dt`` of ``d`` periods of actuator delay plus the sample,
#: ``ω_c (d + 1) dt <= LAG_PHASE``.
LAG_PHASE = 0.5
#: Largest ``ω dt`` of the loop (the bandwidth rule's sampling limit).
OMEGA_DT = 0.05
#: Period of the ellipse before any slowing, s (the seed's ω = π/4 rad/s).
BASE_PERIOD = 8.0
#: Default run length, s: one period plus 2 s.
DEFAULT_DURATION = 10.0
#: The ``[diagnosis]`` subtables of a derived scenario: the online friction adaptation
#: (:mod:`fdi.monitor.adaptation`) and the re-basing after an isolated fault
#: (:mod:`fdi.monitor.rebase`) on, with their defaults; neither needs per-arm coefficients.
ROBUST_DIAGNOSIS: dict[str, dict[str, bool]] = {
    "adaptation": {"enabled": True},
    "rebase": {"enabled": True},
}
#: ``diagnosis.calibration_margin`` of a derived scenario: its thresholds are calibrated for
#: ``false_alarms_per_hour / CALIBRATION_MARGIN``, 0.1/h for the default target of 1/h an
#: arm is held to. The fit extrapolates the statistic's exponential tail from its fault-free
#: copies (:mod:`fdi.detect.tail`): on 20 copies of 10 s (0.05 h watched) and 12 channels,
#: 3.7 decades of rate beyond the data, on a scale ``β`` fitted to the 20 largest peaks
#: (relative error ``1/√20 ≈ 0.22``), so a ``β`` 22 % low puts the rate at
#: ``10^(0.22 · 3.7) ≈ 6.5`` times the rate calibrated for. Calibrated for 1/h, the derived
#: Kinova Jaco2 raised 10/h [3.2, 23] in 0.5 h and the UR3 14/h [7.7, 23] in 1 h
#: (``benchmarks/robots.py --fault-free-hours``); for 0.1/h, the Kinova 2/h [0.24, 7.2] and
#: the UR3 6/h [2.2, 13] in 1 h (``docs/robots.md``). The target itself stays the user's:
#: the budget warning checks a campaign's fault-free hours against it.
CALIBRATION_MARGIN = 10.0
#: Sample period of the checked plans, s (the run plans on its own dt; the margins cover it).
_SEARCH_DT = 0.01
_AXES = ("x", "y", "z")


@dataclass(frozen=True)
class Derivation:
    """A derived scenario and the figures it was checked against, per joint.

    Attributes:
        table: The scenario as a table (``Scenario.from_dict`` of it is the scenario).
        joint_names: The joints, in model order.
        q_min: Lower position limits from the URDF, rad or m (``-inf``: continuous).
        q_max: Upper position limits, rad or m.
        v_max: Velocity limits, rad/s or m/s.
        effort_max: Effort limits, N·m or N.
        q_low: Lowest reference position, rad or m.
        q_high: Highest reference position, rad or m.
        qd_peak: Largest ``|q̇|`` of the reference, rad/s or m/s.
        tau_need_peak: Largest ``τ_need`` along the reference, N·m or N.
        inertia: ``max_q M_jj(q)`` of the gains, kg·m² or kg.
        omega: Pole magnitude of the gains, rad/s.
        gain_factor: The rule base's largest ``Kp`` factor the gains allow for.
        period: Period of the ellipse, s.
        collision: What the self-collision check did.
        seed: Seed of the configuration draws.
    """

    table: dict[str, Any]
    joint_names: tuple[str, ...]
    q_min: tuple[float, ...]
    q_max: tuple[float, ...]
    v_max: tuple[float, ...]
    effort_max: tuple[float, ...]
    q_low: tuple[float, ...]
    q_high: tuple[float, ...]
    qd_peak: tuple[float, ...]
    tau_need_peak: tuple[float, ...]
    inertia: tuple[float, ...]
    omega: tuple[float, ...]
    gain_factor: float
    period: float
    collision: str
    seed: int


def _robot_of(robot: str | os.PathLike[str] | Robot) -> tuple[str, Robot]:
    if isinstance(robot, Robot):
        if robot.payload_kg:
            raise ConfigError(
                f"robot {robot.name!r} carries a payload of {robot.payload_kg} kg: derive the "
                "scenario for the bare arm and add the payload under [plant]",
                key="robot",
            )
        name = robot.name if robot.urdf_path is None else _name_or_path(robot)
        return name, robot
    if not isinstance(robot, str | os.PathLike):
        raise ConfigError(
            f"expected a robot name, a URDF path or a Robot, got {type(robot).__name__}",
            key="robot",
        )
    text = os.fspath(robot)
    loaded = Robot.load(text)
    return (str(loaded.urdf_path) if _is_path(text) else text), loaded


def _robot_table(name: str, robot: Robot) -> str | dict[str, str]:
    """The tool frame of a loaded robot, where it is not the one its name loads with.

    Raises:
        ConfigError: The robot has other joints than its URDF loads with (locked joints:
            give them in a scenario's ``[robot] locked`` table instead).
    """
    default = Robot.load(name)
    if default.joint_names != robot.joint_names:
        raise ConfigError(
            f"robot {robot.name!r} has the joints {', '.join(robot.joint_names)}, its URDF loads "
            f"with {', '.join(default.joint_names)}: derive the scenario from the name or path "
            "and lock joints in its [robot] table",
            key="robot",
        )
    same = default.ee_frame == robot.ee_frame
    return name if same else {"name": name, "tool_frame": robot.ee_frame}


def _is_path(text: str) -> bool:
    return text.endswith(".urdf") or os.sep in text


def _name_or_path(robot: Robot) -> str:
    from fdi._robot_names import resolve

    try:
        known, path = resolve(robot.name)
    except FdiError:
        return str(robot.urdf_path)
    same = robot.urdf_path is not None and path.resolve() == robot.urdf_path.resolve()
    return robot.name if known is not None and same else str(robot.urdf_path)


def _inner_limits(robot: Robot, share: float) -> tuple[np.ndarray, np.ndarray]:
    """The middle ``share`` of every range (continuous joints: of ``[-π, π]``)."""
    lo = np.where(np.isfinite(robot.q_min), robot.q_min, -math.pi)
    hi = np.where(np.isfinite(robot.q_max), robot.q_max, math.pi)
    pad = 0.5 * (1.0 - share) * (hi - lo)
    return lo + pad, hi - pad


def _centres(robot: Robot, rng: np.random.Generator, n: int) -> list[tuple[np.ndarray, int, int]]:
    """Candidate ``(configuration, axis u, axis w)``, best conditioned first.

    The score of a configuration is the smallest singular value of the two rows
    of the position Jacobian for the axis pair (the pair with the largest is
    kept) times ``1 - max_j |g_j(q)| / τ_max,j``, the effort gravity leaves, times
    ``min_j m_eff,j / M_jj`` with ``m_eff,j = 1 / (M⁻¹)_jj``: near 0 where two axes
    line up and one joint moves almost nothing (the Panda's joints 1 and 3 at ``q2 = 0``).
    """
    lo, hi = _inner_limits(robot, 0.6)
    mid = np.where(np.isfinite(robot.q_min) & np.isfinite(robot.q_max), 0.5 * (lo + hi), 0.0)
    qs = np.vstack([mid, rng.uniform(lo, hi, size=(n, robot.nv))])
    scored = []
    for q in qs:
        jac = robot.jacobian(q)[:3]
        best = (-1.0, 0, 2)
        for u, w in ((0, 2), (0, 1), (1, 2)):
            s = float(np.linalg.svd(jac[[u, w]], compute_uv=False)[-1])
            best = max(best, (s, u, w))
        # prefer configurations that leave effort to move: scale by the unloaded share
        load = float(np.max(np.abs(robot.gravity(q)) / robot.effort_max))
        # and joints that move against their own inertia: m_eff,j / M_jj, m_eff = 1 / (M^-1)_jj
        mass = robot.mass_matrix(q)
        coupling = float(np.min(1.0 / np.diag(np.linalg.inv(mass)) / np.diag(mass)))
        scored.append((best[0] * max(0.0, 1.0 - load) * coupling, q, best[1], best[2]))
    scored.sort(key=lambda item: -item[0])
    return [(q, u, w) for s, q, u, w in scored if s > 1e-3]


@dataclass(frozen=True)
class _Check:
    q: np.ndarray
    qd: np.ndarray
    tau_need: np.ndarray
    m_eff: np.ndarray


def _check(
    trajectory: dict[str, Any], duration: float, robot: Robot, mismatch: MismatchSpec
) -> _Check:
    """The planner's reference of the ellipse over ``duration``, every :data:`_SEARCH_DT`."""
    unit = {axis: np.eye(3)[i] for i, axis in enumerate(_AXES)}
    a, b = trajectory["semi_axes"]
    u, w = (unit[axis] for axis in trajectory["axes"])
    path = Ellipse(trajectory["center"], a, b, u=u, w=w, phase=0.0)
    times = np.arange(int(round(duration / _SEARCH_DT))) * _SEARCH_DT
    ref = plan_joint_reference(robot, path, NativeTiming(trajectory["omega"]), times=times)
    tau = np.abs(robot.inverse_dynamics(ref.q, ref.qd, ref.qdd))
    fv = mismatch.per_joint("viscous", robot.nv)
    fc = mismatch.per_joint("coulomb", robot.nv)
    # τ_need = (1 + δ) |RNEA(q, q̇, q̈)| + F_v |q̇| + F_c
    need = (1.0 + INERTIA_MARGIN) * tau + fv * np.abs(ref.qd) + fc
    # m_eff,j = 1 / (M^-1)_jj: the inertia joint j alone accelerates, the others held
    m_eff = effective_inertia(robot, ref.q[:: max(1, len(ref.q) // 200)])
    return _Check(q=ref.q, qd=ref.qd, tau_need=need, m_eff=m_eff)


def _within(robot: Robot, check: _Check) -> tuple[bool, float, float]:
    """``(positions clear, velocity ratio, effort ratio)`` of a planned reference."""
    finite = np.isfinite(robot.q_min) & np.isfinite(robot.q_max)
    span = np.where(finite, robot.q_max - robot.q_min, 0.0)
    lo = robot.q_min + POSITION_CLEARANCE * span
    hi = robot.q_max - POSITION_CLEARANCE * span
    inside = bool(np.all((check.q >= lo) & (check.q <= hi) | ~finite))
    v_ratio = float(np.max(np.abs(check.qd) / (VELOCITY_FRACTION * robot.v_max)))
    share = EFFORT_FRACTION - MIN_PID_SHARE
    e_ratio = float(np.max(check.tau_need / (share * robot.effort_max)))
    return inside, v_ratio, e_ratio


def _trajectory(
    robot: Robot, q: np.ndarray, u: int, w: int, size: float, period: float
) -> dict[str, Any]:
    x = robot.end_effector_position(q)
    a, b = size, 0.5 * size
    # the ellipse starts at centre + a e_u: put that start at the configuration's tip
    centre = x.copy()
    centre[u] -= a
    return {
        "path": "ellipse",
        "center": [round(float(c), 4) for c in centre],
        "semi_axes": [round(a, 4), round(b, 4)],
        "axes": [_AXES[u], _AXES[w]],
        "timing": "native",
        "omega": 2.0 * math.pi / period,
    }


def derive_scenario(
    robot: str | os.PathLike[str] | Robot,
    *,
    duration: float = DEFAULT_DURATION,
    dt: float = 1e-3,
    seed: int = 0,
    candidates: int = 48,
) -> Derivation:
    """Derive a scenario for ``robot`` from its URDF (see the module docstring).

    Args:
        robot: A shipped or example-robot-data name, a URDF path, or a loaded
            :class:`~fdi.robot.Robot` (without payload).
        duration: Run length, s (the checks cover it).
        dt: Control period, s.
        seed: Seed of the scenario and of the configuration draws.
        candidates: Configurations drawn for the ellipse's centre.

    Raises:
        ConfigError: No candidate passes the checks (naming the robot), or bad input.
        RobotLoadError: The robot does not load.
    """
    name, model = _robot_of(robot)
    mismatch = derived_mismatch(model, dt=dt)
    rng = np.random.default_rng(seed)
    _, reach = _reach(model)
    collide: CollisionCheck = collision_check(model)
    table: dict[str, Any] = {
        "name": f"{_stem(name)}-derived",
        "robot": _robot_table(name, model),
        "duration": duration,
        "dt": dt,
        "seed": seed,
        "plant": {"mismatch": to_dict(mismatch)},
        "sensors": derived_sensors(model.effort_max),
        "diagnosis": {
            "model": "identified",
            "calibration_margin": CALIBRATION_MARGIN,
            # the gains are checked on the task: the excitations check their own lag margin
            "identification": {"lag_check": True},
            **{k: dict(v) for k, v in ROBUST_DIAGNOSIS.items()},
        },
    }
    found = None
    reasons: list[str] = []
    for q, u, w in _centres(model, rng, candidates):
        size = min(0.1, 0.12 * reach)
        period = BASE_PERIOD
        for _ in range(6):
            spec = _trajectory(model, q, u, w, size, period)
            try:
                check = _check(spec, duration, model, mismatch)
            except FdiError as e:  # out of reach, or a limit the planner refuses
                reasons.append(type(e).__name__)
                break
            inside, v_ratio, e_ratio = _within(model, check)
            if not inside:
                size *= 0.5
                continue
            slow = max(v_ratio, 1.0)
            if e_ratio > 1.0:
                slow = max(slow, 1.5)
            if slow > 1.0:
                period *= 1.1 * slow
                continue
            if collide.collides(check.q[:: max(1, len(check.q) // 200)]):
                reasons.append("self-collision")
                break
            found = (spec, period)
            break
        if found is not None:
            break
    if found is None:
        raise ConfigError(
            f"no ellipse around {candidates + 1} drawn configurations keeps {name!r} within "
            f"{1 - 2 * POSITION_CLEARANCE:.0%} of its ranges, {VELOCITY_FRACTION:.0%} of its "
            f"velocity and {EFFORT_FRACTION - MIN_PID_SHARE:.0%} of its effort limits"
            + (f" (last failures: {', '.join(dict.fromkeys(reasons[-3:]))})" if reasons else ""),
            key="robot",
        )
    spec, period = found
    controller, m, omega, factor = _gains(model, check, dt, mismatch.actuator_delay)
    table.update(trajectory=spec, controller=controller)
    return Derivation(
        table=table,
        joint_names=model.joint_names,
        q_min=_t(model.q_min),
        q_max=_t(model.q_max),
        v_max=_t(model.v_max),
        effort_max=_t(model.effort_max),
        q_low=_t(check.q.min(axis=0)),
        q_high=_t(check.q.max(axis=0)),
        qd_peak=_t(np.abs(check.qd).max(axis=0)),
        tau_need_peak=_t(check.tau_need.max(axis=0)),
        inertia=_t(m),
        omega=_t(omega),
        gain_factor=factor,
        period=period,
        collision=collide.description,
        seed=seed,
    )


def _gains(
    robot: Robot, check: _Check, dt: float, delay: int
) -> tuple[dict[str, Any], np.ndarray, np.ndarray, float]:
    """Pole-placement gains of the default controller within what the trajectory leaves."""
    spec = ControllerSpec()
    m = joint_inertia(robot)
    factor = load_rule_base(spec.rules).kp.max if spec.kind.value == "fuzzy_pid" else 1.0
    share = EFFORT_FRACTION - check.tau_need.max(axis=0) / robot.effort_max
    # ω = min(ω_dt / dt, sqrt(f τ_max / (3 m k e_exp))): Kp e_exp = 3 m ω² e_exp <= f τ_max / k
    w_effort = np.sqrt(share * robot.effort_max / (3.0 * m * factor * EXPECTED_ERROR))
    # ω_c (d + 1) dt <= φ with ω_c = k Kd / m_eff = 3 k m ω / m_eff:
    # ω <= φ m_eff / (3 k m (d + 1) dt)
    lag = (delay + 1) * dt
    w_step = LAG_PHASE * check.m_eff / (3.0 * m * factor * lag)
    omega = np.minimum(np.minimum(OMEGA_DT / dt, w_effort), w_step)
    gains = pole_placement_gains(m, omega)
    controller = {
        "kind": spec.kind.value,
        "kp": list(_t(gains.kp, 4)),
        "ki": list(_t(gains.ki, 4)),
        "kd": list(_t(gains.kd, 4)),
    }
    return controller, m, omega, float(factor)


def _reach(robot: Robot) -> tuple[np.ndarray, float]:
    from fdi.kinematics.numeric import arm_reach

    return arm_reach(robot)


def _stem(name: str) -> str:
    base = os.path.basename(name)
    return base.removesuffix(".urdf") or "robot"


def _t(a: Any, digits: int | None = None) -> tuple[float, ...]:
    values = np.asarray(a, dtype=float).reshape(-1)
    if digits is None:
        return tuple(float(v) for v in values)
    return tuple(float(f"{v:.{digits}g}") for v in values)
