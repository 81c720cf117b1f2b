"""Fault isolation: which joint and which class, from residual signatures.

After a detection, a :class:`ResidualWindow` of one run (momentum residual,
measured ``q`` and ``v``, commanded torque, optional Kalman NIS, with healthy
samples before the detection) goes to :meth:`Isolator.isolate`, which returns an
:class:`Isolation` (joint from 1 or 0, class, confidence, scores per class,
explanation)::

    iso = Isolator(robot, dt=1e-3, noise=SensorNoise.from_spec(scenario.sensors))
    result = iso.isolate(ResidualWindow(r, q, v, tau, split=k_detect - k_start))

The signature matrix is :data:`SIGNATURES`; its table, with what each column
measures, is in the docstring of :mod:`fdi.isolate.signatures`.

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
