"""Joint-space controllers: PID, fuzzy self-tuning PID, computed torque.

Every controller is batched over ``B`` scenarios and ``nv`` joints and follows
:class:`Controller`: ``reset(batch)``, ``step(q_ref, v_ref, a_ref, q_meas,
v_meas) -> tau_cmd`` and ``gains`` (``(B, nv, 3)``: ``Kp, Ki, Kd``). Build one
from a scenario's options with :func:`make_controller`.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

from fdi._lazy import lazy_names

if TYPE_CHECKING:
    from fdi.control.base import Controller, GainScaled, NominalModel
    from fdi.control.computed_torque import ComputedTorque
    from fdi.control.factory import ControllerKind, ControllerSpec, make_controller
    from fdi.control.fuzzy_pid import FuzzyPID
    from fdi.control.gains import PIDGains, gain_preset_names, load_gain_preset
    from fdi.control.inference import InferenceMethod, MamdaniInference
    from fdi.control.membership import MembershipFunction, MFKind, trapmf, trimf
    from fdi.control.pid import PID, AntiWindup, DerivativeMode, PIDConfig, SignalSource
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

#: Name -> its module, imported on first access: importing one piece of fdi.control
#: (a scenario's table, say) does not load the whole package.
_LAZY = {
    "AntiWindup": "fdi.control.pid",
    "ComputedTorque": "fdi.control.computed_torque",
    "ControlSurface": "fdi.control.surface",
    "Controller": "fdi.control.base",
    "ControllerKind": "fdi.control.factory",
    "ControllerSpec": "fdi.control.factory",
    "DerivativeMode": "fdi.control.pid",
    "FuzzyPID": "fdi.control.fuzzy_pid",
    "FuzzySet": "fdi.control.rulebase",
    "FuzzyVariable": "fdi.control.rulebase",
    "GainRules": "fdi.control.rulebase",
    "GainScaled": "fdi.control.base",
    "InferenceMethod": "fdi.control.inference",
    "InputVariable": "fdi.control.rulebase",
    "MFKind": "fdi.control.membership",
    "MamdaniInference": "fdi.control.inference",
    "MembershipFunction": "fdi.control.membership",
    "NominalModel": "fdi.control.base",
    "PID": "fdi.control.pid",
    "PIDConfig": "fdi.control.pid",
    "PIDGains": "fdi.control.gains",
    "PolePlacement": "fdi.control.tuning",
    "RuleBase": "fdi.control.rulebase",
    "SignalSource": "fdi.control.pid",
    "control_surface": "fdi.control.surface",
    "gain_preset_names": "fdi.control.gains",
    "load_gain_preset": "fdi.control.gains",
    "load_rule_base": "fdi.control.rulebase",
    "make_controller": "fdi.control.factory",
    "pole_placement_gains": "fdi.control.tuning",
    "rule_base_names": "fdi.control.rulebase",
    "trapmf": "fdi.control.membership",
    "trimf": "fdi.control.membership",
    "tune_pid": "fdi.control.tuning",
}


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
    "SignalSource",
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

__getattr__, __dir__ = lazy_names(__name__, _LAZY, __all__)
