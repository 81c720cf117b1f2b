"""Joint-space controllers: PID, fuzzy self-tuning PID, computed torque.

Every controller is batched over ``B`` scenarios and ``nv`` joints and follows
:class:`Controller`: ``reset(batch)``, ``step(q_ref, v_ref, a_ref, q_meas,
v_meas) -> tau_cmd`` and ``gains`` (``(B, nv, 3)``: ``Kp, Ki, Kd``). Build one
from a scenario's options with :func:`make_controller`.
"""

from __future__ import annotations

from fdi.control.base import Controller, GainScaled, NominalModel
from fdi.control.computed_torque import ComputedTorque
from fdi.control.factory import ControllerKind, ControllerSpec, make_controller
from fdi.control.fuzzy_pid import FuzzyPID
from fdi.control.gains import PIDGains, gain_preset_names, load_gain_preset
from fdi.control.inference import InferenceMethod, MamdaniInference
from fdi.control.membership import MembershipFunction, MFKind, trapmf, trimf
from fdi.control.pid import PID, AntiWindup, DerivativeMode, PIDConfig
from fdi.control.rulebase import (
    FuzzySet,
    FuzzyVariable,
    GainRules,
    InputVariable,
    RuleBase,
    load_rule_base,
    rule_base_names,
)
from fdi.control.surface import ControlSurface, control_surface
from fdi.control.tuning import PolePlacement, pole_placement_gains, tune_pid

__all__ = [
    "PID",
    "AntiWindup",
    "ComputedTorque",
    "ControlSurface",
    "Controller",
    "ControllerSpec",
    "ControllerKind",
    "DerivativeMode",
    "FuzzyPID",
    "FuzzySet",
    "FuzzyVariable",
    "GainScaled",
    "GainRules",
    "InferenceMethod",
    "InputVariable",
    "MFKind",
    "MamdaniInference",
    "MembershipFunction",
    "NominalModel",
    "PIDGains",
    "PIDConfig",
    "PolePlacement",
    "RuleBase",
    "control_surface",
    "gain_preset_names",
    "load_gain_preset",
    "load_rule_base",
    "make_controller",
    "pole_placement_gains",
    "rule_base_names",
    "trapmf",
    "trimf",
    "tune_pid",
]
