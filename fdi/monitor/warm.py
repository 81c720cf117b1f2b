"""A rehearsal of the diagnosis step, so that a live monitor's first steps pay no first call.

The first call of a numba kernel sets up its dispatch, the first call of a Python
path, a Pinocchio algorithm or a numpy function on new shapes is slower than the
next, and the first isolation or re-base runs code no earlier step ran: on the
Panda, 0.1-0.5 ms more in each of their stages than the next time the same window is
diagnosed. :func:`rehearse` makes those calls once, on a scratch diagnosis of the same
fit, before a :class:`fdi.Monitor` takes its first sample: it steps a synthetic
run through a detection, an isolation and (with re-basing on) a re-base::

    q_k = (q_min + q_max) / 2 (0 where unbounded),   v_k = 0
    tau_k = g(q_k) + b e_1 [k >= k_fault],   b = 0.2 tau_max,1

at rest the model's residual is 0 until the step of torque ``b`` on the first joint
at ``k_fault``, which every calibrated detector sees. The detectors of the scratch
watch from step :data:`WATCH_FROM` (its observers' warm-up left out: nothing here
is a measurement); it is discarded, and nothing it computed reaches the monitor's
diagnosis (a monitor passes its own model, so the two share only that robot, whose
Pinocchio data every call writes before it reads).
"""

from __future__ import annotations

import numpy as np

from fdi.monitor.fitted import FittedDiagnosis
from fdi.monitor.pipeline import BatchDiagnosis
from fdi.robot import Robot

__all__ = ["FAULT_SHARE", "WATCH_FROM", "rehearse"]

#: First step the scratch diagnosis's detectors watch.
WATCH_FROM = 20
#: The rehearsal's torque step on the first joint, as a share of its effort limit.
FAULT_SHARE = 0.2
#: The longest rehearsal, s of the fit's grid after the torque step.
_LONGEST = 1.0


def rehearse(fit: FittedDiagnosis, model: Robot | None = None) -> BatchDiagnosis:
    """Step a scratch diagnosis of ``fit`` through a detection, isolation and re-base.

    Args:
        fit: The fitted diagnosis a monitor runs.
        model: ``fit.diagnosis_model`` as the caller holds it (a monitor's own, so that
            the rehearsal neither builds a second one nor warms another robot);
            default built from ``fit``.

    Returns:
        The scratch diagnosis (one row, streaming), after the step that re-based (or,
        without re-basing, isolated), or after :data:`_LONGEST` s of the synthetic
        fault when neither came.
    """
    robot = fit.diagnosis_model if model is None else model
    nv = fit.robot.nv
    diag = BatchDiagnosis(
        fit.spec,
        robot,
        fit.noise,
        dt=fit.dt,
        n_steps=None,
        batch=1,
        calibration=fit.calibration,
        velocity_weight=fit.velocity_weight,
        friction=fit.friction,
        watch_from=WATCH_FROM,
    )
    lo, hi = np.asarray(robot.q_min, dtype=float), np.asarray(robot.q_max, dtype=float)
    bounded = np.isfinite(lo) & np.isfinite(hi)
    q = np.where(bounded, 0.5 * (np.where(bounded, lo, 0.0) + np.where(bounded, hi, 0.0)), 0.0)
    q = q.reshape(1, nv)
    v = np.zeros((1, nv))
    tau = np.array(robot.gravity(q.copy()), dtype=np.float64).reshape(1, nv)  # g(q): r = 0
    faulty = tau.copy()
    faulty[0, 0] += FAULT_SHARE * float(np.broadcast_to(robot.effort_max, (nv,))[0])
    k_fault = WATCH_FROM + 5
    last = k_fault + int(round(_LONGEST / fit.dt))
    for k in range(last):
        diag.check_validity(k, None)
        diag.measure(k, q, v)
        diag.command(k, faulty if k >= k_fault else tau)
        done = diag.rebases[0] if fit.spec.rebase.enabled else diag.isolations[0]
        if done:
            break
    return diag
