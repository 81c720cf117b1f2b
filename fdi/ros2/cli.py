"""The ``fdi export`` command: run logs as ROS 2 bags."""

from __future__ import annotations

import argparse
from pathlib import Path
from typing import Any

from fdi.errors import ExportError

__all__ = ["COMMANDS", "add_commands", "dispatch"]

#: Top-level commands this module adds.
COMMANDS = ("export",)


def add_commands(sub: Any) -> None:
    """Add ``export`` to the ``fdi`` parser's subcommands."""
    exp = sub.add_parser(
        "export",
        help="write a run log (or every run of a dataset) as a ROS 2 bag",
        description=(
            "Write a run log as a rosbag2 bag (MCAP storage, CDR): /joint_states, "
            "/joint_commands, /tf, /tf_static, /robot_description and /diagnostics. "
            "OUT ending in .mcap is one file; otherwise a bag folder with metadata.yaml. "
            "Given a dataset folder, OUT is a folder with one bag per run."
        ),
    )
    exp.add_argument(
        "source", type=Path, metavar="RUN", help="an .mcap run log or a dataset folder"
    )
    exp.add_argument("--ros2", type=Path, required=True, metavar="OUT", help="bag to write")
    exp.add_argument(
        "--tf-rate", type=float, default=100.0, metavar="HZ", help="rate of /tf (default 100 Hz)"
    )


def dispatch(args: argparse.Namespace) -> int:
    """Run a parsed ``export`` command; returns the exit code.

    Raises:
        ExportError: The source is neither a run log nor a folder of them, or
            a target exists.
    """
    from fdi.ros2.export import export_run

    src: Path = args.source
    if src.is_dir():
        logs = sorted(src.rglob("*.mcap"))
        if not logs:
            raise ExportError(f"{src}: no .mcap run logs in this folder")
        if args.ros2.exists():
            raise ExportError(f"{args.ros2}: exists already; give a new folder name")
        args.ros2.mkdir(parents=True)
        for log in logs:
            out = args.ros2 / log.relative_to(src).with_suffix("")
            out.parent.mkdir(parents=True, exist_ok=True)
            export_run(log, out, tf_rate_hz=args.tf_rate)
        print(f"wrote {len(logs)} bags under {args.ros2}")
        return 0
    if not src.is_file():
        raise ExportError(f"{src}: no such run log or dataset folder")
    export_run(src, args.ros2, tf_rate_hz=args.tf_rate)
    print(f"wrote {args.ros2}")
    return 0
