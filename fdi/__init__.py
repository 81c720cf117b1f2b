"""pin-fdi: model-based fault detection and isolation for URDF robot arms.

The public API::

    robot = fdi.Robot.load("arm2dof")
    scenario = fdi.Scenario.load("paper")
    run = fdi.simulate(scenario, log_dir="out")
    same = fdi.load_run(run.path)
"""

from __future__ import annotations

__version__ = "0.1.0"

from fdi.errors import FdiError  # noqa: E402
from fdi.io import inspect_log, load_run, write_run  # noqa: E402
from fdi.robot import Robot, available_robots  # noqa: E402
from fdi.scenario import Scenario, available_scenarios  # noqa: E402
from fdi.sim.run import Event, Run  # noqa: E402
from fdi.sim.simulate import simulate  # noqa: E402

__all__ = [
    "Event",
    "FdiError",
    "Robot",
    "Run",
    "Scenario",
    "__version__",
    "available_robots",
    "available_scenarios",
    "inspect_log",
    "load_run",
    "simulate",
    "write_run",
]
