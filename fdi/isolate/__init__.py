"""Fault isolation: which joint and which class, from residual signatures.

After a detection, a :class:`ResidualWindow` of one run (momentum residual,
measured ``q`` and ``v``, commanded torque, optional Kalman NIS, with healthy
samples before the detection) goes to :meth:`Isolator.isolate`, which returns an
:class:`Isolation` (joint from 1 or 0, class, confidence, scores per class,
explanation)::

    iso = Isolator(robot, dt=1e-3, noise=SensorNoise.from_spec(scenario.sensors))
    result = iso.isolate(ResidualWindow(r, q, v, tau, split=k_detect - k_start))

The signature matrix (:data:`SIGNATURES`, and as a table in
:mod:`fdi.isolate.signatures`)::

    class / type            inconsist.  joint pattern  force fit  payload fit  tau corr.  NIS
    sensor (position)       x (step)    - / small      -          -            -          -
    sensor (velocity)       x (ramp)    ~ (one joint)  -          -            -          ~
    sensor dropout          NaN         -              -          -            -          NaN
    actuator bias           -           x one joint    (x)        -            -          ~
    actuator LoE / stuck    -           x one joint    (x)        -            x          ~
    external step / sine    -           x one joint    (x)        -            -          ~
    external impulse        -           ~ one joint    (x)        -            -          ~
    collision (tip force)   -           x several      x          -            -          ~
    payload                 -           x several      x          x            -          ~
    friction                -           x one joint    (x)        -            v corr.    ~

Indistinguishable: actuator bias and external step on one joint (equal scores,
decided by :attr:`IsolatorConfig.constant_torque_class`); a collision pushing
along gravity at the tool and a payload.
"""

from __future__ import annotations

from fdi.isolate.isolator import Isolation, Isolator, IsolatorConfig, ResidualWindow
from fdi.isolate.signatures import (
    SIGNATURES,
    Signature,
    force_fit,
    inconsistency,
    observer_filter,
    payload_fit,
    regress,
)

__all__ = [
    "SIGNATURES",
    "Isolation",
    "Isolator",
    "IsolatorConfig",
    "ResidualWindow",
    "Signature",
    "force_fit",
    "inconsistency",
    "observer_filter",
    "payload_fit",
    "regress",
]
