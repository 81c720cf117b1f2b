"""pin-fdi: model-based fault detection and isolation for URDF robot arms.

The public API::

    robot = fdi.Robot.load("arm2dof")
    scenario = fdi.Scenario.load("arm2dof-nominal")
    faulty = scenario.replace(faults=(fdi.parse_fault("actuator_bias:joint=2,t=4,size=5"),))
    run = fdi.simulate(faulty, log_dir="out")
    run.metrics["diagnosis"], run.metrics["false_alarms"]
    run = fdi.simulate(faulty, detectors=[MyDetector(margin=1.5)])   # a class of fdi.Detector
    same = fdi.load_run(run.path)
    data = fdi.datasets.open("out/small")          # a campaign's dataset

Subpackages: ``fdi.faults`` (the fault library), ``fdi.observers``, ``fdi.detect``,
``fdi.isolate``, ``fdi.monitor`` (the diagnosis in the loop), ``fdi.sim.calibration``,
``fdi.campaign``, ``fdi.datasets``, ``fdi.analysis``, ``fdi.identify`` (link inertias and joint
friction from fault-free runs), ``fdi.ros2`` (joint states from ROS 2 recordings).
The plugin registries, one API for the three families (:mod:`fdi.plugins`):
``fdi.DETECTORS``, ``fdi.OBSERVERS``, ``fdi.FAULTS``.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

# first: in the console command, Ctrl-C during the rest of this import is one line too
from fdi import _interrupt  # noqa: F401
from fdi._lazy import lazy_names
from fdi._version import __version__
from fdi.errors import FdiError

if TYPE_CHECKING:
    from fdi import datasets, identify, ros2
    from fdi.detect.protocol import Detector
    from fdi.detect.registry import DETECTORS
    from fdi.faults import FAULTS, FaultSpec, FaultType, parse_fault
    from fdi.io import inspect_log, load_run, write_run
    from fdi.monitor.online import Monitor
    from fdi.observers.registry import OBSERVERS
    from fdi.plugins import load_plugins
    from fdi.records import Event, Run, events_frame
    from fdi.robot import Robot, available_robots
    from fdi.scenario import Scenario, available_scenarios
    from fdi.sim.fit import calibrate_scenario, fit
    from fdi.sim.fitted import Fitted, load_fitted
    from fdi.sim.simulate import simulate

# Every name but the version and the error base is loaded on first use (SPEC 1 lazy
# loading), so that `import fdi` costs what its first use needs: the scenarios and
# robots bring Pinocchio and the detector and observer registries (about 0.2 s of
# this package's own modules), the simulator the detectors' scipy and numba's
# kernels, the run logs mcap and protobuf, fdi.datasets pandas and pyarrow.
# Module -> the names it defines.
_LAZY = {
    "fdi.detect.kinds": ("DETECTORS",),
    "fdi.detect.protocol": ("Detector",),
    "fdi.faults": ("FAULTS", "FaultSpec", "FaultType", "parse_fault"),
    "fdi.io": ("inspect_log", "load_run", "write_run"),
    "fdi.monitor.online": ("Monitor",),
    "fdi.observers.registry": ("OBSERVERS",),
    "fdi.plugins": ("load_plugins",),
    "fdi.records": ("Event", "Run", "events_frame"),
    "fdi.robot": ("Robot", "available_robots"),
    "fdi.scenario": ("Scenario", "available_scenarios"),
    "fdi.sim.fit": ("calibrate_scenario", "fit"),
    "fdi.sim.fitted": ("Fitted", "load_fitted"),
    "fdi.sim.simulate": ("simulate",),
}

#: Subpackages and modules loaded as attributes on first use (``fdi.faults.X`` after a
#: plain ``import fdi``): datasets (pandas, pyarrow), identification (scipy's
#: solvers), ROS 2 recordings (rosbags), and those the names above live in.
_SUBPACKAGES = (
    "analysis",
    "campaign",
    "control",
    "datasets",
    "detect",
    "faults",
    "identify",
    "io",
    "isolate",
    "monitor",
    "observers",
    "records",
    "robot",
    "ros2",
    "scenario",
    "sim",
    "trajectory",
)


__all__ = [
    "DETECTORS",
    "FAULTS",
    "OBSERVERS",
    "Detector",
    "Event",
    "FaultSpec",
    "FaultType",
    "FdiError",
    "Fitted",
    "Monitor",
    "Robot",
    "Run",
    "Scenario",
    "__version__",
    "available_robots",
    "available_scenarios",
    "calibrate_scenario",
    "datasets",
    "events_frame",
    "fit",
    "identify",
    "inspect_log",
    "load_fitted",
    "load_plugins",
    "load_run",
    "parse_fault",
    "ros2",
    "simulate",
    "write_run",
]

__getattr__, __dir__ = lazy_names(__name__, _LAZY, __all__, subpackages=_SUBPACKAGES)
