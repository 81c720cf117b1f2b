"""Re-basing the diagnosis on an isolated persistent fault, so that it keeps watching.

Once a persistent fault is detected and isolated, the residual stays away from 0
for as long as it lasts and every detector stays in alarm: the diagnosis is blind
to any later fault. With ``[diagnosis.rebase] enabled = true`` the diagnosis
estimates the fault ``delay`` seconds after its detection, from the momentum
residual since then, takes it into its model, and restarts its detectors on the
new residual (:class:`RebaseEvent`, the run log's ``rebase`` event):

- an actuator or external fault on joint ``j`` (a constant torque): ``b_j`` =
  the mean residual of joint ``j`` over the second half of the window;
- a payload (model change on no single joint): the tool mass ``dm`` fitted by
  :func:`fdi.isolate.signatures.payload_fit` on the window, ``r_k ≈ dm phi_k`` with
  ``phi_k = J_p(q_{k-1})^T (g0 - a_k)`` and the tool's acceleration over the step
  ``a_k = (J_p(q_k) v_k - J_p(q_{k-1}) v_{k-1}) / dt`` (``J_p qdd + Jdot_p v``: the
  point mass's gravity and inertia torque at the observer's one-step acceleration),
  and per joint the mass that joint's torque sensing sees, ``dm_j``
  (:meth:`Rebaser.joint_masses`: a motor current reads ``1 + e_j`` times the torque);
- a friction change on joint ``j`` (the isolator's velocity-correlated one-joint
  class, ``model_change`` on ``j``; or an actuator or external torque whose window
  the friction form explains, :func:`friction_fit`): the plant's friction form
  (:func:`fdi.faults.friction_torque`), viscous ``b_v`` and Coulomb ``b_c``,
  ``r_j,k ≈ α (1 - K dt)^k - F[b_v v_j + b_c tanh(v_j / ε)]_k``: a constant torque
  would leave ``-b_v (v_j - v̄_j)`` in the residual as the motion goes on;

each on the residual less its median over the ``0.2 s`` before the detection (the
healthy reference the isolator takes: the model's own error at that pose is not
taken for the fault).

The model's missing torque, per joint ``j``, ``c_k,j = b_j + dm_j (J_p(q_{k-1})^T
(g0 - a_f,k))_j - (b_v,j v_j,k-1 + b_c,j tanh(v_j,k-1 / ε))``
(accumulated over successive re-bases) takes the tool's acceleration low-passed,
``a_f,k = a_f,k-1 + β (a_k - a_f,k-1)`` (:data:`ACCELERATION_FILTER`: the one-step
acceleration of noisy velocities would add ``dm J_p^T J_p`` times their difference
quotient to the residual, as much noise as the arm's own inertia gives it), is
filtered as the momentum observer filters its input and taken off the residual::

    c_f,k = c_f,k-1 + K dt (c_k - c_f,k-1) ,   c_f = r at the re-base     r <- r - c_f

which is what the observer gives on a model that includes the fault (the
observer is linear in its input); starting ``c_f`` at the residual itself leaves
no transient, so the detectors restart at once.

A payload changes again: put down (released) or swapped for another. On a row
carrying an estimated payload ``m`` > 0, the isolator (which names a payload only
for a mass added, ``dm > 0``) sees a release as an upward tool force. Its payload
fit on the window, ``dm`` (:func:`~fdi.isolate.signatures.payload_fit`, relative fit
residual ``rho_m``), decides (:meth:`Rebaser.payload_change`): with ``-(1 +``
:data:`RELEASE_MARGIN` ``) m <= dm < 0`` and ``rho_m <= fit_tolerance`` (the
isolator's), and the payload fitting about as well as a constant tool force
(``rho_m <= rho_f +`` :data:`FIT_SLACK`) or that force within ``payload_angle`` of
``-g0``, the
isolation is a payload change at the tool (class ``model_change``, joint 0,
confidence ``1 - rho_m / fit_tolerance``), and the re-base estimates ``dm`` on the
residual since its detection, as for the first payload: the model then carries
``m + dm``, the payload fitted again on the new residual, or none when ``|m + dm|
<=`` :data:`RELEASE_WHOLE` ``m`` (the whole payload put down: the two estimates'
errors would otherwise add up to a remainder the model carries on). The same test takes
a pick-up (``dm > 0``, on any row) that the isolator named a torque on one joint for
the payload (:meth:`Rebaser.decide`): a constant torque re-based on one joint would
leave the payload's torque on the others in alarm. The blind time is the
scoring's ``blind_s`` (:mod:`fdi.analysis.scoring`): the time in alarm from a
fault's onset to its re-base.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Generator, Sequence
from dataclasses import dataclass
from typing import NamedTuple

import numpy as np

from fdi._fields import validated
from fdi.errors import ConfigError
from fdi.faults.spec import FRICTION_EPSILON, FaultClass
from fdi.isolate.confidence import margin
from fdi.isolate.isolator import Isolation, IsolatorConfig, run_out
from fdi.isolate.persistence import PERSISTENCE, persists, tail_length
from fdi.isolate.signatures import observer_filter, payload_fit, regress
from fdi.records import Event, joint_name
from fdi.robot import Robot

__all__ = [
    "ACCELERATION_FILTER",
    "DECIDE_STAGES",
    "FIT_SLACK",
    "FRICTION_MIN_SPEED",
    "FRICTION_Z",
    "JOINT_SHARE",
    "JOINT_SPREAD",
    "PERSISTENCE",
    "RELEASE_MARGIN",
    "RELEASE_WHOLE",
    "RebaseDecision",
    "RebaseEvent",
    "RebaseSpec",
    "Rebaser",
    "friction_fit",
]

#: ``β`` of the tool acceleration's low-pass in the payload's torque (time constant
#: ``dt / β`` = 50 ms at 1 kHz: the lag costs ``dm |J_p| 0.05 s`` times the jerk).
ACCELERATION_FILTER = 0.02
#: A payload change of a row carrying ``m`` kg releases at most ``(1 + margin) m``: the
#: fit's error on a 0.2 s window at one pose (the estimate of ``m`` has one too).
RELEASE_MARGIN = 0.5
#: A release of ``m`` within this fraction of ``m`` is the whole payload put down: the
#: model then carries none (its own estimates' errors, a few %, do not add up).
RELEASE_WHOLE = 0.25
#: Parts of :meth:`Rebaser.decide_stages`, at most.
DECIDE_STAGES = 4
#: How much worse than a constant tool force (relative fit residual) a payload change may
#: fit: on a planar arm a force at the tool fits any residual of two joints, the tool's
#: inertia included.
FIT_SLACK = 0.1
#: How far (noise standard deviations of the filtered residual, over the window's
#: ``n K dt / 2`` independent samples) the friction form must explain a one-joint
#: torque's window better than a constant for the re-base to take it as friction:
#: twice the isolator's ``z_variation`` (3), so that a constant bias, whose window the
#: two extra terms fit to the noise, stays a constant.
FRICTION_Z = 6.0
#: The joint's largest speed in the window below which a friction change is not
#: fitted, rad/s (``10 ε``, :data:`fdi.faults.spec.FRICTION_EPSILON`): near rest the
#: velocity terms are the noise's and their coefficients unbounded.
FRICTION_MIN_SPEED = 10.0 * FRICTION_EPSILON
#: How far a joint's payload (:meth:`Rebaser.joint_masses`) may lie from the common fit,
#: as a fraction of it: 10 times the shipped torque-constant error's 2 % 1σ
#: (``[sensors.torque] gain_error``, docs/sensing.md), the rest the window's noise.
JOINT_SPREAD = 0.2
#: A joint whose payload torque (RMS of ``phi_j`` over the window) is below this share of
#: the largest joint's takes the common fit: its own is the noise's.
JOINT_SHARE = 0.1


@validated
@dataclass(frozen=True)
class RebaseSpec:
    """``[diagnosis.rebase]``: re-base on an isolated persistent fault (off by default).

    Attributes:
        enabled: Re-base after an actuator, external (one joint) or payload isolation.
        delay: Time from the detection to the re-base, s: the fault is estimated on
            the residual since the detection; > the diagnosis's ``isolation_delay``.
    """

    enabled: bool = False
    delay: float = 0.2

    def __post_init__(self) -> None:
        if not isinstance(self.enabled, bool):
            raise ConfigError(f"must be true or false, got {self.enabled!r}", key="enabled")
        if not (isinstance(self.delay, int | float) and math.isfinite(self.delay)):
            raise ConfigError(
                f"must be a finite number of seconds, got {self.delay!r}", key="delay"
            )
        if self.delay <= 0:
            raise ConfigError(f"must be > 0 s, got {self.delay}", key="delay")


class RebaseDecision(NamedTuple):
    """What a row re-bases on (:meth:`Rebaser.decide`).

    Attributes:
        fault_class: The class re-based on.
        joint: Its joint from 1 (0: a payload at the tool).
        size: A torque (N·m), a payload (kg), or a friction's viscous coefficient
            ``b_v`` (N·m·s/rad, ``coulomb`` set).
        coulomb: A friction's Coulomb torque ``b_c``, N·m; ``None`` for the others.
        joint_kg: A payload as each joint's torque sensing sees it
            (:meth:`Rebaser.joint_masses`), kg per joint; ``None``: ``size`` on every joint.
    """

    fault_class: FaultClass
    joint: int
    size: float
    coulomb: float | None = None
    joint_kg: tuple[float, ...] | None = None

    @property
    def unit(self) -> str:
        """``"N·m"``, ``"kg"`` or ``"N·m·s/rad"`` (a friction's viscous coefficient)."""
        if self.coulomb is not None:
            return "N·m·s/rad"
        return "N·m" if self.joint > 0 else "kg"


def friction_fit(
    v: np.ndarray, r: np.ndarray, kdt: float, epsilon: float = FRICTION_EPSILON
) -> tuple[float, float, float, np.ndarray]:
    """A friction change fitted on one joint's window: ``b_v``, ``b_c``, ``rho``, its residual.

    The momentum residual of a torque ``tau_f = -(b_v v + b_c tanh(v / ε))`` (the
    plant's friction form, :func:`fdi.faults.friction_torque`) from a window's start,
    where it stood at ``α``::

        r_k ≈ α (1 - K dt)^k - b_v F[v]_k - b_c F[tanh(v / ε)]_k

    (``F``: :func:`~fdi.isolate.signatures.observer_filter`), least squares.

    Args:
        v: The joint's measured velocity over the window ``(n,)``, rad/s.
        r: Its residual (less the healthy reference) ``(n,)``, N·m.
        kdt: The momentum observer's ``K dt``.
        epsilon: The Coulomb term's smoothing velocity, rad/s.

    Returns:
        ``b_v`` (N·m·s/rad), ``b_c`` (N·m), the relative fit residual ``|r - X c| / |r|``,
        and the fitted friction's residual ``-F[b_v v + b_c tanh(v / ε)]`` ``(n,)``, N·m.
    """
    n = r.shape[0]
    decay = (1.0 - kdt) ** np.arange(n)
    fv = observer_filter(v, kdt)
    fc = observer_filter(np.tanh(v / epsilon), kdt)
    coef, rho = regress([decay, -fv, -fc], r)
    b_v, b_c = float(coef[1]), float(coef[2])
    return b_v, b_c, rho, -(b_v * fv + b_c * fc)


@dataclass(frozen=True)
class RebaseEvent:
    """The diagnosis taking an estimated fault into its model.

    Attributes:
        time: When the detectors restart on the new residual, s.
        detection_time: The detection of the fault, s.
        joint: The fault's joint from 1 (0: a payload).
        fault_class: The isolated class.
        estimate: The fault's estimate: the torque (N·m), the payload (kg), or a
            friction's viscous coefficient (N·m·s/rad).
        unit: ``"N·m"``, ``"kg"`` or ``"N·m·s/rad"``.
        coulomb: A friction's Coulomb torque, N·m (``None``: not a friction).
    """

    time: float
    detection_time: float
    joint: int
    fault_class: FaultClass
    estimate: float
    unit: str
    coulomb: float | None = None

    def to_event(self, joint_names: Sequence[str]) -> Event:
        """The run log's ``rebase`` event (``joint_names``: the robot's, in order)."""
        joint = joint_name(joint_names, self.joint)
        where = f"joint {joint}" if joint is not None else "the tool"
        if self.coulomb is not None:
            what = (
                f"friction change (viscous {self.estimate:.4g} {self.unit}, Coulomb "
                f"{self.coulomb:.4g} N·m)"
            )
        else:
            kind = "payload" if self.unit == "kg" else f"{self.fault_class.value} torque"
            what = f"{kind} of {self.estimate:.4g} {self.unit}"
        return Event(
            self.time,
            "rebase",
            joint,
            self.estimate,
            f"re-based on a {what} at {where} (detection at {self.detection_time:.3f} s); "
            "the detectors watch the new residual",
        )


class Rebaser:
    """The re-based part of a batch's model, and the correction of its residual.

    Args:
        model: The model the observers run on.
        dt: Control period, s.
        kdt: The momentum observer's ``K dt``.
        batch: Rows.
    """

    def __init__(self, model: Robot, *, dt: float, kdt: float, batch: int) -> None:
        nv = model.nv
        self._robot, self.dt, self._kdt = model, dt, kdt
        self._g0 = np.array(model.model.gravity.linear, dtype=np.float64)
        self.offset = np.zeros((batch, nv))  # b, N·m
        self.payload = np.zeros(batch)  # dm, kg
        self.payload_joint = np.zeros((batch, nv))  # dm_j, kg: as joint j's sensing sees it
        self.viscous = np.zeros((batch, nv))  # b_v, N·m·s/rad
        self.coulomb = np.zeros((batch, nv))  # b_c, N·m
        self._c_f = np.zeros((batch, nv))
        self._active = np.zeros(batch, dtype=bool)
        self._every = self._any_payload = False  # every row active; a payload on any
        self._any_friction = False
        self._target = np.zeros((batch, nv))
        # per row, J_p at the last step's q (3, nv), for the next step's tool acceleration
        self._jac: dict[int, np.ndarray] = {}
        self._acc_f = np.zeros((batch, 3))  # a_f, m/s²
        #: Where the tool Jacobians of a window come from: ``model.jacobian``, or a cache
        #: of the same values (:class:`fdi.monitor.jacobians.JacobianCache`).
        self.jacobian: Callable[[np.ndarray], np.ndarray] = model.jacobian

    @property
    def any(self) -> bool:
        """Whether any row has been re-based."""
        return bool(self._active.any())

    def payload_change(
        self, row: int, iso: Isolation, config: IsolatorConfig | None = None
    ) -> Isolation:
        """``iso``, or a payload change at the tool when row ``row``'s payload was released.

        See the module docstring: on a row carrying ``m`` > 0 kg, an isolation whose
        payload fit gives ``-(1 + RELEASE_MARGIN) m <= dm < 0`` within the isolator's
        ``fit_tolerance`` (and better than, or along ``-g0`` with, a tool force).
        """
        carried = float(self.payload[row])
        feats = iso.features
        needed = ("payload_kg", "payload_fit_residual", "force_fit_residual")
        if (
            carried <= 0.0
            or iso.fault_class is FaultClass.SENSOR
            or not all(k in feats for k in needed)
        ):
            return iso
        cfg = config if config is not None else IsolatorConfig()
        dm, rho_m, rho_f = (float(feats[k]) for k in needed)
        angle = float(feats.get("force_angle_to_gravity", 0.0))
        released = -(1.0 + RELEASE_MARGIN) * carried <= dm < 0.0
        # as good as a tool force (within FIT_SLACK), or that force upwards: along -g0
        along = rho_m <= rho_f + FIT_SLACK or angle >= math.pi - cfg.payload_angle
        if not (released and rho_m <= cfg.fit_tolerance and along):
            return iso
        confidence = 1.0 - rho_m / cfg.fit_tolerance
        scores = {c: 0.0 for c in FaultClass}
        scores[FaultClass.MODEL_CHANGE] = confidence
        rest = (1.0 - confidence) / (len(scores) - 1)
        scores.update({c: rest for c in FaultClass if c is not FaultClass.MODEL_CHANGE})
        why = (
            f"residual fits a payload change of {dm:.2f} kg on the {carried:.3g} kg carried "
            f"(fit residual {rho_m:.2f}): the payload released"
        )
        gap = margin(scores, FaultClass.MODEL_CHANGE)  # its lead over the nearest rival
        low = gap < cfg.min_margin
        return Isolation(0, FaultClass.MODEL_CHANGE, confidence, scores, why, dict(feats), gap, low)

    def decide(
        self,
        row: int,
        fault_class: FaultClass,
        joint: int,
        q: np.ndarray,
        v: np.ndarray,
        residual: np.ndarray,
        before: np.ndarray | None = None,
    ) -> RebaseDecision | None:
        """What row ``row`` re-bases on (:class:`RebaseDecision`), or ``None``.

        The isolated fault's :meth:`estimate`; but a one-joint torque whose window
        (``(n, nv)`` each, less the median of ``before``) a payload change fits better is
        that change: ``payload_fit``'s ``dm`` with a relative fit residual ``rho_m``
        within ``fit_tolerance`` and below the one-joint torque's,
        ``rho_c = sqrt(rho_j² |r_j|² + sum_{i != j} |r_i|²) / |r|`` (``rho_j``: a
        constant on joint ``j`` from the window's start, filtered as the observer
        filters it; the other joints left unexplained), and ``dm`` either a release,
        in ``[-(1 +`` :data:`RELEASE_MARGIN` ``) m, 0)`` on a row carrying ``m`` > 0 kg,
        or a pick-up, ``dm > 0``. An isolation decided on a window that began before
        the change sees too little of it to tell (a pick-up isolated as a torque on
        one joint, whose re-base would leave the payload's torque on the others).

        A friction change (``model_change`` on joint ``j`` > 0) is re-based on in the
        friction form (:func:`friction_fit`), and so is a one-joint torque whose window
        that form explains better than a constant: ``b_v > 0`` (friction added), or a
        release of the viscous ``B_v > 0`` the joint carries (``-(1 +``
        :data:`RELEASE_MARGIN` ``) B_v <= b_v < 0``; within :data:`RELEASE_WHOLE` of all
        of it, all of it), and
        ``sqrt(rho_j² - rho_v²) |r_j| / σ_j sqrt(n K dt / 2) >=`` :data:`FRICTION_Z`
        (``σ_j``: ``1.4826`` times the median absolute deviation of ``before``'s joint
        ``j``; the explained part's size over the noise averaged over the window's
        independent samples, as the isolator's ``z_velocity``), the joint moving
        (:data:`FRICTION_MIN_SPEED`). Re-based as a constant, a friction change would
        leave ``-b_v (v_j - v̄_j)`` in the residual as the motion goes on.
        """
        return run_out(self.decide_stages(row, fault_class, joint, q, v, residual, before))

    def decide_stages(
        self,
        row: int,
        fault_class: FaultClass,
        joint: int,
        q: np.ndarray,
        v: np.ndarray,
        residual: np.ndarray,
        before: np.ndarray | None = None,
    ) -> Generator[None, None, RebaseDecision | None]:
        """:meth:`decide` in parts: each ``next`` runs one, the last returns its result.

        The same operations in the same order, in at most :data:`DECIDE_STAGES` parts
        (the tool's motion; the payload fit; the one-joint and friction fits and, for a
        payload, its persistence; the estimate and its persistence), for a caller that spreads one
        re-base over several control steps (:class:`fdi.monitor.BatchDiagnosis`). The
        row's payload is read in the first.
        """
        ref = residual
        if before is not None and before.shape[0] > 0:
            ref = residual - np.median(before, axis=0)  # r - r_ref
        carried = float(self.payload[row])
        one_joint = fault_class in (FaultClass.ACTUATOR, FaultClass.EXTERNAL) and joint > 0
        if fault_class is FaultClass.MODEL_CHANGE and joint > 0:  # a friction change
            return self._friction(row, joint, v, ref) if residual.shape[0] >= 4 else None
        if one_joint and residual.shape[0] >= 4:
            jac, tool_acc = self._tool_motion(q, v)
            yield
            dm, rho_m = payload_fit(jac[:-1], self._g0, ref[1:], self._kdt, tool_acc)
            yield
            ones = np.ones(ref.shape[0])
            rj = ref[:, joint - 1]
            _, rho_j = regress([ones, observer_filter(ones, self._kdt)], rj)
            total = float(np.sum(ref * ref))
            others = max(0.0, total - float(rj @ rj))  # the other joints' |r_i|², >= 0
            rho_c = math.sqrt((rho_j**2 * float(rj @ rj) + others) / total) if total > 0 else 1.0
            tol = IsolatorConfig().fit_tolerance
            released = carried > 0.0 and -(1.0 + RELEASE_MARGIN) * carried <= dm < 0.0
            picked_up = dm > 0.0
            if (released or picked_up) and rho_m <= tol and rho_m < rho_c:
                whole = self._whole(carried, float(dm))
                if not self.persists(0, whole, q, ref):
                    return None
                each = self._joint_kg(row, whole, jac[:-1], tool_acc, ref[1:])
                return RebaseDecision(FaultClass.MODEL_CHANGE, 0, whole, joint_kg=each)
            fit = self._friction_explains(row, joint, v, ref, rho_j, before)
            if fit is not None:
                return self._friction(row, joint, v, ref, fit)
            yield
        size = self.estimate(fault_class, joint, q, v, ref)  # ref: less the median already
        if size is not None and fault_class is FaultClass.MODEL_CHANGE and joint == 0:
            size = self._whole(carried, size)
        if size is None or not self.persists(joint, size, q, ref):
            return None
        if joint == 0:  # a payload: as each joint's sensing sees it
            jac, tool_acc = self._tool_motion(q, v)
            each = self._joint_kg(row, size, jac[:-1], tool_acc, ref[1:])
            return RebaseDecision(fault_class, 0, size, joint_kg=each)
        return RebaseDecision(fault_class, joint, size)

    def _tool_motion(self, q: np.ndarray, v: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """``J_p(q_k)`` ``(n, 3, nv)`` and ``a_k = (J_p(q_k) v_k - J_p(q_{k-1}) v_{k-1}) / dt``."""
        jac = self.jacobian(q)[:, :3, :]
        xdot = np.einsum("kij,kj->ki", jac, v)
        return jac, np.diff(xdot, axis=0) / self.dt

    def _joint_kg(
        self, row: int, dm: float, jac: np.ndarray, tool_acc: np.ndarray, ref: np.ndarray
    ) -> tuple[float, ...]:
        """:meth:`joint_masses`, or the whole of what row ``row`` carries for a whole release."""
        if self.payload[row] > 0.0 and dm == -float(self.payload[row]):
            return tuple(-float(x) for x in self.payload_joint[row])  # all of it put down
        return tuple(float(x) for x in self.joint_masses(dm, jac, tool_acc, ref))

    def joint_masses(
        self, dm: float, jac: np.ndarray, tool_acc: np.ndarray, ref: np.ndarray
    ) -> np.ndarray:
        """A payload ``dm`` as each joint's torque sensing sees it, kg ``(nv,)``.

        A motor current measures ``(1 + e_j)`` times the joint's torque (its torque
        constant's error, docs/sensing.md), and the identified model its own errors per
        joint: one mass fitted on all joints leaves ``((1 + e_j) dm - dm) phi_j`` on each,
        a torque that changes with the pose, and that the adaptation's terms learn as
        a constant until the joint's velocity reverses. Per joint ``j``, on the window
        (``jac`` ``(n, 3, nv)``, ``tool_acc`` ``(n, 3)``, ``ref`` ``(n, nv)`` paired as in
        :func:`~fdi.isolate.signatures.payload_fit`)::

            r_j,k ≈ dm_j F[phi_j]_k + α_j (1 - K dt)^k ,   phi_k = J_p,k^T (g0 - a_k)

        least squares, ``dm_j`` within ``dm (1 ±`` :data:`JOINT_SPREAD` ``)``; a joint whose
        ``phi_j`` (RMS) is below :data:`JOINT_SHARE` of the largest joint's takes ``dm``.
        """
        phi = np.einsum("kij,ki->kj", jac, self._g0[None, :] - tool_acc)  # J^T (g0 - a)
        phi = np.where(np.isfinite(phi), phi, 0.0)
        n, nv = phi.shape
        out = np.full(nv, float(dm))
        size = np.sqrt(np.mean(phi * phi, axis=0))
        if n < 4 or not float(size.max()) > 0.0 or dm == 0.0:
            return out
        decay = (1.0 - self._kdt) ** np.arange(n)
        filtered = observer_filter(phi, self._kdt)
        lo, hi = sorted((dm * (1.0 - JOINT_SPREAD), dm * (1.0 + JOINT_SPREAD)))
        for j in range(nv):
            if size[j] >= JOINT_SHARE * float(size.max()):
                coef, _ = regress([filtered[:, j], decay], ref[:, j])
                if math.isfinite(float(coef[0])):
                    out[j] = min(max(float(coef[0]), lo), hi)
        return out

    def _friction_explains(
        self,
        row: int,
        joint: int,
        v: np.ndarray,
        ref: np.ndarray,
        rho_j: float,
        before: np.ndarray | None,
    ) -> tuple[float, float, float, np.ndarray] | None:
        """The window's :func:`friction_fit` if that form explains it beyond a constant.

        See :meth:`decide`: ``b_v > 0``, or on a joint carrying a friction change ``B_v > 0``
        a release ``-(1 +`` :data:`RELEASE_MARGIN` ``) B_v <= b_v < 0``, and ``z >=``
        :data:`FRICTION_Z`, the joint moving; ``None`` otherwise.
        """
        vj, rj = v[:, joint - 1], ref[:, joint - 1]
        if before is None or before.shape[0] < 4 or not np.max(np.abs(vj)) >= FRICTION_MIN_SPEED:
            return None
        fit = friction_fit(vj, rj, self._kdt)
        b_v, _, rho_v, _ = fit
        pre = before[:, joint - 1]
        sigma = 1.4826 * float(np.median(np.abs(pre - np.median(pre))))
        carried = float(self.viscous[row, joint - 1])
        released = carried > 0.0 and -(1.0 + RELEASE_MARGIN) * carried <= b_v < 0.0
        if not ((b_v > 0.0 or released) and sigma > 0.0):
            return None
        # z = sqrt(rho_j² - rho_v²) |r_j| / σ_j  sqrt(n K dt / 2): the explained RMS in noise σ
        rms = math.sqrt(float(rj @ rj) / rj.shape[0])
        root_n = math.sqrt(max(1.0, rj.shape[0] * self._kdt / 2.0))
        z = math.sqrt(max(rho_j**2 - rho_v**2, 0.0)) * rms / sigma * root_n
        return fit if z >= FRICTION_Z else None

    def _friction(
        self,
        row: int,
        joint: int,
        v: np.ndarray,
        ref: np.ndarray,
        fit: tuple[float, float, float, np.ndarray] | None = None,
    ) -> RebaseDecision | None:
        """A friction change on ``joint`` fitted on the window, if it moves and lasts.

        ``fit``: the window's :func:`friction_fit` when already made. A release within
        :data:`RELEASE_WHOLE` of the viscous term row ``row`` carries there,
        ``|B_v + b_v| <= w B_v``, is all of it: the model then carries none.
        """
        vj, rj = v[:, joint - 1], ref[:, joint - 1]
        if not np.max(np.abs(vj)) >= FRICTION_MIN_SPEED:
            return None  # at rest the velocity terms are the noise's
        b_v, b_c, _, fitted = fit if fit is not None else friction_fit(vj, rj, self._kdt)
        n = ref.shape[0]
        tail = tail_length(n)
        c = np.zeros((tail, ref.shape[1]))
        c[:, joint - 1] = fitted[n - tail :]  # the fitted friction's residual, filtered
        if not persists(c, ref[n - tail :]):
            return None
        carried = float(self.viscous[row, joint - 1])
        if carried > 0.0 and b_v < 0.0 and abs(carried + b_v) <= RELEASE_WHOLE * carried:
            b_v, b_c = -carried, -float(self.coulomb[row, joint - 1])  # all of it gone
        return RebaseDecision(FaultClass.MODEL_CHANGE, joint, b_v, b_c)

    def persists(self, joint: int, size: float, q: np.ndarray, ref: np.ndarray) -> bool:
        """Whether an estimated fault is still in the last quarter of its window.

        The fault's torque ``c_k`` (``size`` N·m on ``joint``, or ``size`` kg at the tool,
        ``joint = 0``: ``size J_p(q_k)^T g0``, the static part) against the window's
        residual ``ref`` ``(n, nv)`` (less the healthy reference), over its last quarter:
        ``sum_k ref_k . c_k / sum_k |c_k|² >=`` :data:`PERSISTENCE`. A fault that ended
        within the window (a collision, an impulse) fails it; re-based on, its torque
        would stay in the model after it is gone.
        """
        n = ref.shape[0]
        tail = tail_length(n)
        if joint > 0:
            c = np.zeros((tail, ref.shape[1]))
            c[:, joint - 1] = size
        else:
            jac = self.jacobian(np.ascontiguousarray(q[n - tail :]))[:, :3, :]
            c = size * np.einsum("kij,i->kj", jac, self._g0)  # dm J_p^T g0
        return persists(c, ref[n - tail :])

    @staticmethod
    def _whole(carried: float, dm: float) -> float:
        """``-m`` for a release within :data:`RELEASE_WHOLE` ``m`` of all of ``m``, else ``dm``."""
        if carried > 0.0 and dm < 0.0 and abs(carried + dm) <= RELEASE_WHOLE * carried:
            return -carried  # |m + dm| <= w m: the whole payload released
        return dm

    def estimate(
        self,
        fault_class: FaultClass,
        joint: int,
        q: np.ndarray,
        v: np.ndarray,
        residual: np.ndarray,
        before: np.ndarray | None = None,
    ) -> float | None:
        """The fault's size from the window since its detection (``(n, nv)`` each), or ``None``.

        ``before`` ``(m, nv)``: the residual before the detection, whose median (the
        healthy reference, as the isolator's) is taken off the window first, so the
        model's own error at that pose is not taken for the fault. ``None`` when the
        class is not one this re-bases on or the window is too short.
        """
        n = residual.shape[0]
        if n < 4:
            return None
        if before is not None and before.shape[0] > 0:
            residual = residual - np.median(before, axis=0)  # r - r_ref
        if fault_class in (FaultClass.ACTUATOR, FaultClass.EXTERNAL) and joint > 0:
            return float(np.mean(residual[n // 2 :, joint - 1]))
        if fault_class is FaultClass.MODEL_CHANGE and joint == 0:
            jac = self.jacobian(q)[:, :3, :]
            # a_k = (J_p(q_k) v_k - J_p(q_{k-1}) v_{k-1}) / dt, paired with r_k and J_p(q_{k-1})
            xdot = np.einsum("kij,kj->ki", jac, v)
            tool_acc = np.diff(xdot, axis=0) / self.dt
            dm, _ = payload_fit(jac[:-1], self._g0, residual[1:], self._kdt, tool_acc)
            return float(dm)
        return None

    def add(
        self,
        row: int,
        joint: int,
        size: float,
        residual_now: np.ndarray,
        coulomb: float | None = None,
        joint_kg: Sequence[float] | None = None,
    ) -> None:
        """Take a fault estimate into row ``row``'s model; ``residual_now`` ``(nv,)`` is ``r_k``.

        ``size`` is a torque on ``joint`` (N·m), a payload (``joint = 0``, kg; as each
        joint sees it, ``joint_kg``, else ``size`` on every joint), or, with ``coulomb``
        (N·m) given, a friction change's viscous coefficient (N·m·s/rad).
        """
        if coulomb is not None:
            self.viscous[row, joint - 1] += size
            self.coulomb[row, joint - 1] += coulomb
            self._any_friction = True
        elif joint > 0:
            self.offset[row, joint - 1] += size
        else:
            self.payload[row] += size
            self.payload_joint[row] += size if joint_kg is None else np.asarray(joint_kg)
            if self.payload[row] == 0.0:  # all of it put down
                self.payload_joint[row] = 0.0
        # c_f starts at the residual itself: what is left is the new residual's noise
        self._c_f[row] += residual_now
        self._active[row] = True
        self._every = bool(self._active.all())
        self._any_payload = bool(self.payload.any())

    def correct(
        self,
        residual: np.ndarray,
        q_prev: np.ndarray,
        v_prev: np.ndarray,
        q: np.ndarray,
        v: np.ndarray,
    ) -> None:
        """Take the filtered model correction ``c_f`` off this step's residual ``(B, nv)`` in place.

        ``q_prev``, ``v_prev`` are the previous step's samples and ``q``, ``v`` this step's.
        """
        if self._every and not (self._any_payload or self._any_friction):
            # every row re-based on a joint offset: c_f = c_f + K dt (b - c_f) ;  r <- r - c_f
            self._c_f += self._kdt * (self.offset - self._c_f)
            residual -= self._c_f
            return
        rows = np.flatnonzero(self._active)
        target = self._target
        np.copyto(target, self.offset)
        pay = rows[self.payload[rows] != 0.0]
        if pay.size:
            # c_k = b + dm_j J_p(q_{k-1})^T (g0 - a_f,k), per joint j
            # a_k = (J_p(q_k) v_k - J_p(q_{k-1}) v_{k-1}) / dt
            now = self._robot.jacobian(np.ascontiguousarray(q[pay])).reshape(pay.size, 6, -1)
            now = now[:, :3, :]
            for b in pay.tolist():
                if b not in self._jac:
                    self._jac[b] = self._robot.jacobian(np.ascontiguousarray(q_prev[b]))[:3]
            before = np.stack([self._jac[b] for b in pay.tolist()])
            xdot = np.einsum("bij,bj->bi", now, v[pay])
            xdot_prev = np.einsum("bij,bj->bi", before, v_prev[pay])
            acc = np.where(np.isfinite(xdot - xdot_prev), (xdot - xdot_prev) / self.dt, 0.0)
            # a_f,k = a_f,k-1 + β (a_k - a_f,k-1)
            self._acc_f[pay] += ACCELERATION_FILTER * (acc - self._acc_f[pay])
            phi = np.einsum("bij,bi->bj", before, self._g0[None, :] - self._acc_f[pay])
            target[pay] += self.payload_joint[pay] * np.where(np.isfinite(phi), phi, 0.0)
            for i, b in enumerate(pay.tolist()):
                self._jac[b] = now[i]
        if self._any_friction:
            # c_k -= b_v v_{k-1} + b_c tanh(v_{k-1} / ε) (a lost sample: none)
            vp = np.where(np.isfinite(v_prev[rows]), v_prev[rows], 0.0)
            fric = self.viscous[rows] * vp + self.coulomb[rows] * np.tanh(vp / FRICTION_EPSILON)
            target[rows] -= fric
        # c_f,k = c_f,k-1 + K dt (c_k - c_f,k-1) ;  r <- r - c_f
        self._c_f[rows] += self._kdt * (target[rows] - self._c_f[rows])
        residual[rows] -= self._c_f[rows]
