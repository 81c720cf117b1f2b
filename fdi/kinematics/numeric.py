"""Numeric inverse kinematics for any arm: damped least squares through the Pinocchio model.

:func:`ik_dls` solves the position-only problem of a :class:`fdi.robot.Robot`
(``nq == nv``) within its joint limits; :func:`arm_reach` bounds the arm's reach,
which its error message quotes.
"""

from __future__ import annotations

import math
from typing import TYPE_CHECKING

import numpy as np
import pinocchio as pin
from numpy.typing import ArrayLike

from fdi.errors import RobotLoadError, UnreachableTarget
from fdi.kinematics._common import FloatArray, fmt3

if TYPE_CHECKING:
    from fdi.robot import Robot

__all__ = ["arm_reach", "ik_dls"]


def arm_reach(robot: Robot) -> tuple[FloatArray, float]:
    """An upper bound of the arm's reach: the first joint's world origin and the chain length.

    The length is the sum of the distances between successive joint origins at
    ``q = 0`` along the chain carrying the end-effector frame, plus the last
    joint's distance to that frame, m.
    """
    model = robot.model
    data = model.createData()
    pin.framesForwardKinematics(model, data, pin.neutral(model))
    chain = [j for j in model.supports[model.frames[robot.ee_frame_id].parentJoint] if j > 0]
    points = [np.array(data.oMi[j].translation) for j in chain]
    points.append(np.array(data.oMf[robot.ee_frame_id].translation))
    length = float(sum(np.linalg.norm(b - a) for a, b in zip(points[:-1], points[1:], strict=True)))
    return points[0], length


def ik_dls(
    robot: Robot,
    target_xyz: ArrayLike,
    q0: ArrayLike,
    *,
    damping: float = 1e-2,
    tol: float = 1e-10,
    max_iter: int = 200,
    max_step: float = 0.5,
) -> FloatArray:
    """Position-only inverse kinematics by damped least squares, within joint limits.

    Iterates ``e = x* - f(q)``, ``dq = J^T (J J^T + lambda^2 I)^-1 e`` on the three
    linear rows ``J`` of the end-effector Jacobian (LOCAL_WORLD_ALIGNED), scaling
    ``dq`` to at most ``max_step`` and clamping ``q`` to ``[q_min, q_max]``.

    Args:
        robot: The arm (needs ``nq == nv``).
        target_xyz: World target of the end-effector frame, m, shape ``(3,)``.
        q0: Initial joint positions ``(nv,)``, rad (warm start).
        damping: ``lambda``, m; larger is more robust near singularities, slower.
        tol: Residual ``|e|`` at which to stop, m.
        max_iter: Iteration budget.
        max_step: Largest joint step per iteration (Euclidean norm), rad.

    Returns:
        Joint positions ``(nv,)`` with ``|x* - f(q)| <= tol``.

    Raises:
        UnreachableTarget: No convergence: names the target, the residual reached,
            the joints left at a limit and the arm's reach.
    """
    model = robot.model
    if model.nq != model.nv:
        raise RobotLoadError(
            f"ik_dls: robot {robot.name!r} has nq = {model.nq} != nv = {model.nv} "
            "(continuous or spherical joints); only arms with 1-DOF joints are supported"
        )
    target = np.asarray(target_xyz, dtype=float).reshape(3)
    q_min, q_max = np.asarray(robot.q_min, float), np.asarray(robot.q_max, float)
    q = np.clip(np.asarray(q0, dtype=float).reshape(robot.nv).copy(), q_min, q_max)
    damped = (damping * damping) * np.eye(3)  # lambda^2 I
    position, jacobian = robot.end_effector_position, robot.jacobian
    err = target - position(q)
    norm = math.sqrt(err.dot(err))  # |e|
    for _ in range(max_iter):
        if norm <= tol:
            return q
        jac = jacobian(q)[:3]
        # dq = J^T (J J^T + lambda^2 I)^-1 e
        dq = jac.T @ np.linalg.solve(jac @ jac.T + damped, err)
        step = math.sqrt(dq.dot(dq))
        if step > max_step:
            dq *= max_step / step
        # backtrack on the step length until the residual decreases
        for _ in range(12):
            q_new = np.minimum(np.maximum(q + dq, q_min), q_max)  # clamp to the limits
            err_new = target - position(q_new)
            norm_new = math.sqrt(err_new.dot(err_new))
            if norm_new < norm:
                break
            dq *= 0.5
        else:
            break  # stalled: against a limit, or at a local minimum of the residual
        q, err, norm = q_new, err_new, norm_new
    if norm <= tol:
        return q
    base, reach = arm_reach(robot)
    at_limit = [
        robot.joint_names[i]
        for i in range(robot.nv)
        if q[i] <= q_min[i] + 1e-12 or q[i] >= q_max[i] - 1e-12
    ]
    limits = f"; joints at a limit: {', '.join(at_limit)}" if at_limit else ""
    raise UnreachableTarget(
        f"ik_dls: target {fmt3(target)} m not reached by {robot.name!r} (frame "
        f"{robot.ee_frame!r}): residual {norm:.3g} m after at most {max_iter} iterations "
        f"(tol {tol:g} m){limits}; the target is {float(np.linalg.norm(target - base)):.4g} m "
        f"from the first joint at {fmt3(base)}, the arm reaches at most {reach:.4g} m"
    )
