"""The batched closed loop: sensors, controller, actuator, plant, at a fixed period.

For every step ``k`` with ``t = k dt`` and every scenario of the batch::

    y_q = Q(q + n_q)                     measured position (encoder quantiser Q)
    y_v = v + n_v                        measured velocity
    y_q, y_v = sensor_faults(y_q, y_v)   logged as measured (NaN for a lost sample)
    u_q, u_v = hold(y_q, y_v)            the last finite sample where one is lost
    β, d_c = tolerance(diagnosis of k - 1)  gain scale; d_c = d_hat on diagnosed joints, else 0
    tau_cmd = controller_β(ref_k, u_q, u_v) - d_c     Kp, Ki scaled by β (fdi.monitor.tolerance)
    diagnosis(y_q, y_v, clip(tau_cmd))   observers and detectors (fdi.monitor), own hold
    tau = clip(actuator_faults(tau_cmd), -tau_max, tau_max)
    a = ABA(q, v, tau + tau_ext(q) + tau_friction(v))   true model (may carry a payload)
    v += a dt ; q += v dt                semi-implicit Euler

The seed's actuator and sensor step disturbances arrive here as ``actuator_bias``
and ``sensor_bias`` faults (see :func:`fdi.sim.prepare.disturbance_faults`). The
loop is vectorised over the batch, Pinocchio included: rows that share a
plant model go through one batched forward-dynamics call (``abaInParallel``).
Series are written into preallocated arrays ``(steps, batch, ...)`` and handed
out per scenario at the end. Fault-tolerant control acts only on rows whose
``diagnosis.tolerance`` asks for it, from their first actuator or external
isolation on; before that (and without it) the loop is the plain one, bit for bit.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass

import numpy as np

from fdi.control import make_controller
from fdi.control.pid import PID
from fdi.errors import ConfigError
from fdi.faults.schedule import FaultSchedule
from fdi.monitor.pipeline import BatchDiagnosis
from fdi.monitor.tolerance import FaultTolerance
from fdi.robot import Robot
from fdi.scenario import Integrator, Scenario

__all__ = ["BatchResult", "DIVERGENCE_BOUND", "run_batch"]

#: A state beyond these bounds (|q| rad or m, |v| rad/s or m/s) marks a run as diverged.
DIVERGENCE_BOUND = (1.0e4, 1.0e4)


@dataclass
class BatchResult:
    """Raw series of a batch, time-major: ``(steps, batch, ...)``.

    Attributes:
        series: Array name (see :data:`fdi.records.SERIES`) -> array.
        diverged_at: Per row, the step at which the state left the bounds, or -1.
        diagnosis: The batch's observers, detectors and isolations, when it had them.
        labels: Ground-truth fault codes ``(steps, batch, nv)``, when it had faults.
    """

    series: dict[str, np.ndarray]
    diverged_at: np.ndarray
    diagnosis: BatchDiagnosis | None = None
    labels: np.ndarray | None = None


#: Builds a batch's diagnosis from the loop's output buffers.
DiagnosisFactory = Callable[[dict[str, np.ndarray]], BatchDiagnosis]
#: The true model of a row carrying an extra end-effector mass (kg).
PlantFactory = Callable[[int, float], Robot]


def run_batch(
    scenarios: Sequence[Scenario],
    nominal: Robot,
    plants: Sequence[Robot],
    q_ref: np.ndarray,
    v_ref: np.ndarray,
    a_ref: np.ndarray,
    *,
    faults: FaultSchedule | None = None,
    plant_for: PlantFactory | None = None,
    diagnosis: DiagnosisFactory | None = None,
) -> BatchResult:
    """Simulate scenarios that share a robot, controller and time grid, in lockstep.

    Args:
        scenarios: The batch; all share ``robot``, ``dt``, ``n_steps``,
            ``controller`` and ``plant.integrator``.
        nominal: The controller's model.
        plants: Per row, the true model (payload included).
        q_ref: Reference positions ``(steps, batch, nv)``, rad.
        v_ref: Reference velocities ``(steps, batch, nv)``, rad/s.
        a_ref: Reference accelerations ``(steps, batch, nv)``, rad/s².
        faults: The batch's fault schedule, if any row has faults.
        plant_for: ``(row, added payload kg) -> true model`` (needed for payload faults).
        diagnosis: Builds the batch's diagnosis from the output buffers.

    Returns:
        The series of every row (a diverged row's series stop being meaningful
        from its divergence step on).
    """
    first = scenarios[0]
    dt, n, nv, batch = first.dt, first.n_steps, nominal.nv, len(scenarios)
    rk4 = first.plant.integrator is Integrator.RK4

    controller = make_controller(first.controller, nominal, dt=dt)
    controller.reset(batch)

    # Pre-drawn sensor noise, one generator per scenario so that a scenario's
    # draws do not depend on the batch it runs in.
    noise_q = np.empty((n, batch, nv))
    noise_v = np.empty((n, batch, nv))
    for b, s in enumerate(scenarios):
        rng = np.random.default_rng(np.random.SeedSequence(s.seed))
        noise_q[:, b] = rng.standard_normal((n, nv)) * s.sensors.position_noise_std
        noise_v[:, b] = rng.standard_normal((n, nv)) * s.sensors.velocity_noise_std
    resolution = np.array([s.sensors.resolution for s in scenarios])[:, None]
    quantised = bool(np.any(resolution > 0))
    all_quantised = bool(np.all(resolution > 0))
    # Operands of the per-step arithmetic are full (batch, nv) arrays: numpy
    # takes a much slower path when an operand broadcasts, even a scalar.
    res_safe = np.broadcast_to(np.where(resolution > 0, resolution, 1.0), (batch, nv)).copy()
    inv_res = 1.0 / res_safe
    dt_full = np.full((batch, nv), dt)

    tau_max = np.broadcast_to(nominal.effort_max, (batch, nv)).copy()
    neg_tau_max = -tau_max
    v_bound_sq = DIVERGENCE_BOUND[1] ** 2
    groups = _group(plants)
    payload_steps: set[int] = set()
    if faults is not None:
        changes = faults.plant_changes()
        payload_steps = set(changes.payload_steps)
        if payload_steps and plant_for is None:
            raise ValueError("payload faults need plant_for")
    tau_plant = np.empty((batch, nv))
    tau_extra = np.empty((batch, nv))
    sensor_faults = faults is not None and faults.has_sensor
    torque_faults = faults is not None and (faults.has_external or faults.has_friction)

    # The state lives in the output buffers: step k reads row k and writes row k + 1.
    oq = np.empty((n + 1, batch, nv))
    ov = np.empty((n + 1, batch, nv))
    out = {"q": oq[:n], "v": ov[:n]}
    for name in ("q_meas", "v_meas", "tau_cmd", "tau_applied"):
        out[name] = np.empty((n, batch, nv))
    out["gains"] = np.empty((n, batch, nv, 3))
    oqm, ovm = out["q_meas"], out["v_meas"]
    otc, ota, og = out["tau_cmd"], out["tau_applied"], out["gains"]

    diag = diagnosis(out) if diagnosis is not None else None
    tolerance = None
    if diag is not None and any(s.diagnosis.tolerance.active for s in scenarios):
        tolerance = FaultTolerance([s.diagnosis.tolerance for s in scenarios], nominal.effort_max)
        if tolerance.adapt and not isinstance(controller, PID):
            raise ConfigError(
                f"adapt needs a PID or fuzzy PID controller, not {first.controller.kind.value!r}",
                key="diagnosis.tolerance.adapt",
                source=first.name,
            )
    gain_hook = controller if tolerance is not None and tolerance.adapt else None
    adapting = False  # a gain scale is set on the controller
    held_q = np.array(q_ref[0])
    held_v = np.array(v_ref[0])
    tau_obs = np.empty((batch, nv))

    oq[0] = q_ref[0]
    ov[0] = v_ref[0]
    diverged_at = np.full(batch, -1, dtype=np.int64)
    q_bound, v_bound = DIVERGENCE_BOUND
    checked = 0  # states up to this index have been checked against the bounds

    for k in range(n):
        q, v = oq[k], ov[k]
        # y_q = Q(q + n_q) + d_sensor ; y_v = v + n_v
        y_q = np.add(q, noise_q[k], out=oqm[k])
        if all_quantised:
            np.multiply(np.rint(np.multiply(y_q, inv_res, out=y_q), out=y_q), res_safe, out=y_q)
        elif quantised:
            y_q[...] = np.where(resolution > 0, np.rint(y_q * inv_res) * res_safe, y_q)
        y_v = np.add(v, noise_v[k], out=ovm[k])
        u_q, u_v = y_q, y_v
        if sensor_faults:
            assert faults is not None
            faults.sensor(y_q, y_v, k, out=(y_q, y_v))
            valid = np.isfinite(y_q) & np.isfinite(y_v)
            if not valid.all():
                # u = the last finite sample where this one is lost
                u_q = np.where(valid, y_q, held_q)
                u_v = np.where(valid, y_v, held_v)
            np.copyto(held_q, u_q)
            np.copyto(held_v, u_v)
            if diag is not None:
                diag.check_validity(k, valid)

        acting = False
        if tolerance is not None and k > 0:
            assert diag is not None
            acting = tolerance.update(diag.diagnosed, diag.d_hat[k - 1], diag.d_std[k - 1])
            if acting and not adapting and isinstance(gain_hook, PID):
                # Kp <- β Kp, Ki <- β Ki on the diagnosed joints (β updated in place)
                gain_hook.set_gain_scale(tolerance.gain_scale)
                adapting = True
        tau_cmd = controller.step(q_ref[k], v_ref[k], a_ref[k], u_q, u_v)
        if acting and tolerance is not None and tolerance.compensate:
            # tau_cmd <- tau_cmd - d_hat on the diagnosed joints
            tau_cmd = tau_cmd - tolerance.compensation
        otc[k] = tau_cmd
        og[k] = controller.gains
        if diag is not None:
            np.minimum(np.maximum(tau_cmd, neg_tau_max, out=tau_obs), tau_max, out=tau_obs)
            # the measured samples, lost ones included: the observers hold their last
            # sample and the Kalman filter skips its correction where one is lost
            diag.step(k, y_q, y_v, tau_obs)
        # tau = clip(actuator_faults(tau_cmd), -tau_max, tau_max)
        tau = ota[k]
        tau[...] = tau_cmd
        if faults is not None and faults.has_actuator:
            faults.actuator(tau, k, out=tau)
        np.minimum(np.maximum(tau, neg_tau_max, out=tau), tau_max, out=tau)
        if torque_faults:
            assert faults is not None
            # tau_plant = tau + tau_ext(q) + tau_friction(v)
            np.add(tau, faults.external(q, k, out=tau_extra), out=tau_plant)
            np.add(tau_plant, faults.friction(v, k, out=tau_extra), out=tau_plant)
            tau = tau_plant
        if k in payload_steps:
            assert faults is not None and plant_for is not None
            mass = faults.payload_kg(k)
            groups = _group([plant_for(b, float(mass[b])) for b in range(batch)])

        if rk4:
            oq[k + 1], ov[k + 1] = _rk4(groups, q, v, tau, dt)
        else:
            acc = _accelerations(groups, q, v, tau)
            # v_{k+1} = v_k + a dt ; q_{k+1} = q_k + v_{k+1} dt
            v_next = np.add(v, np.multiply(acc, dt_full, out=acc), out=ov[k + 1])
            np.add(q, np.multiply(v_next, dt_full), out=oq[k + 1])

        # |v| is checked every step through the sum of squares, one cheap call
        # that is >= bound² whenever some |v| >= bound and NaN when some v is
        # (NaN < x is false); |q| every 32 steps. The exact check below then
        # finds the first bad state of each row (or none, when only the sum
        # was large).
        flat = ov[k + 1].reshape(-1)
        if not flat @ flat < v_bound_sq or (k + 1) % 32 == 0 or k + 1 == n:
            start = checked + 1
            seg_ok = np.all(np.abs(oq[start : k + 2]) < q_bound, axis=2) & np.all(
                np.abs(ov[start : k + 2]) < v_bound, axis=2
            )
            checked = k + 1
            if not seg_ok.all():
                bad = ~seg_ok.all(axis=0)
                for row in np.flatnonzero(bad).tolist():
                    if diverged_at[row] < 0:
                        diverged_at[row] = start + int(np.argmin(seg_ok[:, row]))
                # Park diverged rows at a finite state so the batch goes on.
                oq[k + 1, bad] = 0.0
                ov[k + 1, bad] = 0.0

    if adapting and isinstance(gain_hook, PID):
        gain_hook.set_gain_scale(None)
    if diag is not None:
        diag.finish(n)
    labels = faults.label_series() if faults is not None else None
    return BatchResult(series=out, diverged_at=diverged_at, diagnosis=diag, labels=labels)


_Groups = list[tuple[Robot, "np.ndarray | None"]]


def _group(plants: Sequence[Robot]) -> _Groups:
    """Rows sharing a plant model, to integrate in one batched Pinocchio call each."""
    plant_rows: dict[int, tuple[Robot, np.ndarray]] = {}
    for b, p in enumerate(plants):
        robot, rows = plant_rows.get(id(p), (p, np.zeros(0, dtype=np.intp)))
        plant_rows[id(p)] = (robot, np.append(rows, b))
    batch = len(plants)
    return [(robot, None if len(rows) == batch else rows) for robot, rows in plant_rows.values()]


def _accelerations(groups: _Groups, q: np.ndarray, v: np.ndarray, tau: np.ndarray) -> np.ndarray:
    """Forward dynamics ``a = ABA(q, v, tau)`` of every row, one batched call per plant model."""
    if len(groups) == 1 and groups[0][1] is None:
        if q.shape[0] == 1:  # one state: the single-state call is the cheapest
            return groups[0][0].forward_dynamics(q[0], v[0], tau[0]).reshape(1, -1)
        return groups[0][0].forward_dynamics(q, v, tau)
    acc = np.empty_like(v)
    for robot, rows in groups:
        acc[rows] = robot.forward_dynamics(
            np.ascontiguousarray(q[rows]), np.ascontiguousarray(v[rows]), tau[rows]
        )
    return acc


def _rk4(
    groups: _Groups, q: np.ndarray, v: np.ndarray, tau: np.ndarray, dt: float
) -> tuple[np.ndarray, np.ndarray]:
    """One classical Runge-Kutta step of ``(q, v)' = (v, ABA(q, v, tau))``, tau held."""
    k1q, k1v = v, _accelerations(groups, q, v, tau)
    k2q = v + 0.5 * dt * k1v
    k2v = _accelerations(groups, q + 0.5 * dt * k1q, k2q, tau)
    k3q = v + 0.5 * dt * k2v
    k3v = _accelerations(groups, q + 0.5 * dt * k2q, k3q, tau)
    k4q = v + dt * k3v
    k4v = _accelerations(groups, q + dt * k3q, k4q, tau)
    # x_{k+1} = x_k + dt/6 (k1 + 2 k2 + 2 k3 + k4)
    q_next = q + dt / 6.0 * (k1q + 2.0 * k2q + 2.0 * k3q + k4q)
    v_next = v + dt / 6.0 * (k1v + 2.0 * k2v + 2.0 * k3v + k4v)
    return q_next, v_next
