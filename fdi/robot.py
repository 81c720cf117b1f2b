"""A fixed-base arm over Pinocchio: kinematics and rigid-body dynamics.

:class:`Robot` wraps a ``pin.Model`` and one ``pin.Data``. Every method takes one
state (arrays of shape ``(nv,)``) or a batch (``(B, nv)``) and returns the
matching leading shape. The single-state path is a direct Pinocchio call; hot
loops may also call Pinocchio on :attr:`Robot.model` and :attr:`Robot.data`
themselves, e.g. ``pin.aba(robot.model, robot.data, q, v, tau)``.

Dynamics (all in joint space, SI units)::

    tau = M(q) a + C(q, v) v + g(q)

The names :meth:`Robot.load` accepts and the lookup of frames by name are in
:mod:`fdi._robot_names`.
"""

from __future__ import annotations

import math
import os
from collections.abc import Callable, Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import pinocchio as pin

from fdi._robot_names import EXAMPLE_ARMS, available_robots, default_ee_frame, frame_id, resolve
from fdi._urdf_check import check_urdf
from fdi.errors import RobotLoadError

__all__ = ["JointLimits", "Robot", "available_robots"]

# Forward dynamics in the world convention everywhere, so that one state and a
# batch (Pinocchio's abaInParallel uses it) give bit-identical accelerations.
_WORLD = pin.Convention.WORLD


@dataclass(frozen=True)
class JointLimits:
    """Joint limits in joint-space order (rad or m, rad/s or m/s, N m or N).

    Attributes:
        joint_names: Moving joints.
        q_min: Lower position limits, shape ``(nv,)``.
        q_max: Upper position limits.
        v_max: Velocity limits (absolute value).
        effort_max: Effort limits (absolute value).
    """

    joint_names: tuple[str, ...]
    q_min: np.ndarray
    q_max: np.ndarray
    v_max: np.ndarray
    effort_max: np.ndarray


def _frozen(x: Any) -> np.ndarray:
    arr = np.array(x, dtype=np.float64)  # a copy the caller cannot change
    arr.flags.writeable = False
    return arr


def _build_with_angles(path: Path, continuous: tuple[str, ...]) -> pin.Model:
    """The model of a URDF whose continuous joints take their angle as coordinate.

    Pinocchio models a continuous joint by ``(cos θ, sin θ)`` (nq = 2, nv = 1);
    its dynamics in θ are those of a revolute joint about the same axis without
    position limits, which is what the joint becomes here: the URDF is read with
    each continuous joint as ``revolute`` (placeholder range) and its position
    limits set to ±inf afterwards. Scenarios, logs and every array then hold θ
    (rad), and nq == nv.
    """
    from lxml import etree

    root = etree.parse(str(path)).getroot()
    for el in root.findall("joint"):  # not the <joint> of a <transmission>
        if el.get("name") in continuous:
            el.set("type", "revolute")
            limit = el.find("limit")
            limit.set("lower", "-1e9")
            limit.set("upper", "1e9")
    model = pin.buildModelFromXML(etree.tostring(root, encoding="unicode"))
    for name in continuous:
        j = model.getJointId(name)
        iq = model.joints[j].idx_q
        model.lowerPositionLimit[iq] = -np.inf
        model.upperPositionLimit[iq] = np.inf
    return model


def _checked_locks(
    model: pin.Model, locked: dict[str, float], path: Path
) -> dict[str, float | None]:
    """The joints to lock, each a moving joint of ``model`` held within its limits."""
    moving = [str(n) for n in list(model.names)[1:]]
    for joint, value in locked.items():
        if joint not in moving:
            raise RobotLoadError(
                f"{path}: cannot lock joint {joint!r}: it is not a moving joint; "
                f"moving joints: {', '.join(moving)}"
            )
        j = model.joints[model.getJointId(joint)]
        if j.nq != 1:
            raise RobotLoadError(f"{path}: cannot lock joint {joint!r}: it is not one-dimensional")
        lo, hi = model.lowerPositionLimit[j.idx_q], model.upperPositionLimit[j.idx_q]
        if not lo <= value <= hi:
            raise RobotLoadError(
                f"{path}: joint {joint!r} locked at {value:g}, outside its limits [{lo:g}, {hi:g}]"
            )
    return {j: float(v) for j, v in locked.items()}


class Robot:
    """A fixed-base arm with revolute, continuous and prismatic joints (so nq == nv).

    Build with :meth:`load`, or from an existing ``pin.Model`` (which is copied).

    Attributes:
        name: Robot name.
        urdf_path: File the model came from (``None`` for a model built in code).
        model: The Pinocchio model (with any payload added).
        data: The Pinocchio data used by every method (not thread-safe).
        nq: Configuration size (== nv).
        nv: Number of moving joints.
        joint_names: Moving joints in joint-space order.
        q_min: Lower position limits (rad or m), read-only ``(nv,)``.
        q_max: Upper position limits.
        v_max: Velocity limits (rad/s or m/s).
        effort_max: Effort limits (N m or N).
        ee_frame: End-effector frame name.
        ee_frame_id: Its Pinocchio frame id.
        payload_kg: Point mass added at the end-effector frame (kg).
    """

    def __init__(
        self,
        model: pin.Model,
        *,
        ee_frame: str,
        name: str | None = None,
        urdf_path: str | os.PathLike[str] | None = None,
        payload_kg: float = 0.0,
    ) -> None:
        source = os.fspath(urdf_path) if urdf_path is not None else f"model {model.name!r}"
        if model.nv == 0:
            raise RobotLoadError(f"{source}: the model has no movable joint")
        if model.nq != model.nv:
            raise RobotLoadError(
                f"{source}: nq = {model.nq} != nv = {model.nv}; only revolute, continuous "
                "(as an angle: Robot.load), prismatic and fixed joints are supported"
            )
        if not (math.isfinite(payload_kg) and payload_kg >= 0.0):
            raise RobotLoadError(
                f"{source}: payload_kg must be a finite mass >= 0, got {payload_kg}"
            )
        model = pin.Model(model)  # copy: the payload edit must not reach the caller's model
        fid = frame_id(model, ee_frame, source)
        if payload_kg > 0.0:
            # Point mass at the frame origin, expressed in the parent joint's frame:
            # I_joint += X_frame * Inertia(m, c = 0, I_c = 0)
            frame = model.frames[fid]
            point = pin.Inertia(float(payload_kg), np.zeros(3), np.zeros((3, 3)))
            body = model.inertias[frame.parentJoint]
            model.inertias[frame.parentJoint] = body + frame.placement.act(point)
        self.name = name if name is not None else str(model.name)
        self.urdf_path = Path(urdf_path) if urdf_path is not None else None
        self.model = model
        self.data = model.createData()
        self.nq = int(model.nq)
        self.nv = int(model.nv)
        self.joint_names = tuple(str(n) for n in list(model.names)[1:])
        self.q_min = _frozen(model.lowerPositionLimit)
        self.q_max = _frozen(model.upperPositionLimit)
        self.v_max = _frozen(model.velocityLimit)
        self.effort_max = _frozen(model.effortLimit)
        self.ee_frame = ee_frame
        self.ee_frame_id = fid
        self.payload_kg = float(payload_kg)
        self._lower = np.tril_indices(self.nv, -1)
        self._fill_lower = False  # set by _check_mass_matrix if crba leaves the lower triangle
        self._pool: pin.ModelPool | None = None  # for the batched kernels, made on first use
        self._check_mass_matrix(source)

    @classmethod
    def load(
        cls,
        name_or_path: str | os.PathLike[str],
        *,
        payload_kg: float = 0.0,
        ee_frame: str | None = None,
        locked: Mapping[str, float] | None = None,
    ) -> Robot:
        """Load a robot by name (see :func:`available_robots`) or from a ``.urdf`` path.

        The file is checked first (:func:`fdi._urdf_check.check_urdf`); no mesh is read.

        Args:
            name_or_path: A shipped name (``"arm2dof"``), an example-robot-data arm
                (``"ur5"``, ``"panda"``, ...) or a path to a URDF file.
            payload_kg: Point mass (kg) added at the end-effector frame.
            ee_frame: End-effector frame; default ``tool0`` for the shipped and UR
                arms, the arm's flange for the other named arms, else ``tool0``
                if present or the last link of the deepest joint.
            locked: Joints to hold fixed, name -> position (rad or m): they leave
                the model (``pin.buildReducedModel``), their links' masses move
                with the joints before them. A named arm's gripper joints are
                always locked, at their neutral position unless given here.

        Returns:
            The robot.

        Raises:
            RobotLoadError: Unknown name, missing or invalid file, unknown frame,
                a locked joint that is not a moving joint or is held outside its
                limits, or a model whose mass matrix is not positive definite.
        """
        known, path = resolve(name_or_path)
        summary = check_urdf(path)
        try:
            if summary.continuous_joints:
                model = _build_with_angles(path, summary.continuous_joints)
            else:
                model = pin.buildModelFromUrdf(str(path))
        except (RuntimeError, ValueError) as e:
            raise RobotLoadError(f"{path}: Pinocchio cannot build the model: {e}") from e
        arm = EXAMPLE_ARMS.get(known or "")
        held: dict[str, float | None] = dict.fromkeys(arm.locked if arm is not None else ())
        held.update(_checked_locks(model, dict(locked or {}), path))
        if held:
            q0 = pin.neutral(model)
            for joint, value in held.items():
                if value is not None:
                    q0[model.joints[model.getJointId(joint)].idx_q] = value
            ids = [int(model.getJointId(j)) for j in held]
            model = pin.buildReducedModel(model, ids, q0)
        if ee_frame is None:
            ee_frame = arm.ee_frame if arm is not None else default_ee_frame(model)
        return cls(
            model,
            ee_frame=ee_frame,
            name=known or summary.robot_name,
            urdf_path=path,
            payload_kg=payload_kg,
        )

    def _check_mass_matrix(self, source: str) -> None:
        """M(q) must be positive definite at q = 0 (clipped) and three seeded random q."""
        rng = np.random.default_rng(0)
        lo = np.where(np.isfinite(self.q_min), self.q_min, -np.pi)
        hi = np.where(np.isfinite(self.q_max), self.q_max, np.pi)
        for q in [np.clip(np.zeros(self.nv), lo, hi), *rng.uniform(lo, hi, (3, self.nv))]:
            m_raw = pin.crba(self.model, self.data, q)
            if not np.array_equal(m_raw, m_raw.T):
                self._fill_lower = True
            mass = self._mass1(q)
            eigval, eigvec = np.linalg.eigh(mass)
            if not eigval[0] > 1e-12 * max(1.0, float(eigval[-1])):
                j = int(np.argmax(np.abs(eigvec[:, 0])))
                link = next(
                    f.name
                    for f in self.model.frames
                    if f.parentJoint == j + 1 and f.type == pin.FrameType.BODY
                )
                raise RobotLoadError(
                    f"{source}: the mass matrix is not positive definite at q = {q.tolist()} "
                    f"(smallest eigenvalue {eigval[0]:.3g}); joint {self.joint_names[j]!r} moves "
                    f"link {link!r}, which has no inertia about the joint axis; give it a mass "
                    "away from the axis or a positive inertia"
                )

    def __getstate__(self) -> dict[str, Any]:
        # The batched kernels' model pool cannot be pickled; it is rebuilt on first use.
        state = self.__dict__.copy()
        state["_pool"] = None
        return state

    def __repr__(self) -> str:
        return (
            f"Robot(name={self.name!r}, nv={self.nv}, ee_frame={self.ee_frame!r}, "
            f"payload_kg={self.payload_kg}, urdf_path={os.fspath(self.urdf_path or '')!r})"
        )

    @property
    def limits(self) -> JointLimits:
        """Joint limits as one record."""
        return JointLimits(self.joint_names, self.q_min, self.q_max, self.v_max, self.effort_max)

    # -- kernels: one state, float arrays of the right size ---------------------------------

    def _mass1(self, q: np.ndarray) -> np.ndarray:
        mass = pin.crba(self.model, self.data, q)
        if self._fill_lower:  # crba fills the upper triangle only: M = M^T
            mass[self._lower] = mass.T[self._lower]
        return mass

    def _ee1(self, q: np.ndarray) -> np.ndarray:
        pin.forwardKinematics(self.model, self.data, q)
        return pin.updateFramePlacement(self.model, self.data, self.ee_frame_id).translation.copy()

    def _jac1(self, q: np.ndarray) -> np.ndarray:
        # J = [v; w] of the frame, world-aligned axes at the frame origin
        return pin.computeFrameJacobian(
            self.model, self.data, q, self.ee_frame_id, pin.LOCAL_WORLD_ALIGNED
        )

    def _rnea1(self, q: np.ndarray, v: np.ndarray, a: np.ndarray) -> np.ndarray:
        return pin.rnea(self.model, self.data, q, v, a)

    def _aba1(self, q: np.ndarray, v: np.ndarray, tau: np.ndarray) -> np.ndarray:
        return pin.aba(self.model, self.data, q, v, tau, _WORLD)

    def _coriolis1(self, q: np.ndarray, v: np.ndarray) -> np.ndarray:
        return pin.computeCoriolisMatrix(self.model, self.data, q, v)

    def _gravity1(self, q: np.ndarray) -> np.ndarray:
        return pin.computeGeneralizedGravity(self.model, self.data, q)

    def _call(
        self, method: str, kernel: Callable[..., np.ndarray], out: tuple[int, ...], *arrays: Any
    ) -> np.ndarray:
        """Run ``kernel`` on one state or on each row of a batch, after converting the inputs."""
        xs = [np.asarray(x, dtype=np.float64) for x in arrays]
        if xs[0].ndim == 1:
            try:
                return kernel(*xs)
            except (ValueError, TypeError) as e:
                raise self._shape_error(method, xs) from e
        if any(x.shape != xs[0].shape for x in xs) or xs[0].ndim != 2 or xs[0].shape[1] != self.nv:
            raise self._shape_error(method, xs)
        res = np.empty((xs[0].shape[0], *out))
        for i in range(xs[0].shape[0]):
            res[i] = kernel(*(x[i] for x in xs))
        return res

    def _batch(
        self,
        parallel: Callable[..., None],
        single: Callable[..., np.ndarray],
        *arrays: Any,
    ) -> np.ndarray | None:
        """Run a Pinocchio ``*InParallel`` kernel on a ``(B, nv)`` batch in one call.

        The kernels take column-major ``(nv, B)`` matrices, which is the transpose
        view of a C-contiguous ``(B, nv)`` array, so nothing is copied. A batch of
        one goes through the single-state kernel, which is cheaper to call and
        gives the same numbers. Returns ``None`` when the inputs are not such
        float arrays (the caller falls back to the row loop, which converts and
        explains).
        """
        first = arrays[0]
        shape = getattr(first, "shape", None)
        if shape is None or len(shape) != 2 or shape[1] != self.nv:
            return None
        if shape[0] == 1:
            try:
                return single(*[x[0] for x in arrays])[None, :]
            except (TypeError, ValueError, IndexError):
                return None
        for x in arrays:
            if not (
                type(x) is np.ndarray
                and x.dtype == np.float64
                and x.shape == shape
                and x.flags.c_contiguous
            ):
                return None
        if self._pool is None:
            self._pool = pin.ModelPool(self.model, 1)
        res = np.empty(shape)
        parallel(1, self._pool, *[x.T for x in arrays], res.T)
        return res

    def _shape_error(self, method: str, xs: list[np.ndarray]) -> ValueError:
        return ValueError(
            f"Robot {self.name!r}: {method} takes arrays of shape ({self.nv},) or "
            f"(B, {self.nv}), all alike; got shapes {[x.shape for x in xs]}"
        )

    # -- public API ----------------------------------------------------------------------------
    # Each method first tries the direct call (one float ndarray state, no conversion); anything
    # else (batches, lists, wrong sizes) goes through _call, which converts, loops or explains.

    def end_effector_position(self, q: Any) -> np.ndarray:
        """World position (m) of the end-effector frame: (3,) or (B, 3)."""
        try:
            if q.ndim == 1:
                return self._ee1(q)
        except (AttributeError, TypeError, ValueError):
            pass
        return self._call("end_effector_position", self._ee1, (3,), q)

    def jacobian(self, q: Any) -> np.ndarray:
        """End-effector Jacobian (LOCAL_WORLD_ALIGNED, linear rows first): (6, nv) or (B, 6, nv)."""
        try:
            if q.ndim == 1:
                return self._jac1(q)
        except (AttributeError, TypeError, ValueError):
            pass
        return self._call("jacobian", self._jac1, (6, self.nv), q)

    def inverse_dynamics(self, q: Any, v: Any, a: Any) -> np.ndarray:
        """Joint efforts tau = M(q) a + C(q, v) v + g(q) (RNEA): (nv,) or (B, nv)."""
        try:
            if q.ndim == 1:
                return pin.rnea(self.model, self.data, q, v, a)
        except (AttributeError, TypeError, ValueError):
            pass
        res = self._batch(pin.rneaInParallel, self._rnea1, q, v, a)
        if res is not None:
            return res
        return self._call("inverse_dynamics", self._rnea1, (self.nv,), q, v, a)

    def forward_dynamics(self, q: Any, v: Any, tau: Any) -> np.ndarray:
        """Joint accelerations a = M(q)^-1 (tau - C(q, v) v - g(q)) (ABA): (nv,) or (B, nv)."""
        try:
            if q.ndim == 1:
                return pin.aba(self.model, self.data, q, v, tau, _WORLD)
        except (AttributeError, TypeError, ValueError):
            pass
        res = self._batch(pin.abaInParallel, self._aba1, q, v, tau)
        if res is not None:
            return res
        return self._call("forward_dynamics", self._aba1, (self.nv,), q, v, tau)

    def mass_matrix(self, q: Any) -> np.ndarray:
        """Joint-space inertia M(q), symmetric (CRBA): (nv, nv) or (B, nv, nv)."""
        try:
            if q.ndim == 1:
                return self._mass1(q)
        except (AttributeError, TypeError, ValueError):
            pass
        return self._call("mass_matrix", self._mass1, (self.nv, self.nv), q)

    def coriolis(self, q: Any, v: Any) -> np.ndarray:
        """Coriolis and centrifugal matrix C(q, v) (N m s): (nv, nv) or (B, nv, nv).

        It satisfies C(q, v) v = rnea(q, v, 0) - g(q), and dM/dt = C + C^T.
        """
        try:
            if q.ndim == 1:
                return pin.computeCoriolisMatrix(self.model, self.data, q, v)
        except (AttributeError, TypeError, ValueError):
            pass
        return self._call("coriolis", self._coriolis1, (self.nv, self.nv), q, v)

    def gravity(self, q: Any) -> np.ndarray:
        """Generalised gravity g(q) (N m or N): (nv,) or (B, nv)."""
        try:
            if q.ndim == 1:
                return pin.computeGeneralizedGravity(self.model, self.data, q)
        except (AttributeError, TypeError, ValueError):
            pass
        if getattr(q, "ndim", 0) == 2:
            if q.shape[0] == 1 and type(q) is np.ndarray and q.dtype == np.float64:
                return self._gravity1(q[0])[None, :]
            # g(q) = rnea(q, 0, 0)
            zeros = np.zeros(q.shape)
            res = self._batch(pin.rneaInParallel, self._rnea1, q, zeros, zeros)
            if res is not None:
                return res
        return self._call("gravity", self._gravity1, (self.nv,), q)
