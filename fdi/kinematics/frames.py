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
    model, data = robot.model, robot.model.createData()
    n, e = qs.shape[0], len(edges)
    trans = np.empty((n, e, 3))
    quat = np.empty((n, e, 4))
    for i in range(n):
        pin.framesForwardKinematics(model, data, qs[i])
        for k, edge in enumerate(edges):
            # ᵖT_c = (⁰T_p)⁻¹ · ⁰T_c
            rel = data.oMf[edge.parent_id].actInv(data.oMf[edge.child_id])
            trans[i, k] = rel.translation
            quat[i, k] = pin.Quaternion(rel.rotation).coeffs()  # x, y, z, w
    return trans, quat
