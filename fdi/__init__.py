"""pin-fdi: model-based fault detection and isolation for URDF robot arms.

The public API::

    robot = fdi.Robot.load("arm2dof")
    scenario = fdi.Scenario.load("arm2dof-nominal")
    faulty = scenario.replace(faults=(fdi.parse_fault("actuator_bias:joint=2,t=4,size=5"),))
    run = fdi.simulate(faulty, log_dir="out")
    run.metrics["diagnosis"], run.metrics["false_alarms"]
    same = fdi.load_run(run.path)
    data = fdi.datasets.open("out/small")          # a campaign's dataset

Subpackages: ``fdi.faults`` (the fault library), ``fdi.observers``, ``fdi.detect``,
``fdi.isolate``, ``fdi.monitor`` (the diagnosis in the loop and its calibration),
``fdi.campaign``, ``fdi.datasets``, ``fdi.analysis``.
"""

from __future__ import annotations

from fdi._version import __version__
from fdi.errors import FdiError  # noqa: E402
from fdi.faults import FaultSpec, FaultType, parse_fault  # noqa: E402
from fdi.io import inspect_log, load_run, write_run  # noqa: E402
from fdi.records import Event, Run  # noqa: E402
from fdi.robot import Robot, available_robots  # noqa: E402
from fdi.scenario import Scenario, available_scenarios  # noqa: E402
from fdi.sim.simulate import simulate  # noqa: E402


def __getattr__(name: str) -> object:
    # fdi.datasets needs pandas and pyarrow: it loads on first use, not with fdi
    if name == "datasets":
        import importlib

        return importlib.import_module("fdi.datasets")
    raise AttributeError(f"module 'fdi' has no attribute {name!r}")


__all__ = [
    "Event",
    "FaultSpec",
    "FaultType",
    "FdiError",
    "Robot",
    "Run",
    "Scenario",
    "__version__",
    "available_robots",
    "available_scenarios",
    "datasets",
    "inspect_log",
    "load_run",
    "parse_fault",
    "simulate",
    "write_run",
]
