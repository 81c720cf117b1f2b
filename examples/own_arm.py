"""Fault detection on your own arm: a scenario derived from its URDF, one fault, the alarms.

    python examples/own_arm.py --robot ur5            # a shipped arm (see `fdi robots`)
    python examples/own_arm.py --robot my_arm.urdf    # or your URDF

Everything the run needs (task and identification trajectories inside the joint limits,
controller gains from the arm's inertia, sensing, fault sizes) is derived from the URDF
by `fdi.Scenario.for_robot`; `fdi scenario new --robot NAME --out FILE.toml` writes the
same scenario as a file to edit.
"""

from __future__ import annotations

import argparse

import fdi


def main() -> None:
    """Run the derived scenario of the arm given with one actuator bias."""
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--robot", default="ur5", help="robot name or URDF path (default ur5)")
    p.add_argument("--duration", type=float, default=6.0, help="run length, s (default 6)")
    p.add_argument("--joint", type=int, default=2, help="faulty joint, from 1 (default 2)")
    p.add_argument("--out", default="out/own-arm", help="log folder (default out/own-arm)")
    args = p.parse_args()

    robot = fdi.Robot.load(args.robot)
    scenario = fdi.Scenario.for_robot(robot, duration=args.duration)
    # an actuator bias of 3 % of the joint's effort limit from half-way through the run
    onset = args.duration / 2
    size = 0.03 * float(robot.effort_max[args.joint - 1])
    fault = fdi.parse_fault(f"actuator_bias:joint={args.joint},t={onset},size={size:.4g}")
    run = fdi.simulate(scenario.replace(faults=(fault,)), log_dir=args.out)

    print(f"{robot.name}: {robot.nv} joints {', '.join(robot.joint_names)}; run {run.status}")
    print(f"tracking RMSE {run.metrics['rmse_m'] * 1e3:.3f} mm; log {run.path}")
    print(f"fault: {fault.type} of {size:.4g} N·m on joint {args.joint} from {onset:g} s")
    for e in run.events:
        if e.kind in ("detection", "isolation") and e.time >= onset:
            print(f"  {e.time - onset:+.3f} s after onset  {e.kind}: {e.message}")


if __name__ == "__main__":
    main()
