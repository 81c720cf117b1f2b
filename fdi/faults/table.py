"""The shipped fault kinds: one :class:`~fdi.faults.kinds.FaultKind` entry per type.

This table is the only place a shipped type is declared; importing
:mod:`fdi.faults` registers it. Per type: its effect in the window, then ``size``
with its valid range, then its other keys (``t`` and ``duration`` always apply)::

    actuator        (tau: torque delivered for the command tau_cmd)
    actuator_bias          tau = tau_cmd + size          N·m, nonzero        joint
    loss_of_effectiveness  tau = (1 - size) tau_cmd      lost fraction (0, 1]  joint
    actuator_stuck         tau = tau(k0), held           no size             joint
    actuator_saturation    tau = clip(tau, -size, size)  N·m, (0, effort)    joint
    sensor          (y: measured position, or velocity with channel = velocity)
    sensor_bias            y = y + size                  rad, nonzero        joint, channel
    sensor_drift           y = y + size (t - t0)         rad/s, nonzero      joint, channel
    sensor_freeze          y = y(k0), held               no size             joint, channel
    sensor_noise           y = y + size n, n ~ N(0, 1)   rad, > 0            joint, channel, seed
    sensor_dropout         y = NaN w.p. probability      no size             joint, channel,
                                                                             probability, seed
    sensor_gain            y = (1 + size) y              (-1, inf), nonzero  joint, channel
    external        (tau_ext: torque on the plant)
    external_impulse       half-sine, peak size          N·m, nonzero        joint, duration*
    external_step          tau_ext = size                N·m, nonzero        joint
    external_sine          size sin(2 pi f (t - t0) + phase)  N·m, > 0       joint, frequency, phase
    collision              J_p(q)^T size d / |d|         N, > 0              direction, point,
                                                                             link or joint
    model_change    (the true plant differs from the nominal model)
    payload                size kg at the end-effector   kg, > 0             (none)
    friction               -(viscous v + coulomb tanh(v / epsilon))          joint, viscous,
                                                                             coulomb, epsilon

(* required.) The impulse is ``size sin(pi (i + 1/2) / N)`` at the ``i``-th of
the window's ``N`` steps; the collision force ``size d / |d|`` acts at ``point``
of the link, ``J_p`` being that point's Jacobian.

Units of the per-type keys: ``channel`` is ``position`` (default), ``velocity``
or ``both``; ``probability`` in (0, 1] (default 1: every sample lost);
``seed`` an integer (default: the scenario's seed); ``frequency`` Hz;
``phase`` rad (default 0); ``direction`` a world-frame vector (normalised);
``point`` m in the link's frame (default its origin); ``link`` a link or frame
name (default the end-effector frame; ``joint`` instead names the joint's child
link); ``viscous`` N·m·s/rad ≥ 0; ``coulomb`` N·m ≥ 0 (at least one > 0);
``epsilon`` rad/s > 0 (default :data:`FRICTION_EPSILON`). On the velocity
channel read rad/s for rad and rad/s² for rad/s; on a prismatic joint N for N·m
and m for rad.

Label codes are pinned in the entries (0 is healthy) and never change:

====  =========================  ====  =========================
code  type                       code  type
====  =========================  ====  =========================
1     actuator_bias              9     sensor_dropout
2     loss_of_effectiveness      10    sensor_gain
3     actuator_stuck             11    external_impulse
4     actuator_saturation        12    external_step
5     sensor_bias                13    external_sine
6     sensor_drift               14    collision
7     sensor_freeze              15    payload
8     sensor_noise               16    friction
====  =========================  ====  =========================

A new type takes a code no entry holds (any of 17..127).
"""

from __future__ import annotations

from fdi.errors import ConfigError
from fdi.faults import sizing as _s
from fdi.faults._families import (
    ActuatorFaults,
    ExternalFaults,
    FrictionFaults,
    PayloadFaults,
    SensorFaults,
)
from fdi.faults.kinds import FaultClass, FaultKey, FaultKind, SizeRule
from fdi.faults.spec import FAULTS, FaultSpec
from fdi.robot import Robot

__all__ = ["SHIPPED"]

# -- keys --------------------------------------------------------------------------------------

_JOINT = FaultKey("joint", "", "joint index from 1 or joint name", required=True)
_CHANNEL = FaultKey("channel", "", "position (default), velocity or both")
_SEED = FaultKey("seed", "", "seed of the draws (default: the scenario's)")


def _size(unit: str, meaning: str) -> FaultKey:
    return FaultKey("size", unit, meaning, required=True)


# -- sizes -------------------------------------------------------------------------------------


def _nonzero(x: float) -> bool:
    return x != 0.0


def _positive(x: float) -> bool:
    return x > 0.0


def _fraction(x: float) -> bool:
    return 0.0 < x <= 1.0


def _gain(x: float) -> bool:
    return x > -1.0 and x != 0.0


_TORQUE = "f τ_j"
_RANGE = "f R_j"

# -- checks ------------------------------------------------------------------------------------


def _saturation_below_limit(spec: FaultSpec, robot: Robot, j: int | None, dt: float) -> None:
    if j is None or spec.size is None:
        return
    limit = float(robot.effort_max[j])
    if not spec.size < limit:
        raise ConfigError(
            f"reduced limit {spec.size} N·m is not below the effort limit of joint {j + 1} "
            f"({robot.joint_names[j]}); valid: (0, {limit:g}) N·m",
            key="size",
        )


def _sine_below_nyquist(spec: FaultSpec, robot: Robot, j: int | None, dt: float) -> None:
    if spec.frequency is None:
        return
    nyquist = 0.5 / dt
    if not spec.frequency < nyquist:
        raise ConfigError(
            f"{spec.frequency} Hz is not below the Nyquist frequency of dt = {dt} s; "
            f"valid: (0, {nyquist:g}) Hz",
            key="frequency",
        )


def _link_or_joint(spec: FaultSpec) -> None:
    if spec.link is not None and spec.joint is not None:
        raise ConfigError("a collision takes link or joint (its child link), not both", key="joint")


def _some_friction(spec: FaultSpec) -> None:
    if not ((spec.viscous or 0.0) > 0 or (spec.coulomb or 0.0) > 0):
        raise ConfigError("friction needs viscous > 0 N·m·s/rad or coulomb > 0 N·m", key="viscous")


# -- the table ---------------------------------------------------------------------------------

_A, _S, _E, _M = (FaultClass.ACTUATOR, FaultClass.SENSOR, FaultClass.EXTERNAL,
                  FaultClass.MODEL_CHANGE)  # fmt: skip
_F = 0.05  # default relative size of every sized kind

#: The shipped kinds, in code order.
SHIPPED: tuple[FaultKind, ...] = (
    FaultKind("actuator_bias", _A, 1, ActuatorFaults,
              (_JOINT, _size("N·m", "torque added to the command")),
              SizeRule(_nonzero, "any nonzero torque, N·m", _s.size_torque, _TORQUE), _F,
              doc="tau = tau_cmd + size"),
    FaultKind("loss_of_effectiveness", _A, 2, ActuatorFaults,
              (_JOINT, _size("", "fraction of the commanded torque lost")),
              SizeRule(_fraction, "(0, 1], the fraction of torque lost", _s.size_fraction, "f",
                       per_joint=False), _F,
              doc="tau = (1 - size) tau_cmd"),
    FaultKind("actuator_stuck", _A, 3, ActuatorFaults, (_JOINT,),
              doc="tau = tau(k0), held from the onset"),
    FaultKind("actuator_saturation", _A, 4, ActuatorFaults,
              (_JOINT, _size("N·m", "the reduced torque limit")),
              SizeRule(_positive, "> 0 N·m, the reduced torque limit", _s.size_saturation,
                       "(1 - f) τ_j"), _F,
              check_run=_saturation_below_limit, doc="tau = clip(tau, -size, size)"),
    FaultKind("sensor_bias", _S, 5, SensorFaults,
              (_JOINT, _size("rad", "offset of the measurement"), _CHANNEL),
              SizeRule(_nonzero, "any nonzero offset, rad (rad/s on the velocity channel)",
                       _s.size_range, _RANGE), _F,
              doc="y = y + size"),
    FaultKind("sensor_drift", _S, 6, SensorFaults,
              (_JOINT, _size("rad/s", "rate of the drift"), _CHANNEL),
              SizeRule(_nonzero, "any nonzero rate, rad/s (rad/s² on the velocity channel)",
                       _s.size_range, _RANGE + " per second"), _F,
              doc="y = y + size (t - t0)"),
    FaultKind("sensor_freeze", _S, 7, SensorFaults, (_JOINT, _CHANNEL),
              doc="y = y(k0), held from the onset"),
    FaultKind("sensor_noise", _S, 8, SensorFaults,
              (_JOINT, _size("rad", "standard deviation of the added noise"), _CHANNEL, _SEED),
              SizeRule(_positive, "> 0, a standard deviation in rad (rad/s on velocity)",
                       _s.size_range, _RANGE), _F,
              doc="y = y + size n, n ~ N(0, 1)"),
    FaultKind("sensor_dropout", _S, 9, SensorFaults,
              (_JOINT, _CHANNEL,
               FaultKey("probability", "", "chance a sample is lost, (0, 1], default 1"), _SEED),
              doc="y = NaN with the probability"),
    FaultKind("sensor_gain", _S, 10, SensorFaults,
              (_JOINT, _size("", "relative gain error"), _CHANNEL),
              SizeRule(_gain, "(-1, 0) or (0, inf), the relative gain error: y = (1 + size) y",
                       _s.size_fraction, "f", per_joint=False), _F,
              doc="y = (1 + size) y"),
    FaultKind("external_impulse", _E, 11, ExternalFaults,
              (_JOINT, _size("N·m", "peak torque of the half-sine"),
               FaultKey("duration", "s", "length of the half-sine", required=True)),
              SizeRule(_nonzero, "any nonzero peak torque, N·m", _s.size_torque, _TORQUE), _F,
              grid={"duration": 0.05}, doc="tau_ext = size sin(pi (i + 1/2) / N), N steps"),
    FaultKind("external_step", _E, 12, ExternalFaults,
              (_JOINT, _size("N·m", "torque on the joint")),
              SizeRule(_nonzero, "any nonzero torque, N·m", _s.size_torque, _TORQUE), _F,
              doc="tau_ext = size"),
    FaultKind("external_sine", _E, 13, ExternalFaults,
              (_JOINT, _size("N·m", "amplitude"),
               FaultKey("frequency", "Hz", "frequency, below Nyquist", required=True),
               FaultKey("phase", "rad", "phase at the onset, default 0")),
              SizeRule(_positive, "> 0 N·m, the amplitude", _s.size_torque, _TORQUE), _F,
              grid={"frequency": 1.0}, check_run=_sine_below_nyquist,
              doc="tau_ext = size sin(2 pi f (t - t0) + phase)"),
    FaultKind("collision", _E, 14, ExternalFaults,
              (_size("N", "force magnitude"),
               FaultKey("direction", "", "world-frame force direction (normalised)",
                        required=True),
               FaultKey("link", "", "link or frame hit (default the end-effector)"),
               FaultKey("joint", "", "instead of link: the joint whose child link is hit"),
               FaultKey("point", "m", "point of application in the link frame")),
              SizeRule(_positive, "> 0 N, the force magnitude (the sign is in direction)",
                       _s.size_collision, "f τ_j / d_j"), _F,
              target="link", grid={"direction": [0.0, 0.0, -1.0], "duration": 0.1},
              check=_link_or_joint, doc="tau_ext = J_p(q)^T size d / |d|"),
    FaultKind("payload", _M, 15, PayloadFaults, (_size("kg", "mass at the end-effector"),),
              SizeRule(_positive, "> 0 kg", _s.size_payload, "f τ_1 / (g d_1)"), _F,
              target="tool", doc="the true model carries size kg at the end-effector"),
    FaultKind("friction", _M, 16, FrictionFaults,
              (_JOINT, FaultKey("viscous", "N·m·s/rad", "added viscous coefficient"),
               FaultKey("coulomb", "N·m", "added Coulomb torque"),
               FaultKey("epsilon", "rad/s", "velocity scale of the smoothed Coulomb term")),
              SizeRule(None, "none; a relative size sets viscous, N·m·s/rad", _s.size_friction,
                       "viscous = f τ_j / v_j", key="viscous"), _F,
              check=_some_friction, doc="tau_f = -(viscous v + coulomb tanh(v / epsilon))"),
)  # fmt: skip
FAULTS.ship(SHIPPED)
