"""Fault library: the fault kinds, parsing, validation and a batched schedule for the loop.

A fault type is declared once, as a :class:`FaultKind` entry (the shipped ones in
:mod:`fdi.faults.table`, a new one registered with :data:`FAULTS`). A fault
is declared as a :class:`FaultSpec` (in a scenario's ``[[fault]]`` table, or on
the command line as ``actuator_bias:joint=2,t=1.0,size=5``), validated against a
robot and a run by :func:`validate_faults`, and applied by a
:class:`FaultSchedule` at every control step of a batch, which also gives the
ground-truth labels (codes pinned in the entries; :func:`decode_labels` reads a
run's labels by the table its log carries). :func:`check_fault_kind` checks that
a kind behaves as the schedule and the datasets expect.
"""

from __future__ import annotations

from fdi.faults import table as _table  # noqa: F401  (registers the shipped kinds)
from fdi.faults.check import check_fault_kind
from fdi.faults.family import FamilyContext, Items, Stage
from fdi.faults.kinds import HEALTHY, FaultClass, FaultKey, FaultKind, FaultType, SizeRule
from fdi.faults.parse import fault_from_dict, format_fault, parse_fault, parse_faults
from fdi.faults.plant import PlantChanges, friction_torque, payload_plant
from fdi.faults.registry import decode_labels, fault_codes
from fdi.faults.schedule import LABEL_DTYPE, FaultSchedule
from fdi.faults.spec import (
    FAULTS,
    FRICTION_EPSILON,
    FaultSpec,
    SensorChannel,
    fault_keys,
    fault_kind,
    fault_kinds,
    fault_type_of_code,
    fault_types,
)
from fdi.faults.validate import ResolvedFault, movable_links, step_index, validate_faults

__all__ = [
    "FAULTS",
    "FRICTION_EPSILON",
    "HEALTHY",
    "LABEL_DTYPE",
    "FamilyContext",
    "FaultClass",
    "FaultKey",
    "FaultKind",
    "FaultSchedule",
    "FaultSpec",
    "FaultType",
    "Items",
    "PlantChanges",
    "ResolvedFault",
    "SensorChannel",
    "SizeRule",
    "Stage",
    "check_fault_kind",
    "decode_labels",
    "fault_codes",
    "fault_from_dict",
    "fault_keys",
    "fault_kind",
    "fault_kinds",
    "fault_type_of_code",
    "fault_types",
    "format_fault",
    "friction_torque",
    "movable_links",
    "parse_fault",
    "parse_faults",
    "payload_plant",
    "step_index",
    "validate_faults",
]
