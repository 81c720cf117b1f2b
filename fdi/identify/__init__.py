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

import importlib
from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:
    from fdi.errors import IdentificationError
    from fdi.identify.api import identify
    from fdi.identify.fit import DEFAULT_RIDGE
    from fdi.identify.model import FitReport, IdentifiedModel
    from fdi.identify.regressor import DEFAULT_V_S
    from fdi.identify.report import format_report, report_dict
    from fdi.identify.samples import DEFAULT_CUTOFF_HZ

#: Where each public name lives: imported on first use, so that reading a model file
#: (:mod:`fdi.identify.model`) does not import the fit and SciPy's optimisers (about 1 s).
_HOMES = {
    "DEFAULT_CUTOFF_HZ": "fdi.identify.samples",
    "DEFAULT_RIDGE": "fdi.identify.fit",
    "DEFAULT_V_S": "fdi.identify.regressor",
    "FitReport": "fdi.identify.model",
    "IdentificationError": "fdi.errors",
    "IdentifiedModel": "fdi.identify.model",
    "format_report": "fdi.identify.report",
    "identify": "fdi.identify.api",
    "report_dict": "fdi.identify.report",
}


def __getattr__(name: str) -> Any:
    home = _HOMES.get(name)
    if home is None:
        raise AttributeError(f"module 'fdi.identify' has no attribute {name!r}")
    value = getattr(importlib.import_module(home), name)
    globals()[name] = value
    return value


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
