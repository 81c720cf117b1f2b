"""Model-based residuals and observers on the nominal model, batched for the 1 kHz loop.

Each observer is driven once per control step with the measured joint
positions and velocities and the commanded torque, arrays shaped
``(batch, nv)``, and returns a residual ``(batch, nv)`` in N m that estimates
the joint torque the nominal model does not explain (``r -> tau_ext`` for a
true torque ``tau_cmd + tau_ext``)::

    obs = MomentumObserver(robot, dt=0.001, config=MomentumObserverConfig(gain=100.0))
    obs.reset(batch)
    for k in range(n):
        r = obs.update(q_meas[k], v_meas[k], tau_cmd[k])

- :class:`InverseDynamicsResidual`: ``RNEA(q, v, a_hat) - tau`` with the
  backward-difference acceleration and ``N`` first-order low-pass sections.
- :class:`MomentumObserver`: first-order generalised-momentum observer, gain
  ``K`` per joint, time constant ``1 / K``; the ``step`` form (default) costs one
  batched RNEA call per step, the ``coriolis`` form one Coriolis matrix per row.
- :class:`KalmanObserver`: Kalman filter on momentum plus a random-walk
  disturbance torque; besides the residual ``d_hat`` it gives ``d_std``,
  ``d_cov``, ``innovation``, ``innovation_cov``, ``nis`` (chi-squared, nv degrees
  of freedom), ``momentum_error``, and its matrices ``F``, ``B``, ``H``, ``Q``,
  ``R``, ``P``.
- :class:`ObserverBank` runs several on one model evaluation per step
  (:class:`DynamicsTerms`); :func:`run_offline` runs one over logged series
  ``(n, nv)`` or ``(n, batch, nv)``.

The observer registry (:data:`OBSERVERS`, :mod:`fdi.observers.registry`) declares
each observer a diagnosis can run and its outputs.

Noise covariances come from :class:`SensorNoise` (``SensorNoise.from_spec(scenario.sensors)``).
"""

from __future__ import annotations

from typing import TYPE_CHECKING

from fdi._lazy import lazy_names

if TYPE_CHECKING:
    from fdi.observers.base import Observer, ObserverBank, run_offline
    from fdi.observers.check import check_observer
    from fdi.observers.inverse_dynamics import InverseDynamicsConfig, InverseDynamicsResidual
    from fdi.observers.kalman import KalmanObserver, KalmanSpec
    from fdi.observers.momentum import MomentumForm, MomentumObserver, MomentumObserverConfig
    from fdi.observers.registry import (
        OBSERVERS,
        SHIPPED_OBSERVERS,
        ObserverContext,
        ObserverEntry,
    )
    from fdi.observers.sensor_model import SensorNoise
    from fdi.observers.terms import DynamicsTerms

#: Module -> the names it defines, imported on first access: importing one piece of
#: fdi.observers (a scenario's table, say) does not load the whole package.
_LAZY = {
    "fdi.observers.base": ("Observer", "ObserverBank", "run_offline"),
    "fdi.observers.check": ("check_observer",),
    "fdi.observers.inverse_dynamics": ("InverseDynamicsConfig", "InverseDynamicsResidual"),
    "fdi.observers.kalman": ("KalmanObserver", "KalmanSpec"),
    "fdi.observers.momentum": ("MomentumForm", "MomentumObserver", "MomentumObserverConfig"),
    "fdi.observers.registry": (
        "OBSERVERS",
        "ObserverContext",
        "ObserverEntry",
        "SHIPPED_OBSERVERS",
    ),
    "fdi.observers.sensor_model": ("SensorNoise",),
    "fdi.observers.terms": ("DynamicsTerms",),
}


__all__ = [
    "OBSERVERS",
    "SHIPPED_OBSERVERS",
    "DynamicsTerms",
    "InverseDynamicsConfig",
    "InverseDynamicsResidual",
    "KalmanObserver",
    "KalmanSpec",
    "MomentumForm",
    "MomentumObserver",
    "MomentumObserverConfig",
    "Observer",
    "ObserverBank",
    "ObserverContext",
    "ObserverEntry",
    "SensorNoise",
    "check_observer",
    "run_offline",
]

__getattr__, __dir__ = lazy_names(__name__, _LAZY, __all__)
