"""Inverse and forward kinematics: the analytic planar 2R and a numeric solver for any arm.

- :mod:`fdi.kinematics.planar2r`: the closed-form planar 2R (:func:`fk_2r`,
  :func:`ik_2r`, :func:`jacobian_2r`, :func:`joint_rates_2r`, the branch
  :class:`Elbow`) and :class:`Planar2R`, which places it in the world from a robot's model.
- :mod:`fdi.kinematics.numeric`: :func:`ik_dls`, position-only damped least squares
  through the Pinocchio model of any arm, and :func:`arm_reach`.
"""

from __future__ import annotations

from fdi.kinematics.numeric import arm_reach, ik_dls
from fdi.kinematics.planar2r import Elbow, Planar2R, fk_2r, ik_2r, jacobian_2r, joint_rates_2r

__all__ = [
    "Elbow",
    "Planar2R",
    "arm_reach",
    "fk_2r",
    "ik_2r",
    "ik_dls",
    "jacobian_2r",
    "joint_rates_2r",
]
