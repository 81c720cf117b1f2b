"""Identification of an arm's link inertias and joint friction from fault-free runs.

::

    model = fdi.identify.identify(runs)            # fdi.Run objects or run-log paths
    model.save("model.toml"); fdi.identify.IdentifiedModel.load("model.toml")
    robot = model.to_robot()                       # a Robot with the identified inertias
    tau = robot.inverse_dynamics(q, v, a) + model.friction(v)

Modules: :mod:`~fdi.identify.samples` (filtering and lost samples),
:mod:`~fdi.identify.regressor` (the linear model and its base parameters),
:mod:`~fdi.identify.consistency` (physically consistent links),
:mod:`~fdi.identify.fit` (the regularised fit), :mod:`~fdi.identify.model`
(the result and its TOML file), :mod:`~fdi.identify.report` (its report).
"""

from __future__ import annotations

from fdi.errors import IdentificationError
from fdi.identify.api import identify
from fdi.identify.fit import DEFAULT_RIDGE
from fdi.identify.model import FitReport, IdentifiedModel
from fdi.identify.regressor import DEFAULT_V_S
from fdi.identify.report import format_report, report_dict
from fdi.identify.samples import DEFAULT_CUTOFF_HZ

__all__ = [
    "DEFAULT_CUTOFF_HZ",
    "DEFAULT_RIDGE",
    "DEFAULT_V_S",
    "FitReport",
    "IdentificationError",
    "IdentifiedModel",
    "format_report",
    "identify",
    "report_dict",
]
