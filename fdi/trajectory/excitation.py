"""Excitation trajectories for identification: band-limited Fourier series, well conditioned.

Each joint follows a finite Fourier series of fundamental ``omega_f = 2 pi / T_f``
and ``L`` harmonics (Swevers, Ganseman, Tükel, De Schutter, Van Brussel, IEEE
T-RA 13(5), 1997; Gaz et al., RA-L 2019, identify the Panda on this kind)::

    q_j(t)   = q0_j + sum_l a_jl / (w l) sin(w l t) - b_jl / (w l) cos(w l t)
    qd_j(t)  =        sum_l a_jl cos(w l t) + b_jl sin(w l t)
    qdd_j(t) =        sum_l -a_jl w l sin(w l t) + b_jl w l cos(w l t)          (w = omega_f)

It is periodic (period ``T_f``) and band-limited to ``L / T_f`` Hz. Three linear
constraints per joint make every period start and end at rest at ``q0``::

    q_j(0) = q0_j:   sum_l b_jl / l = 0
    qd_j(0) = 0:     sum_l a_jl = 0
    qdd_j(0) = 0:    sum_l l b_jl = 0

so the coefficients are ``c_j = N z_j`` with ``N`` an orthonormal basis of the
constraints' null space (``2 L - 3`` free values per joint).

Limits, with the margins of :class:`ExcitationSpec`: a joint's displacement and
velocity are scaled (per joint, exactly, since both are linear in ``c_j``) to
``(1 - margin)`` of its position range around ``q0`` (at most ``max_amplitude``)
and of its velocity limit; then every joint is scaled by one factor (bisection)
until the nominal model's torque (Pinocchio's RNEA, no friction) stays within
``(1 - effort_margin)`` of every effort limit.

The free values ``z`` minimise the log condition number of the identification's
own regressor (:func:`fdi.identify.regressor.regressor`, rigid body plus viscous
and Coulomb columns), rows of joint ``j`` divided by the RMS of its torque and
columns normalised as in :func:`fdi.identify.regressor.base_analysis`, on the
base columns of the seeded start. The start is the best of ``starts`` seeded
random draws; the search is ``scipy.optimize.minimize`` (L-BFGS-B,
finite-difference gradient), stopped after ``evaluations`` objective evaluations,
and the best point it evaluated is kept.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import pinocchio as pin

from fdi._blas import one_blas_thread
from fdi._fields import validated
from fdi.errors import ConfigError
from fdi.robot import Robot
from fdi.trajectory.reference import JointReference, finite_difference

__all__ = ["ExcitationSpec", "ExcitationTrajectory", "design_excitation", "fourier_basis"]

#: Samples per period of the grid the design is evaluated on: 20 per cycle of the fifth
#: harmonic (a sampled peak within 1 - cos(pi / 20) = 1.2 % of the true one; the final
#: scaling to the limits is made on a grid four times finer).
GRID_PER_PERIOD = 100


class _Spent(Exception):
    """The search's evaluation budget is spent."""


@validated
@dataclass(frozen=True)
class ExcitationSpec:
    """How an excitation trajectory is designed.

    Attributes:
        period: Fundamental period ``T_f``, s.
        harmonics: Number of harmonics ``L``; the band is ``L / T_f`` Hz.
        margin: Fraction of each joint's position range (around ``q0``) and velocity
            limit kept free.
        effort_margin: Fraction of each effort limit kept free for what the nominal
            model does not hold (friction, model error, the controller's feedback).
        max_amplitude: Largest displacement from ``q0``, rad (revolute; for a
            prismatic joint ``max_amplitude_m``); it bounds continuous joints.
        max_amplitude_m: Largest displacement of a prismatic joint, m.
        seed: Seed of the random starts.
        starts: Random starts drawn; the best starts the search.
        evaluations: Objective evaluations the search may spend after the starts.
        v_s: Velocity scale of the Coulomb columns ``tanh(v / v_s)``, rad/s.
    """

    period: float = 5.0
    harmonics: int = 5
    margin: float = 0.1
    effort_margin: float = 0.3
    max_amplitude: float = math.pi / 2
    max_amplitude_m: float = 0.5
    seed: int = 0
    starts: int = 8
    evaluations: int = 300
    v_s: float = 0.01

    def __post_init__(self) -> None:
        for name in ("period", "max_amplitude", "max_amplitude_m", "v_s"):
            value = getattr(self, name)
            if not (math.isfinite(value) and value > 0):
                raise ConfigError(f"must be a finite number > 0, got {value}", key=name)
        for name in ("margin", "effort_margin"):
            value = getattr(self, name)
            if not (math.isfinite(value) and 0 <= value < 1):
                raise ConfigError(f"must be in [0, 1), got {value}", key=name)
        if self.harmonics < 2:
            raise ConfigError(
                f"must be an integer >= 2 (three rest constraints on 2 L coefficients), "
                f"got {self.harmonics}",
                key="harmonics",
            )
        for name in ("starts", "evaluations"):
            if getattr(self, name) < 1:
                raise ConfigError(f"must be an integer >= 1, got {getattr(self, name)}", key=name)


def fourier_basis(harmonics: int) -> np.ndarray:
    """``N``, ``(2 L, 2 L - 3)``: orthonormal basis of the rest constraints' null space.

    Coefficients are ordered ``[a_1 .. a_L, b_1 .. b_L]``.
    """
    ell = np.arange(1, harmonics + 1, dtype=np.float64)
    zeros = np.zeros(harmonics)
    constraints = np.array(
        [
            np.concatenate([zeros, 1.0 / ell]),  # q(0) = q0
            np.concatenate([np.ones(harmonics), zeros]),  # qd(0) = 0
            np.concatenate([zeros, ell]),  # qdd(0) = 0
        ]
    )
    _, _, vt = np.linalg.svd(constraints)
    return np.ascontiguousarray(vt[3:].T)


def _series(coef: np.ndarray, omega: float, t: np.ndarray) -> tuple[np.ndarray, ...]:
    """Displacement, velocity and acceleration ``(n, nv)`` of coefficients ``(nv, 2 L)``."""
    n_h = coef.shape[1] // 2
    a, b = coef[:, :n_h], coef[:, n_h:]
    w = omega * np.arange(1, n_h + 1)  # (L,)
    s, c = np.sin(np.outer(t, w)), np.cos(np.outer(t, w))  # (n, L)
    d = s @ (a / w).T - c @ (b / w).T
    v = c @ a.T + s @ b.T
    acc = -(s * w) @ a.T + (c * w) @ b.T
    return d, v, acc


@dataclass(frozen=True)
class ExcitationTrajectory:
    """A designed excitation: its Fourier coefficients and how well it conditions the fit.

    Attributes:
        q0: Centre (and rest position) per joint, rad or m.
        coefficients: ``(nv, 2 L)``, ``[a_1 .. a_L, b_1 .. b_L]`` per joint, rad/s or m/s.
        period: Fundamental period, s.
        condition_number: Of the weighted base regressor on the design grid.
        rank: Its number of base parameters (identifiable combinations).
        peak_position: Per joint, ``max |q - q0| / available range`` on the grid (<= 1).
        peak_velocity: Per joint, ``max |qd| / v_max`` (<= 1 - margin).
        peak_effort: Per joint, ``max |tau| / effort_max`` of the nominal model (<= 1 - margin).
        evaluations: Objective evaluations spent.
    """

    q0: tuple[float, ...]
    coefficients: tuple[tuple[float, ...], ...]
    period: float
    condition_number: float
    rank: int
    peak_position: tuple[float, ...]
    peak_velocity: tuple[float, ...]
    peak_effort: tuple[float, ...]
    evaluations: int

    def sample(self, times: np.ndarray, robot: Robot | None = None) -> JointReference:
        """The reference at uniformly spaced ``times`` (s).

        Args:
            times: Sample times ``(n,)``, s, uniformly spaced.
            robot: The arm whose end-effector position ``x`` is computed (forward
                kinematics; ``xd``, ``xdd`` by finite differences); ``None`` leaves them NaN.
        """
        t = np.asarray(times, dtype=np.float64)
        d, v, a = _series(np.asarray(self.coefficients), 2 * math.pi / self.period, t)
        q = np.asarray(self.q0)[None, :] + d
        if robot is None:
            x = xd = xdd = np.full((t.size, 3), np.nan)
        else:
            x = np.asarray(robot.end_effector_position(q))
            h = float(t[1] - t[0]) if t.size > 1 else 1.0
            xd, xdd = finite_difference(x, h)
        notes = ("excitation: finite Fourier series, analytic derivatives",)
        return JointReference(t, q, v, a, x, xd, xdd, np.zeros((t.size, 3)), notes=notes)


def _available(robot: Robot, spec: ExcitationSpec, q0: np.ndarray) -> tuple[np.ndarray, ...]:
    """Per joint ``(room below q0, room above q0, velocity bound)`` after the margins."""
    lim = robot.limits
    prismatic = np.array(
        ["Prismatic" in robot.model.joints[i].shortname() for i in range(1, robot.model.njoints)]
    )
    cap = np.where(prismatic, spec.max_amplitude_m, spec.max_amplitude)
    span = np.asarray(lim.q_max) - np.asarray(lim.q_min)
    keep = 0.5 * spec.margin * np.where(np.isfinite(span), span, 0.0)
    below = np.minimum(q0 - np.asarray(lim.q_min) - keep, cap)
    above = np.minimum(np.asarray(lim.q_max) - q0 - keep, cap)
    if np.any(below <= 0) or np.any(above <= 0):
        bad = int(np.flatnonzero((below <= 0) | (above <= 0))[0])
        raise ConfigError(
            f"centre {q0[bad]:g} of joint {robot.joint_names[bad]!r} leaves no room inside its "
            f"limits [{lim.q_min[bad]:g}, {lim.q_max[bad]:g}] with margin {spec.margin}",
            key="q0",
        )
    return below, above, (1 - spec.margin) * np.asarray(lim.v_max)


class _Design:
    """The scaled trajectory and its objective for free values ``z`` (see the module docstring)."""

    def __init__(self, robot: Robot, spec: ExcitationSpec, q0: np.ndarray) -> None:
        self.robot, self.spec, self.q0 = robot, spec, q0
        self.basis = fourier_basis(spec.harmonics)
        self.omega = 2 * math.pi / spec.period
        self.t = np.arange(GRID_PER_PERIOD) * (spec.period / GRID_PER_PERIOD)
        self.below, self.above, self.v_bound = _available(robot, spec, q0)
        self.effort = (1 - spec.effort_margin) * np.asarray(robot.limits.effort_max)
        self.columns: list[int] | None = None
        self.evaluations = 0
        self.budget = spec.evaluations
        self.best: tuple[float, np.ndarray] = (math.inf, np.zeros(0))

    def coefficients(self, z: np.ndarray, times: np.ndarray | None = None) -> np.ndarray:
        """Limit-scaled coefficients ``(nv, 2 L)`` of free values ``z``."""
        t = self.t if times is None else times
        coef = z.reshape(self.robot.nv, -1) @ self.basis.T
        d, v, _ = _series(coef, self.omega, t)
        with np.errstate(divide="ignore"):  # a joint that does not move keeps scale inf
            scale = np.minimum.reduce(
                [
                    self.above / np.maximum(d.max(axis=0), 0.0),
                    self.below / np.maximum(-d.min(axis=0), 0.0),
                    self.v_bound / np.abs(v).max(axis=0),
                ]
            )
        coef = coef * np.where(np.isfinite(scale), scale, 0.0)[:, None]
        if self._effort_ratio(coef, t) <= 1.0:
            return coef
        lo, hi = 0.0, 1.0  # one factor on every joint: the largest that keeps the efforts
        for _ in range(12):
            mid = 0.5 * (lo + hi)
            lo, hi = (mid, hi) if self._effort_ratio(coef * mid, t) <= 1.0 else (lo, mid)
        return coef * lo

    def _effort_ratio(self, coef: np.ndarray, t: np.ndarray) -> float:
        return float(np.max(np.abs(self.torque(coef, t)) / self.effort))

    def torque(self, coef: np.ndarray, t: np.ndarray) -> np.ndarray:
        """The nominal model's torque ``(n, nv)`` along the trajectory (RNEA)."""
        d, v, a = _series(coef, self.omega, t)
        q = self.q0 + d
        model, data = self.robot.model, self.robot.model.createData()
        return np.array([pin.rnea(model, data, q[k], v[k], a[k]) for k in range(t.size)])

    def weighted(self, coef: np.ndarray) -> np.ndarray:
        """The identification's weighted, column-normalised regressor on the grid."""
        from fdi.identify.fit import planned_regressor

        d, v, a = _series(coef, self.omega, self.t)
        w = planned_regressor(self.robot, self.q0 + d, v, a, self.spec.v_s)
        norms = np.linalg.norm(w, axis=0)
        return w / np.where(norms > 0, norms, 1.0)

    def cost(self, z: np.ndarray) -> float:
        """``log10`` condition number of the base columns (``columns`` fixed at the start).

        Raises:
            _Spent: Once ``budget`` evaluations are spent (the best so far is ``best``).
        """
        if self.evaluations >= self.budget:
            raise _Spent
        self.evaluations += 1
        w = self.weighted(self.coefficients(z))
        if self.columns is None:
            from fdi.identify.regressor import base_analysis

            self.columns = list(base_analysis(w).base_columns)
        sv = np.linalg.svd(w[:, self.columns], compute_uv=False)
        value = float(np.log10(sv[0] / max(sv[-1], 1e-300)))
        if value < self.best[0]:
            self.best = (value, np.array(z, dtype=np.float64))
        return value


def design_excitation(
    robot: Robot, spec: ExcitationSpec | None = None, q0: np.ndarray | None = None
) -> ExcitationTrajectory:
    """Design an excitation trajectory for ``robot`` (see the module docstring).

    Args:
        robot: The arm; its limits and nominal inertias are used.
        spec: Design options (default :class:`ExcitationSpec`).
        q0: Centre and rest position per joint; default the middle of each joint's
            position range (0 for a joint without limits).

    Returns:
        The trajectory; the same for the same robot, spec and ``q0``.

    Raises:
        ConfigError: A ``q0`` of the wrong length or leaving no room within a limit.
    """
    spec = ExcitationSpec() if spec is None else spec
    lim = robot.limits
    if q0 is None:
        lo, hi = np.asarray(lim.q_min), np.asarray(lim.q_max)
        bounded = np.isfinite(lo) & np.isfinite(hi)
        centre = 0.5 * (np.where(bounded, lo, 0.0) + np.where(bounded, hi, 0.0))
    else:
        centre = np.asarray(q0, dtype=np.float64).reshape(-1)
        if centre.shape != (robot.nv,):
            raise ConfigError(f"expected {robot.nv} values, got {centre.size}", key="q0")
    with one_blas_thread():
        return _design(_Design(robot, spec, centre))


def _design(design: _Design) -> ExcitationTrajectory:
    from scipy import optimize

    from fdi.identify.regressor import base_analysis

    robot, spec, centre, lim = design.robot, design.spec, design.q0, design.robot.limits
    n_free = robot.nv * design.basis.shape[1]
    rng = np.random.default_rng(spec.seed)
    starts = rng.standard_normal((spec.starts, n_free))
    # the base columns of the first start decide what the condition number is taken over
    design.budget = spec.evaluations + spec.starts
    for z0 in starts:
        design.cost(z0)
    try:
        optimize.minimize(design.cost, design.best[1], method="L-BFGS-B")
    except _Spent:
        pass
    z = design.best[1]
    # the final scaling on a grid four times finer than the design's
    fine = np.arange(4 * GRID_PER_PERIOD) * (spec.period / (4 * GRID_PER_PERIOD))
    coef = design.coefficients(z, fine)
    d, v, _ = _series(coef, design.omega, fine)
    tau = design.torque(coef, fine)
    room = np.where(d >= 0, design.above, design.below)
    base = base_analysis(design.weighted(coef))
    return ExcitationTrajectory(
        q0=tuple(float(x) for x in centre),
        coefficients=tuple(tuple(float(x) for x in row) for row in coef),
        period=float(spec.period),
        condition_number=base.condition_number,
        rank=base.rank,
        peak_position=tuple(float(x) for x in np.max(np.abs(d) / room, axis=0)),
        peak_velocity=tuple(float(x) for x in np.abs(v).max(axis=0) / np.asarray(lim.v_max)),
        peak_effort=tuple(float(x) for x in np.abs(tau).max(axis=0) / np.asarray(lim.effort_max)),
        evaluations=design.evaluations,
    )
