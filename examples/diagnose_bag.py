"""Diagnose a ROS 2 bag: a fault-free recording to fit on, a faulty one to diagnose.

    python examples/diagnose_bag.py                       # makes both bags by simulation
    python examples/diagnose_bag.py --bag run.mcap --nominal healthy.mcap --robot ur5

Without bags it simulates the arm twice (healthy, then with an external torque step on
the elbow) and exports both as ROS 2 bags, as the arm's drivers would have recorded
them; then the recording is diagnosed as any bag would be: friction and inertias
identified and thresholds calibrated on the nominal bag, the observers, detectors and
isolator run on the other. `fdi diagnose` is the same from the command line.
"""

from __future__ import annotations

import argparse
from pathlib import Path

import fdi
from fdi.ros2.diagnose import diagnose
from fdi.ros2.export import export_run


def _bags(out: Path, duration: float) -> tuple[Path, Path]:
    base = fdi.Scenario.load("arm2dof-nominal").replace(duration=duration)
    healthy = fdi.simulate(base.replace(name="healthy"))
    step = fdi.parse_fault(f"external_step:joint=2,t={duration / 2},size=4")
    faulty = fdi.simulate(base.replace(name="faulty", faults=(step,)))
    out.mkdir(parents=True, exist_ok=True)
    for name in ("faulty.mcap", "healthy.mcap"):  # a bag is never overwritten: make them anew
        (out / name).unlink(missing_ok=True)
    return export_run(faulty, out / "faulty.mcap"), export_run(healthy, out / "healthy.mcap")


def main() -> None:
    """Diagnose the bags given, or two simulated ones."""
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--bag", type=Path, help="the recording to diagnose")
    p.add_argument("--nominal", type=Path, help="a fault-free recording of the same arm")
    p.add_argument("--robot", default="arm2dof", help="robot name or URDF (default arm2dof)")
    p.add_argument("--duration", type=float, default=8.0, help="simulated bags' length, s")
    p.add_argument("--out", type=Path, default=Path("out/diagnose-bag"), help="bag folder")
    args = p.parse_args()
    if (args.bag is None) != (args.nominal is None):
        p.error("give both --bag and --nominal, or neither")
    bag, nominal = (args.bag, args.nominal) if args.bag else _bags(args.out, args.duration)
    result = diagnose(bag, args.robot, nominal=nominal)
    rec = result.recording
    print(f"{bag}: {len(rec.t)} samples, {rec.t[-1] - rec.t[0]:.2f} s; {result.nominal_source}")
    for line in result.summary_lines():
        print(f"  {line}")


if __name__ == "__main__":
    main()
