"""The ``fdi export`` and ``fdi diagnose`` commands: run logs as ROS 2 bags, and bags diagnosed."""

from __future__ import annotations

import argparse
from pathlib import Path
from typing import Any

from fdi.errors import ConfigError, ExportError
from fdi.ros2 import DEFAULT_DISTRO, DISTROS

__all__ = ["COMMANDS", "add_commands", "dispatch"]

#: Top-level commands this module adds.
COMMANDS = ("export", "diagnose")


def add_commands(sub: Any) -> None:
    """Add ``export`` and ``diagnose`` to the ``fdi`` parser's subcommands."""
    exp = sub.add_parser(
        "export",
        help="write a run log (or every run of a dataset) as a ROS 2 bag",
        description=(
            "Write a run log as a rosbag2 bag (MCAP storage, CDR): /joint_states, "
            "/joint_commands, /tf, /tf_static, /robot_description, /diagnostics (the diagnosis, "
            "1 Hz) and /fdi/ground_truth (the injected faults). "
            "OUT ending in .mcap is one file; otherwise a bag folder with metadata.yaml. "
            "Given a dataset folder, OUT is a folder with one bag per run; run it again to "
            "resume an export that stopped (complete bags are kept)."
        ),
    )
    exp.add_argument(
        "source", type=Path, metavar="RUN", help="an .mcap run log or a dataset folder"
    )
    exp.add_argument("--ros2", type=Path, required=True, metavar="OUT", help="bag to write")
    exp.add_argument(
        "--tf-rate", type=float, default=100.0, metavar="HZ", help="rate of /tf (default 100 Hz)"
    )
    exp.add_argument(
        "--distro",
        choices=sorted(DISTROS),
        default=DEFAULT_DISTRO,
        help=(
            f"ROS 2 distribution that reads the bag: its bag format and message definitions "
            f"(default {DEFAULT_DISTRO}, whose bags Jazzy reads too)"
        ),
    )
    _add_diagnose(sub)


def _add_diagnose(sub: Any) -> None:
    dg = sub.add_parser(
        "diagnose",
        help="diagnose a ROS 2 recording of an arm (rosbag2 MCAP file or bag folder)",
        description=(
            "Run the momentum and Kalman observers, the detectors and the isolator on a "
            "recorded arm: thresholds, friction and inertias from fault-free data (a nominal "
            "recording, or the part of this one before --nominal-until). Writes "
            "DIR/diagnosis.mcap (a run log), DIR/events.csv and the report DIR/report/ (its alarms "
            "counted and drawn; not scored, the recording has no fault labels), and prints "
            "one line per event."
        ),
    )
    dg.add_argument("bag", type=Path, metavar="BAG", help="a bag folder or .mcap file")
    dg.add_argument("--robot", required=True, metavar="NAME|URDF", help="robot name or URDF")
    dg.add_argument("--out", type=Path, required=True, metavar="DIR", help="output folder")
    nominal = dg.add_mutually_exclusive_group()
    nominal.add_argument(
        "--nominal", type=Path, metavar="BAG", help="a fault-free recording of the same arm"
    )
    nominal.add_argument(
        "--nominal-until",
        type=float,
        metavar="T",
        help="the recording is fault-free before T s (from its first stamp)",
    )
    dg.add_argument(
        "--joint-state-topic",
        default="/joint_states",
        metavar="TOPIC",
        help="sensor_msgs/msg/JointState topic (default /joint_states)",
    )
    dg.add_argument(
        "--effort-topic",
        metavar="TOPIC",
        help="commanded effort as the torque input (JointState, JointTrajectoryControllerState "
        "or DynamicJointState); default: the measured effort of the joint states",
    )
    dg.add_argument(
        "--joint-map", default="", metavar="REC=URDF,...", help="recorded -> URDF joint names"
    )
    dg.add_argument(
        "--torque-constant",
        default="",
        metavar="JOINT=K,...",
        help="N·m/A per URDF joint, when effort is a motor current (every joint)",
    )
    dg.add_argument("--rate", type=float, metavar="HZ", help="grid rate (default: the median)")
    dg.add_argument(
        "--false-alarms-per-hour",
        type=float,
        default=1.0,
        metavar="RATE",
        help="calibration target of every detector (default 1 per hour)",
    )
    dg.add_argument(
        "--no-report",
        action="store_true",
        help="do not write DIR/report/ (the report's HTML, alarms.csv and figures)",
    )


def _pairs(text: str, option: str) -> dict[str, str]:
    out: dict[str, str] = {}
    for item in filter(None, (p.strip() for p in text.split(","))):
        key, sep, value = item.partition("=")
        if not sep or not key.strip() or not value.strip():
            raise ConfigError(
                f"expected NAME=VALUE items separated by commas, got {item!r}", key=option
            )
        out[key.strip()] = value.strip()
    return out


def _constants(text: str) -> dict[str, float] | None:
    pairs = _pairs(text, "--torque-constant")
    if not pairs:
        return None
    try:
        return {k: float(v) for k, v in pairs.items()}
    except ValueError as e:
        raise ConfigError(
            f"torque constants must be numbers (N·m/A): {e}", key="--torque-constant"
        ) from e


def _diagnose(args: argparse.Namespace) -> int:
    import dataclasses

    from fdi._output import check_folder
    from fdi.monitor.spec import DiagnosisSpec
    from fdi.ros2.diagnose import DiagnoseSettings, diagnose
    from fdi.ros2.diagnosis_log import write_outputs

    check_folder(args.out, create=False)  # before the work: the outputs can be written
    settings = DiagnoseSettings(
        topic=args.joint_state_topic,
        effort_topic=args.effort_topic,
        joint_map=_pairs(args.joint_map, "--joint-map"),
        torque_constants=_constants(args.torque_constant),
        rate_hz=args.rate,
        diagnosis=dataclasses.replace(
            DiagnosisSpec(), false_alarms_per_hour=args.false_alarms_per_hour
        ),
    )
    result = diagnose(
        args.bag,
        args.robot,
        nominal=args.nominal,
        nominal_until=args.nominal_until,
        settings=settings,
    )
    files = write_outputs(result, args.out)
    report = None
    if not args.no_report:  # the recording is unlabelled: its alarms counted, not scored
        from fdi.analysis.dataset_report import write_report

        report = write_report([files["log"]], Path(args.out) / "report")
    rec = result.recording
    print(
        f"{rec.source}: {rec.n} points at {rec.rate_hz:g} Hz ({rec.n * rec.dt:.1f} s), "
        f"{rec.counts.lost_points} lost; thresholds from {result.nominal_source}"
    )
    lines = result.summary_lines()
    print("\n".join(lines) if lines else "no detections")
    print(f"wrote {files['log']} and {files['events']}")
    if report is not None:
        print(f"report: {report.index}")
    return 0


def dispatch(args: argparse.Namespace) -> int:
    """Run a parsed ``export`` or ``diagnose`` command; returns the exit code.

    Raises:
        ExportError: The source is neither a run log nor a folder of them, or
            a target exists (a dataset's export resumes: its complete bags are kept).
        FdiError: ``diagnose``: see :func:`fdi.ros2.diagnose.diagnose`.
    """
    if args.command == "diagnose":
        return _diagnose(args)
    from fdi._output import check_folder
    from fdi.ros2.export import export_run

    src: Path = args.source
    if src.is_dir():
        logs = sorted(src.rglob("*.mcap"))
        if not logs:
            raise ExportError(f"{src}: no .mcap run logs in this folder")
        check_folder(args.ros2)  # a folder that takes files; an earlier export's is resumed
        kept = 0
        for log in logs:
            out = args.ros2 / log.relative_to(src).with_suffix("")
            if (out / "metadata.yaml").is_file():  # bags appear whole (renamed into place)
                kept += 1
                continue
            if out.exists():
                raise ExportError(
                    f"{out}: exists and is not a bag folder (no metadata.yaml); remove it or "
                    "give another --ros2 folder"
                )
            check_folder(out.parent)
            export_run(log, out, tf_rate_hz=args.tf_rate, distro=args.distro)
        again = f" ({kept} already there)" if kept else ""
        print(f"wrote {len(logs) - kept} bags under {args.ros2}{again}")
        return 0
    if not src.is_file():
        raise ExportError(f"{src}: no such run log or dataset folder")
    export_run(src, args.ros2, tf_rate_hz=args.tf_rate, distro=args.distro)
    print(f"wrote {args.ros2}")
    return 0
