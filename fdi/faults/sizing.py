"""Fault sizes relative to the robot: a fraction of a joint's range turned into the natural unit.

A campaign states sizes as fractions (2 %, 5 %, 20 %) so that one grid fits any
arm; :func:`fault_size` turns a fraction ``f`` into the ``size`` a
:class:`~fdi.faults.FaultSpec` takes, by the :class:`~fdi.faults.kinds.SizeRule`
of the type's entry (the rules below are the shipped ones, written here once and
named by :mod:`fdi.faults.table`), for joint ``j`` with effort limit
``τ_j`` (N·m), velocity limit ``v_j`` (rad/s) and position range
``R_j = q_max - q_min`` (rad; ``2π`` when a limit is infinite)::

    actuator_bias, external_impulse,
    external_step, external_sine   size = f τ_j                       N·m
    loss_of_effectiveness          size = f                           lost fraction
    actuator_saturation            size = (1 - f) τ_j                 N·m, the reduced limit
                                   (1 - f) τ_peak,j with peak_command given
    sensor_bias, sensor_noise      size = f R_j                       rad (offset, std)
    sensor_drift                   size = f R_j                       rad/s (R_j per second)
    sensor_gain                    size = f                           relative gain error
    collision                      size = f τ_j / d_j                 N
    payload                        size = f τ_1 / (g d_1)             kg
    friction                       viscous = f τ_j / v_j              N·m·s/rad
    actuator_stuck, sensor_freeze,
    sensor_dropout                 no size (None)

``d_j`` is the distance from joint ``j``'s origin to the tool point (the
end-effector frame) at the neutral configuration ``q = clip(0, q_min, q_max)``
(on ``arm2dof`` the stretched arm: ``d_1 = 0.8 m``, ``d_2 = 0.3 m``), so a
collision force at the tool loads joint ``j`` with about ``f τ_j``, and a
payload's weight at full reach loads the first joint with ``f τ_1``
(``g = 9.81 m/s²``, Pinocchio's gravity).

A saturation below the effort limit but above every torque the trajectory needs
changes nothing; given ``peak_command`` (``τ_peak,j``, the peak ``|τ|`` the
trajectory commands on joint ``j``, e.g.
:func:`fdi.campaign.sizes.peak_command`), the reduced limit is
``(1 - f) τ_peak,j``, so a stated size clips the peak command by ``f``.

Sizes in σ. :func:`sigma_unit` is the natural-unit size of one standard deviation
of the fault-free residual that the fault moves on joint ``j``: ``σ_r,j``, the
momentum residual's (N·m), or ``σ_c,j``, the kinematic consistency residual's
(rad/s, ``c = Δy_q / dt - y_v``), at control period ``dt``; a size of ``k σ`` is
``k`` times it::

    actuator_bias, external_impulse,
    external_step, external_sine   σ_r,j                       N·m (r follows the torque)
    collision                      σ_r,j / d_j                 N
    payload                        σ_r,1 / (g d_1)             kg
    loss_of_effectiveness          σ_r,j / τ_peak,j            lost fraction (r = -f τ at the peak)
    sensor_bias                    σ_c,j dt                    rad (a one-sample jump of 1 σ in c)
    sensor_noise                   σ_c,j dt / √2               rad (adds 1 σ of white noise to c)
    sensor_drift                   σ_c,j                       rad/s (shifts c by 1 σ)

Other types have no size in σ (``None``).

Sizes in measurement-noise σ. :func:`noise_unit` is one standard deviation of the
fault-free position measurement, ``σ_q = √(σ_n² + δ²/12)`` with ``σ_n`` the
sensor's white noise and ``δ`` the encoder step (uniform quantisation), rad; it
needs no calibration, so a campaign plans with it at once::

    sensor_bias, sensor_noise      σ_q                         rad
    sensor_drift                   σ_q / (1 s)                 rad/s (1 σ per second)

A sensor fault above :data:`SENSOR_SANITY_NOISE` of these σ (a 2 % share of a UR
joint's range, 0.25 rad, is about 10,000 σ_q of its 17-bit encoder and 2e-5 rad
noise) is far beyond anything a detector needs; :func:`sensor_noise_multiple` tells
how many σ_q a size is, and campaigns warn above the bound.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np
import pinocchio as pin

from fdi.errors import ConfigError
from fdi.faults.spec import fault_kind
from fdi.robot import Robot
from fdi.sensors import SensorSpec

#: One number per joint (a sequence or a 1-D array).
PerJoint = Sequence[float] | np.ndarray

__all__ = [
    "NOISE_SIZED",
    "SENSOR_SANITY_NOISE",
    "fault_size",
    "noise_unit",
    "sensor_noise_multiple",
    "sigma_unit",
    "size_collision",
    "size_fraction",
    "size_friction",
    "size_payload",
    "size_range",
    "size_saturation",
    "size_torque",
    "tool_distance",
]


def tool_distance(robot: Robot, joint: int) -> float:
    """Distance from joint ``joint``'s origin (index from 0) to the tool point, m.

    Measured at the neutral configuration ``q = clip(0, q_min, q_max)``.
    """
    q = np.clip(np.zeros(robot.nv), robot.q_min, robot.q_max)
    data = robot.model.createData()
    pin.forwardKinematics(robot.model, data, q)
    pin.updateFramePlacements(robot.model, data)
    jid = _joint_id(robot, joint)
    tool = data.oMf[robot.ee_frame_id].translation
    return float(np.linalg.norm(tool - data.oMi[jid].translation))


def fault_size(
    fault_type: str,
    fraction: float,
    robot: Robot,
    joint: int | str | None = None,
    *,
    peak_command: PerJoint | None = None,
) -> float | None:
    """The natural-unit size of a fault of relative size ``fraction`` (see the module docstring).

    Args:
        fault_type: The fault type or its name.
        fraction: Relative size, in (0, 1].
        robot: The robot the fault acts on.
        joint: Joint index from 1 or joint name; not needed for a type acting at
            the tool (a payload uses the first joint) or sized by the fraction alone.
        peak_command: Peak ``|τ|`` per joint the trajectory commands, N·m; sizes an
            ``actuator_saturation`` relative to it rather than to the effort limit.

    Returns:
        The value of the type's size key (``size``, ``viscous`` for friction), or
        ``None`` for a type without a size.

    Raises:
        ConfigError: On an unknown type, a fraction outside (0, 1], an unknown
            joint, or a joint without a finite effort limit.
    """
    kind = fault_kind(fault_type)
    if isinstance(fraction, bool) or not (math.isfinite(fraction) and 0.0 < fraction <= 1.0):
        raise ConfigError(f"relative size must be in (0, 1], got {fraction!r}", key="size")
    rule = kind.size
    if rule is None:
        return None
    j = 0 if kind.target == "tool" or not rule.per_joint else _joint(robot, joint)
    if peak_command is not None and rule.relative is size_saturation:
        return (1.0 - fraction) * _peak(peak_command, robot, j)  # (1 - f) τ_peak,j
    return rule.relative(fraction, robot, j)


def sigma_unit(
    fault_type: str,
    robot: Robot,
    joint: int | str | None,
    *,
    sigma_residual: PerJoint,
    sigma_consistency: PerJoint,
    dt: float,
    peak_command: PerJoint | None = None,
) -> float | None:
    """The natural-unit size of one σ of a fault type on a joint (see the module docstring).

    Args:
        fault_type: The fault type or its name.
        robot: The robot.
        joint: Joint index from 1 or name (a payload uses the first joint).
        sigma_residual: ``σ_r`` per joint, N·m.
        sigma_consistency: ``σ_c`` per joint, rad/s.
        dt: Control period, s.
        peak_command: Peak ``|τ|`` per joint, N·m (needed by loss_of_effectiveness).

    Returns:
        The size of ``1 σ`` in the type's unit, or ``None`` for a type without one.

    Raises:
        ConfigError: On an unknown type or joint, or a loss of effectiveness without
            ``peak_command``.
    """
    kind = fault_kind(fault_type)
    name = kind.name
    j = 0 if kind.target == "tool" else _joint(robot, joint)
    sr, sc = float(sigma_residual[j]), float(sigma_consistency[j])
    if name in _TORQUE_TYPES:
        return sr  # σ_r,j
    if name == "collision":
        return sr / _lever(robot, j)  # σ_r,j / d_j
    if name == "payload":
        g = float(np.linalg.norm(robot.model.gravity.linear))
        return sr / (g * _lever(robot, j))  # σ_r,1 / (g d_1)
    if name == "loss_of_effectiveness":
        if peak_command is None:
            raise ConfigError(
                "a loss of effectiveness in σ needs the peak command", key="peak_command"
            )
        return sr / _peak(peak_command, robot, j)  # σ_r,j / τ_peak,j
    if name == "sensor_bias":
        return sc * dt  # σ_c,j dt
    if name == "sensor_noise":
        return sc * dt / math.sqrt(2.0)  # σ_c,j dt / √2
    if name == "sensor_drift":
        return sc  # σ_c,j
    return None


#: Sensor fault types with a size in measurement-noise σ (:func:`noise_unit`).
NOISE_SIZED = ("sensor_bias", "sensor_noise", "sensor_drift")
#: Largest sensor fault, in σ_q of the measurement noise, a campaign makes without a warning.
SENSOR_SANITY_NOISE = 1000.0


def position_noise_sigma(sensors: SensorSpec) -> float:
    """``σ_q = √(σ_n² + δ²/12)``: the position measurement's fault-free σ, rad."""
    step = sensors.resolution
    # white noise plus uniform quantisation of step δ: δ² / 12
    return math.sqrt(sensors.position_noise_std**2 + step * step / 12.0)


def noise_unit(fault_type: str, sensors: SensorSpec) -> float | None:
    """One σ of the measurement noise in a sensor fault type's unit (module docstring).

    Returns:
        ``σ_q`` (rad) for a bias or noise, ``σ_q`` per second for a drift, ``None``
        for a type not in :data:`NOISE_SIZED`.

    Raises:
        ConfigError: When the position sensor is exact (no noise, no encoder step).
    """
    name = str(fault_type)
    if name not in NOISE_SIZED:
        return None
    sigma = position_noise_sigma(sensors)
    if not sigma > 0:
        raise ConfigError(
            "the scenario's position sensor is exact (sensors.position_noise_std = 0 and no "
            "encoder step): sensor fault sizes in noise σ need a noisy sensor; give "
            "faults.sensor_unit = 'grid' or a [faults.by_type] axis in 'natural' units",
            key="faults.sensor_unit",
        )
    return sigma  # rad, or rad/s for a drift (1 σ per second)


def sensor_noise_multiple(fault_type: str, size: float, sensors: SensorSpec) -> float | None:
    """``|size| / σ_q`` of a sensor fault, or ``None`` (not sized in noise, exact sensor)."""
    name = str(fault_type)
    if name not in NOISE_SIZED:
        return None
    sigma = position_noise_sigma(sensors)
    return abs(float(size)) / sigma if sigma > 0 else None


#: Types whose σ is the momentum residual's own: a joint torque, which r follows.
_TORQUE_TYPES = ("actuator_bias", "external_impulse", "external_step", "external_sine")


def _peak(peak_command: PerJoint, robot: Robot, j: int) -> float:
    peak = float(peak_command[j])
    if not (math.isfinite(peak) and peak > 0):
        raise ConfigError(
            f"joint {j + 1} ({robot.joint_names[j]}): the peak command must be > 0 N·m, got {peak}",
            key="peak_command",
        )
    return peak


# -- the shipped rules: (fraction f, robot, joint j from 0) -> value ----------------------------


def size_fraction(f: float, robot: Robot, j: int) -> float:
    """``f`` itself (a lost fraction, a relative gain error)."""
    return float(f)


def size_range(f: float, robot: Robot, j: int) -> float:
    """``f R_j``: rad (an offset, a standard deviation), or rad/s for a drift."""
    lo, hi = float(robot.q_min[j]), float(robot.q_max[j])
    span = hi - lo if math.isfinite(lo) and math.isfinite(hi) else 2.0 * math.pi
    return f * span


def size_torque(f: float, robot: Robot, j: int) -> float:
    """``f τ_j``, N·m."""
    return f * _effort(robot, j)


def size_saturation(f: float, robot: Robot, j: int) -> float:
    """``(1 - f) τ_j``, N·m: the reduced limit."""
    effort = _effort(robot, j)
    if not f < 1.0:
        raise ConfigError(
            "actuator_saturation needs a relative size below 1 (the limit (1 - f) τ must stay > 0)",
            key="size",
        )
    return (1.0 - f) * effort


def size_friction(f: float, robot: Robot, j: int) -> float:
    """``viscous = f τ_j / v_j``, N·m·s/rad."""
    effort = _effort(robot, j)
    v = float(robot.v_max[j])
    if not (math.isfinite(v) and v > 0):
        raise ConfigError(
            f"joint {j + 1} ({robot.joint_names[j]}) has no finite velocity limit ({v})",
            key="joint",
        )
    return f * effort / v


def size_collision(f: float, robot: Robot, j: int) -> float:
    """``F = f τ_j / d_j``, N."""
    effort = _effort(robot, j)
    return f * effort / _lever(robot, j)


def size_payload(f: float, robot: Robot, j: int) -> float:
    """``m = f τ_1 / (g d_1)``, kg (``j`` is 0)."""
    effort = _effort(robot, j)
    d = _lever(robot, j)
    g = float(np.linalg.norm(robot.model.gravity.linear))
    return f * effort / (g * d)


def _effort(robot: Robot, j: int) -> float:
    effort = float(robot.effort_max[j])
    if not (math.isfinite(effort) and effort > 0):
        raise ConfigError(
            f"joint {j + 1} ({robot.joint_names[j]}) of {robot.name!r} has no finite effort "
            f"limit ({effort}); a relative size needs one",
            key="joint",
        )
    return effort


def _lever(robot: Robot, j: int) -> float:
    d = tool_distance(robot, j)
    if not d > 0:
        raise ConfigError(
            f"the tool point lies on joint {j + 1} ({robot.joint_names[j]}); no lever arm",
            key="joint",
        )
    return d


def _joint(robot: Robot, joint: int | str | None) -> int:
    """Joint-space index from 0 of a joint given from 1 or by name."""
    valid = f"valid: 1..{robot.nv} or a joint name ({', '.join(robot.joint_names)})"
    if isinstance(joint, bool) or joint is None:
        raise ConfigError(f"a joint is needed; {valid}", key="joint")
    if isinstance(joint, int):
        if not 1 <= joint <= robot.nv:
            raise ConfigError(
                f"joint {joint} does not exist on {robot.name!r}; {valid}", key="joint"
            )
        return joint - 1
    if joint not in robot.joint_names:
        raise ConfigError(f"joint {joint!r} does not exist on {robot.name!r}; {valid}", key="joint")
    return robot.joint_names.index(joint)


def _joint_id(robot: Robot, j: int) -> int:
    """Pinocchio joint id of the joint-space index ``j``."""
    for jid in range(1, robot.model.njoints):
        if int(robot.model.joints[jid].idx_v) == j:
            return jid
    raise ConfigError(f"no joint at index {j} on {robot.name!r}", key="joint")
