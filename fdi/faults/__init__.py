"""Fault library: the taxonomy, parsing, validation and a batched schedule for the loop.

A fault is declared as a :class:`FaultSpec` (in a scenario's ``[[fault]]`` table,
or on the command line as ``actuator_bias:joint=2,t=1.0,size=5``), validated
against a robot and a run by :func:`validate_faults`, and applied by a
:class:`FaultSchedule` at every control step of a batch, which also gives the
ground-truth labels. See :mod:`fdi.faults.spec` for every type's keys, units
and label code.
"""

from __future__ import annotations

from fdi.faults.parse import fault_from_dict, format_fault, parse_fault, parse_faults
from fdi.faults.plant import PlantChanges, friction_torque, payload_plant
from fdi.faults.schedule import LABEL_DTYPE, FaultSchedule
from fdi.faults.spec import (
    FRICTION_EPSILON,
    HEALTHY,
    FaultClass,
    FaultSpec,
    FaultType,
    SensorChannel,
    fault_keys,
)
from fdi.faults.validate import ResolvedFault, movable_links, step_index, validate_faults

__all__ = [
    "FRICTION_EPSILON",
    "HEALTHY",
    "LABEL_DTYPE",
    "FaultClass",
    "FaultSchedule",
    "FaultSpec",
    "FaultType",
    "PlantChanges",
    "ResolvedFault",
    "SensorChannel",
    "fault_from_dict",
    "fault_keys",
    "format_fault",
    "friction_torque",
    "movable_links",
    "parse_fault",
    "parse_faults",
    "payload_plant",
    "step_index",
    "validate_faults",
]
