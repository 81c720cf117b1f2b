"""How the simulated arm differs from its model: the ``[plant.mismatch]`` table of a scenario.

The controller and every observer use the nominal URDF; the plant simulates a
true arm drawn from it (:mod:`fdi.sim.true_arm`): link masses, centres of mass
and rotational inertias perturbed by seeded random draws, joint friction the
model lacks, an unmodelled tool mass and an actuator delay. All zero (the
default, or ``mismatch = "ideal"``) is the ideal arm: the plant *is* the model,
for the validation tests that need exactness::

    [plant.mismatch]
    seed = 1             # which physical arm (default: derived from the scenario seed)
    mass = 0.05          # relative 1σ of each link's mass
    com = 0.005          # m, 1σ of each centre-of-mass coordinate
    inertia = 0.10       # relative 1σ of each principal rotational inertia
    viscous = [16.3, 5.2]  # N·m·s/rad per joint (one value: every joint)
    coulomb = [11.4, 3.6]  # N·m per joint, smooth: F_c tanh(v / coulomb_velocity)
    coulomb_velocity = 0.2  # rad/s
    tool_mass = 0.0      # kg at the tool frame
    actuator_delay = 1   # control periods between a command and its torque
    stribeck = [2.85, 0.9]  # N·m per joint: F_s exp(-(v / stribeck_velocity)^2) on top of F_c
    stribeck_velocity = 0.05  # rad/s
    offset = [-0.65, 0.12]  # N·m per joint, signed: f_o, the same whatever the direction
    load = 0.1           # per joint: Coulomb and Stribeck grow by load |tau| / tau_max

With every term the true arm's friction is, per joint (``s(t)`` the warm-up of
``[plant.friction_drift]``, :class:`FrictionDriftSpec`)::

    tau_f = s(t) [F_v v + (F_c + F_s exp(-(v/v_st)^2)) (1 + c_L |tau| / tau_max) tanh(v/v_s)] + f_o
    s(t)  = 1 + r (1 - (1 - θ_0) exp(-t / T))
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass

import numpy as np

from fdi._fields import validated
from fdi._joints import as_joint_tuple as _as_joint_tuple
from fdi._joints import joint_values
from fdi.errors import ConfigError

__all__ = ["IDEAL", "FrictionDriftSpec", "MismatchSpec", "derived_seed"]

#: Mixed into the scenario seed to derive the default arm seed (``"MISM"``), so the
#: arm's draws are not the noise stream's.
_SEED_TAG = 0x4D49534D

#: Default width of the smooth Coulomb friction, rad/s: ``tanh(v / v_s)`` is the sigmoid
#: ``φ1 / (1 + exp(-φ2 v)) - φ1 / 2`` with ``v_s = 2 / φ2``; Gaz et al. (RA-L 2019, Table I)
#: identify φ2 = 5.1-17.1 s/rad on the Panda's joints (median 9.1), so v_s = 0.12-0.39 (0.22).
DEFAULT_COULOMB_VELOCITY = 0.2

#: Default Stribeck velocity ``v_st`` of ``F_s exp(-(v / v_st)²)``, rad/s: a quarter of the
#: Coulomb width, so the stiction excess lives inside the tanh ramp's first half.
DEFAULT_STRIBECK_VELOCITY = 0.05


@validated
@dataclass(frozen=True)
class MismatchSpec:
    """How the simulated arm differs from the nominal model (all zero: the ideal arm).

    The inertial draws are log-normal around the nominal value (median nominal,
    relative 1σ ≈ the given σ), so a mass or a principal inertia stays positive;
    perturbed principal inertias are then projected onto the physically valid
    set (triangle inequalities, see :func:`fdi.sim.true_arm.draw_arm`).

    Attributes:
        seed: Which physical arm: the same seed draws the same arm. ``None``
            derives it from the scenario seed (:func:`derived_seed`).
        mass: Relative 1σ of each link's mass.
        com: 1σ of each centre-of-mass coordinate, m.
        inertia: Relative 1σ of each principal rotational inertia.
        viscous: Viscous friction ``F_v`` per joint, N·m·s/rad; one value applies
            to every joint, none is zero.
        coulomb: Coulomb friction ``F_c`` per joint, N·m (one value: every joint).
        coulomb_velocity: Width ``v_s`` of the smooth Coulomb term
            ``F_c tanh(v / v_s)``, rad/s.
        tool_mass: Point mass at the tool frame, in the true arm only, kg.
        actuator_delay: Control periods between a command and its torque.
        stribeck: Stribeck (stiction) excess ``F_s`` per joint, N·m (one value: every
            joint): ``F_s exp(-(v / v_st)²)`` adds to ``F_c`` at low speed.
        stribeck_velocity: ``v_st``, rad/s.
        offset: Direction-independent friction offset ``f_o`` per joint, N·m,
            signed (one value: every joint): ``tau_f(v) + tau_f(-v) = 2 f_o``.
        load: Load dependence ``c_L`` per joint (one value: every joint): the Coulomb
            and Stribeck terms are scaled by ``1 + c_L |tau| / tau_max`` with the
            joint's drive torque ``tau`` and effort limit ``tau_max``.
    """

    seed: int | None = None
    mass: float = 0.0
    com: float = 0.0
    inertia: float = 0.0
    viscous: tuple[float, ...] | float = ()
    coulomb: tuple[float, ...] | float = ()
    coulomb_velocity: float = DEFAULT_COULOMB_VELOCITY
    tool_mass: float = 0.0
    actuator_delay: int = 0
    stribeck: tuple[float, ...] | float = ()
    stribeck_velocity: float = DEFAULT_STRIBECK_VELOCITY
    offset: tuple[float, ...] | float = ()
    load: tuple[float, ...] | float = ()

    def __post_init__(self) -> None:
        for name in ("viscous", "coulomb", "stribeck", "offset", "load"):
            _as_joint_tuple(self, name)
        if self.seed is not None and self.seed < 0:
            raise ConfigError(f"must be an integer >= 0, got {self.seed}", key="seed")
        for name, unit in (("mass", ""), ("com", " m"), ("inertia", ""), ("tool_mass", " kg")):
            value = getattr(self, name)
            if not (math.isfinite(value) and value >= 0):
                raise ConfigError(f"must be a finite number >= 0{unit}, got {value}", key=name)
        for name, unit in (
            ("viscous", "N·m·s/rad"),
            ("coulomb", "N·m"),
            ("stribeck", "N·m"),
            ("load", "(dimensionless)"),
        ):
            for i, value in enumerate(joint_values(getattr(self, name))):
                if not (math.isfinite(value) and value >= 0):
                    raise ConfigError(
                        f"must be a finite friction >= 0 {unit}, got {value}", key=f"{name}[{i}]"
                    )
        if not (math.isfinite(self.coulomb_velocity) and self.coulomb_velocity > 0):
            raise ConfigError(
                f"must be a finite velocity > 0 rad/s, got {self.coulomb_velocity}",
                key="coulomb_velocity",
            )
        for i, value in enumerate(joint_values(self.offset)):
            if not math.isfinite(value):
                raise ConfigError(f"must be a finite torque, N·m, got {value}", key=f"offset[{i}]")
        if not (math.isfinite(self.stribeck_velocity) and self.stribeck_velocity > 0):
            raise ConfigError(
                f"must be a finite velocity > 0 rad/s, got {self.stribeck_velocity}",
                key="stribeck_velocity",
            )
        if self.actuator_delay < 0:
            raise ConfigError(
                f"must be a whole number of control periods >= 0, got {self.actuator_delay}",
                key="actuator_delay",
            )

    @property
    def ideal(self) -> bool:
        """Whether the true arm is exactly the model (nothing perturbed, added or delayed)."""
        return (
            self.mass == 0.0
            and self.com == 0.0
            and self.inertia == 0.0
            and not any(joint_values(self.viscous))
            and not any(joint_values(self.coulomb))
            and self.tool_mass == 0.0
            and self.actuator_delay == 0
            and not any(joint_values(self.stribeck))
            and not any(joint_values(self.offset))
            and not any(joint_values(self.load))
        )

    def pinned(self, scenario_seed: int) -> MismatchSpec:
        """This spec with its arm seed resolved (:func:`derived_seed` when ``None``)."""
        if self.seed is not None:
            return self
        return dataclasses.replace(self, seed=derived_seed(scenario_seed))

    def per_joint(self, name: str, nv: int) -> np.ndarray:
        """A per-joint key (``viscous``, ``coulomb``, ...) as ``(nv,)``: none is 0, one is all.

        Raises:
            ConfigError: Neither one value nor ``nv`` values, naming the key and ``nv``.
        """
        values = joint_values(getattr(self, name))
        if len(values) == 0:
            return np.zeros(nv)
        if len(values) == 1:
            return np.full(nv, values[0])
        if len(values) != nv:
            raise ConfigError(
                f"give one value (every joint) or one per joint: the robot has {nv} joints, "
                f"got {len(values)} values",
                key=f"plant.mismatch.{name}",
            )
        return np.array(values, dtype=float)


@validated
@dataclass(frozen=True)
class FrictionDriftSpec:
    """Friction that changes with the joints' temperature over a run (``[plant.friction_drift]``).

    A first-order warm-up from the start temperature scales the velocity-dependent
    friction (viscous, Coulomb, Stribeck; not the offset) of every joint::

        θ(t) = 1 - (1 - θ_0) exp(-t / T)      warm-up fraction, θ(0) = θ_0
        s(t) = 1 + r θ(t)                     friction scale

    so at ``t = T`` from a cold start ``s = 1 + r (1 - e⁻¹)``.

    Attributes:
        relative_change: ``r``, the friction's relative change at full warm-up
            (negative: friction falls as the lubricant warms), > -1.
        time_constant: ``T``, s; 0 (the default) holds ``θ = θ_0`` over the run.
        start: ``θ_0`` in [0, 1], the warm-up already done when the run starts.
    """

    relative_change: float = 0.0
    time_constant: float = 0.0
    start: float = 0.0

    def __post_init__(self) -> None:
        if not (math.isfinite(self.relative_change) and self.relative_change > -1.0):
            raise ConfigError(
                f"must be a finite relative change > -1, got {self.relative_change}",
                key="relative_change",
            )
        if not (math.isfinite(self.time_constant) and self.time_constant >= 0):
            raise ConfigError(
                f"must be a time constant >= 0 s (0: no warm-up in the run), "
                f"got {self.time_constant}",
                key="time_constant",
            )
        if not 0.0 <= self.start <= 1.0:
            raise ConfigError(
                f"must be a warm-up fraction in [0, 1], got {self.start}",
                key="start",
            )

    @property
    def active(self) -> bool:
        """Whether the friction changes (or starts changed) at all."""
        return self.relative_change != 0.0 and (self.time_constant > 0.0 or self.start > 0.0)

    def scale(self, t: float) -> float:
        """``s(t)`` at time ``t`` s."""
        if not self.active:
            return 1.0
        # θ(t) = 1 - (1 - θ_0) exp(-t / T) ; s = 1 + r θ
        decay = math.exp(-t / self.time_constant) if self.time_constant > 0 else 1.0
        theta = 1.0 - (1.0 - self.start) * decay
        return 1.0 + self.relative_change * theta


#: The ideal arm: the plant is the model.
IDEAL = MismatchSpec()


def derived_seed(scenario_seed: int) -> int:
    """The default arm seed of a scenario seed: one 32-bit word of ``SeedSequence([seed, tag])``."""
    return int(np.random.SeedSequence([scenario_seed, _SEED_TAG]).generate_state(1)[0])
