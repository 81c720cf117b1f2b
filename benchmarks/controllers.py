"""Controller step cost: microseconds per step at batch 1 and 256 on arm2dof (prints JSON)."""

from __future__ import annotations

import json
import platform
import sys
import timeit

import numpy as np

from fdi.control import ControllerKind, make_controller
from fdi.robot import Robot

DT = 1e-3


def per_step_us(controller, batch: int, *, number: int, repeat: int = 5) -> float:
    rng = np.random.default_rng(0)
    nv = controller.nv
    # Errors spread over the rule bases' universes (|e| up to 0.1 rad, |ec| up to 1 rad/s).
    q_ref = rng.uniform(-1.0, 1.0, (batch, nv))
    v_ref = rng.uniform(-0.5, 0.5, (batch, nv))
    a_ref = rng.uniform(-1.0, 1.0, (batch, nv))
    q_meas = q_ref + rng.uniform(-0.1, 0.1, (batch, nv))
    v_meas = v_ref + rng.uniform(-1.0, 1.0, (batch, nv))
    controller.reset(batch)

    def step() -> None:
        controller.step(q_ref, v_ref, a_ref, q_meas, v_meas)

    step()
    best = min(timeit.repeat(step, number=number, repeat=repeat))
    return best / number * 1e6


def main() -> None:
    robot = Robot.load("arm2dof")
    cases = {
        "pid": dict(kind=ControllerKind.PID, gravity_compensation=False),
        "fuzzy_pid": dict(kind=ControllerKind.FUZZY_PID, gravity_compensation=False),
        "pid+gravity": dict(kind=ControllerKind.PID, gravity_compensation=True),
        "fuzzy_pid+gravity": dict(kind=ControllerKind.FUZZY_PID, gravity_compensation=True),
        "fuzzy_pid_exact": dict(
            kind=ControllerKind.FUZZY_PID, gravity_compensation=False, inference="exact"
        ),
        "computed_torque": dict(kind=ControllerKind.COMPUTED_TORQUE),
    }
    result: dict[str, object] = {
        "robot": robot.name,
        "nv": robot.nv,
        "unit": "microseconds per step",
        "python": sys.version.split()[0],
        "numpy": np.__version__,
        "machine": platform.machine(),
    }
    for name, opts in cases.items():
        kind = opts.pop("kind")
        if "inference" in opts:
            from fdi.control import InferenceMethod

            opts["inference"] = InferenceMethod(opts["inference"])
        controller = make_controller(kind, robot, dt=DT, **opts)
        slow = name == "fuzzy_pid_exact"
        result[name] = {
            "batch_1": round(per_step_us(controller, 1, number=200 if slow else 2000), 2),
            "batch_256": round(per_step_us(controller, 256, number=5 if slow else 200), 2),
        }
    json.dump(result, sys.stdout, indent=2)
    sys.stdout.write("\n")


if __name__ == "__main__":
    main()
