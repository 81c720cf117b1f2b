"""The link frames of a robot as a transform tree, evaluated along a trajectory.

Each URDF joint, moving or fixed, is one edge of the tree: the pose of its
child link in its parent link's frame. Pinocchio keeps the chain as frames
(``BODY`` frames for links, ``JOINT`` / ``FIXED_JOINT`` frames for joints,
each with its ``parentFrame``), so an edge is read as

    ᵖT_c(q) = (⁰T_p(q))⁻¹ · ⁰T_c(q)

from the placements ``⁰T`` of the two links after ``framesForwardKinematics``.
Composing the edges from the root link to any link gives its world pose,
which is what a ``tf`` consumer (Foxglove's 3D panel, ROS 2 tools) does.
"""

from __future__ import annotations

import weakref
from dataclasses import dataclass

import numpy as np
import pinocchio as pin

from fdi.robot import Robot

__all__ = ["FrameEdge", "edge_transforms", "frame_edges"]


@dataclass(frozen=True)
class FrameEdge:
    """One joint of the link tree.

    Attributes:
        parent: Name of the parent link.
        child: Name of the child link.
        joint: Name of the URDF joint between them.
        moving: The joint moves (revolute, prismatic, ...); a fixed joint's
            transform never changes.
        parent_id: Pinocchio frame index of the parent link.
        child_id: Pinocchio frame index of the child link.
    """

    parent: str
    child: str
    joint: str
    moving: bool
    parent_id: int
    child_id: int


def frame_edges(robot: Robot) -> tuple[FrameEdge, ...]:
    """The joints of the robot's link tree, parents before children.

    Pinocchio's own root (``universe``) is left out: the URDF's root link is the
    root of the tree.
    """
    model = robot.model
    edges = []
    for cid, frame in enumerate(model.frames):
        if frame.type != pin.FrameType.BODY:
            continue
        jid = int(frame.parentFrame)
        if jid == 0:  # the root link hangs from the universe
            continue
        joint = model.frames[jid]
        pid = int(joint.parentFrame)
        edges.append(
            FrameEdge(
                parent=str(model.frames[pid].name),
                child=str(frame.name),
                joint=str(joint.name),
                moving=joint.type == pin.FrameType.JOINT,
                parent_id=pid,
                child_id=cid,
            )
        )
    return tuple(edges)


def edge_transforms(
    robot: Robot, q: np.ndarray, edges: tuple[FrameEdge, ...] | None = None
) -> tuple[np.ndarray, np.ndarray]:
    """Each edge's child pose in its parent's frame, at each configuration.

    A moving edge over a one-degree-of-freedom revolute or prismatic joint
    ``j`` with motion subspace ``S = (v, ω)`` is evaluated for every row at
    once, from constant placements:

        ᵖT_c(q) = A · exp(S q_j) · B,   A = (ᵖT_i)⁻¹ · jointPlacement_j,  B = ⁱT_c

    (``ᵖT_i`` the parent link's placement in its joint's frame, ``ⁱT_c`` the
    child link's in joint ``j``'s). A revolute ``exp(S q)`` is the rotation
    ``R(ω, q)`` and the product is linear in ``(sin, cos)``: the quaternion is
    ``sin(q/2) Q_s + cos(q/2) Q_c`` with ``Q_s = a ⊗ (ω, 0) ⊗ b``,
    ``Q_c = a ⊗ b``, and by Rodrigues' formula the translation is
    ``T₀ + cos q T_c + sin q T_s`` with ``T₀ = p_A + R_A ω (ω·p_B)``,
    ``T_c = R_A (p_B − ω (ω·p_B))``, ``T_s = R_A (ω × p_B)``. A prismatic one is
    the translation ``v q``: ``T₀ = p_A + R_A p_B`` plus ``q R_A v``. Other
    joints (spherical, free, planar, continuous) go through Pinocchio's
    forward kinematics row by row.

    Args:
        robot: The robot.
        q: Joint positions ``(n, nq)`` (rad, m).
        edges: The edges (default :func:`frame_edges`).

    Returns:
        ``(translation, rotation)``: translations ``(n, E, 3)`` in m and unit
        quaternions ``(n, E, 4)`` ordered ``x, y, z, w`` (the ROS convention).
    """
    edges = frame_edges(robot) if edges is None else edges
    qs = np.atleast_2d(np.asarray(q, dtype=np.float64))
    n, e = qs.shape[0], len(edges)
    trans = np.empty((n, e, 3))
    quat = np.empty((n, e, 4))
    slow = []
    for k, edge in enumerate(edges):
        c = _cached(robot, edge)
        if c is None:
            slow.append(k)
            continue
        if c.column < 0:  # fixed
            trans[:, k], quat[:, k] = c.t0, c.q_c
        elif c.revolute:
            angle = qs[:, c.column, None]
            half = 0.5 * angle
            quat[:, k] = np.sin(half) * c.q_s + np.cos(half) * c.q_c
            trans[:, k] = c.t0 + np.cos(angle) * c.t_c + np.sin(angle) * c.t_s
        else:
            quat[:, k] = c.q_c
            trans[:, k] = c.t0 + qs[:, c.column, None] * c.t_s
    if slow:
        model, data = robot.model, robot.model.createData()
        for i in range(n):
            pin.framesForwardKinematics(model, data, qs[i])
            for k in slow:
                edge = edges[k]
                # ᵖT_c = (⁰T_p)⁻¹ · ⁰T_c
                rel = data.oMf[edge.parent_id].actInv(data.oMf[edge.child_id])
                trans[i, k] = rel.translation
                quat[i, k] = pin.Quaternion(rel.rotation).coeffs()  # x, y, z, w
    return trans, quat


@dataclass(frozen=True)
class _Coefficients:
    """Constants of one edge's pose as a function of its joint position (see edge_transforms)."""

    column: int  # q column of the joint, -1 for a fixed edge
    revolute: bool
    q_s: np.ndarray
    q_c: np.ndarray
    t0: np.ndarray
    t_c: np.ndarray
    t_s: np.ndarray


_CACHE: weakref.WeakKeyDictionary[Robot, dict[FrameEdge, _Coefficients | None]] = (
    weakref.WeakKeyDictionary()
)


def _cached(robot: Robot, edge: FrameEdge) -> _Coefficients | None:
    per_robot = _CACHE.setdefault(robot, {})
    if edge not in per_robot:
        per_robot[edge] = _coefficients(robot, edge)
    return per_robot[edge]


def _coefficients(robot: Robot, edge: FrameEdge) -> _Coefficients | None:
    model = robot.model
    parent, child = model.frames[edge.parent_id], model.frames[edge.child_id]
    zero = np.zeros(3)
    if not edge.moving:
        if parent.parentJoint != child.parentJoint:
            return None
        rel = parent.placement.actInv(child.placement)
        rq = pin.Quaternion(rel.rotation).coeffs()
        return _Coefficients(-1, False, np.zeros(4), rq, rel.translation.copy(), zero, zero)
    j = int(child.parentJoint)
    joint = model.joints[j]
    if joint.nq != 1 or joint.nv != 1 or int(model.parents[j]) != int(parent.parentJoint):
        return None
    data = model.createData()
    pin.forwardKinematics(model, data, pin.neutral(model))
    s = np.asarray(data.joints[j].S, dtype=np.float64).ravel()
    v, w = s[:3], s[3:]
    if (np.any(v) and np.any(w)) or not np.isclose(np.linalg.norm(v) + np.linalg.norm(w), 1.0):
        return None
    a = parent.placement.actInv(model.jointPlacements[j])
    b = child.placement
    aq, bq = pin.Quaternion(a.rotation).coeffs(), pin.Quaternion(b.rotation).coeffs()
    q_c = _quat_mul(aq, bq)
    if np.any(w):
        q_s = _quat_mul(_quat_mul(aq, np.append(w, 0.0)), bq)
        pb = b.translation
        along = w * (w @ pb)
        return _Coefficients(
            int(joint.idx_q),
            True,
            q_s,
            q_c,
            a.translation + a.rotation @ along,
            a.rotation @ (pb - along),
            a.rotation @ np.cross(w, pb),
        )
    t0 = a.translation + a.rotation @ b.translation
    return _Coefficients(int(joint.idx_q), False, np.zeros(4), q_c, t0, zero, a.rotation @ v)


def _quat_mul(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Hamilton product of two quaternions ordered ``x, y, z, w``."""
    av, aw = a[:3], a[3]
    bv, bw = b[:3], b[3]
    return np.append(aw * bv + bw * av + np.cross(av, bv), aw * bw - av @ bv)
