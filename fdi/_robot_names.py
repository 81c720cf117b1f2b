"""The robots :meth:`fdi.robot.Robot.load` knows by name, and frame names in a model.

A name is a URDF shipped in ``urdf/`` (``"arm2dof"``) or an arm of
example-robot-data (``"ur5"``, ``"panda"``, ...; :data:`EXAMPLE_ARMS`); anything
ending in ``.urdf`` or holding a path separator is a path. The end-effector frame
is looked up by name, a link (BODY) frame first.
"""

from __future__ import annotations

import os
from dataclasses import dataclass
from pathlib import Path

import pinocchio as pin

from fdi._data import data_dir, list_names
from fdi._urdf_check import check_urdf
from fdi.errors import RobotLoadError

__all__ = [
    "EXAMPLE_ARMS",
    "ExampleArm",
    "available_robots",
    "default_ee_frame",
    "frame_id",
    "resolve",
]


@dataclass(frozen=True)
class ExampleArm:
    """An arm of example-robot-data as :meth:`fdi.robot.Robot.load` builds it.

    Attributes:
        loader: Class name in ``example_robot_data.robots_loader``.
        ee_frame: Default end-effector frame.
        locked: Joints held at their neutral position (grippers).
        description: One line for :func:`available_robots`.
    """

    loader: str
    ee_frame: str
    locked: tuple[str, ...]
    description: str


# Arms of example-robot-data that load as fixed-base revolute chains (verified by the tests).
# Left out: bravo7 (its loaders describe an arm on a vehicle) and so100 (its jaw joint and a
# link are both named "gripper", which pin.buildReducedModel cannot lock).
EXAMPLE_ARMS = {
    "kinova": ExampleArm(
        "KinovaLoader",
        "j2s6s200_end_effector",
        (),
        "Kinova Jaco2 j2s6s200, 6 DOF (joints 1, 4, 6 continuous), example-robot-data",
    ),
    "panda": ExampleArm(
        "PandaLoader",
        "panda_hand",
        ("panda_finger_joint1", "panda_finger_joint2"),
        "Franka Emika Panda, 7 DOF (fingers locked), example-robot-data",
    ),
    "so101": ExampleArm(
        "SO101Loader",
        "gripper_frame_link",
        ("gripper",),
        "SO-101 desktop arm, 5 DOF (jaw locked), example-robot-data",
    ),
    "ur10": ExampleArm(
        "UR10Loader", "tool0", (), "Universal Robots UR10, 6 DOF, example-robot-data"
    ),
    "ur3": ExampleArm("UR3Loader", "tool0", (), "Universal Robots UR3, 6 DOF, example-robot-data"),
    "ur5": ExampleArm("UR5Loader", "tool0", (), "Universal Robots UR5, 6 DOF, example-robot-data"),
    "xarm7": ExampleArm(
        "xArm7Loader", "link_eef", (), "UFACTORY xArm 7, 7 DOF, example-robot-data"
    ),
    "z1": ExampleArm(
        "Z1Loader",
        "gripperStator",
        ("jointGripper",),
        "Unitree Z1, 6 DOF (gripper locked), example-robot-data",
    ),
}


def available_robots() -> dict[str, str]:
    """Robots :meth:`fdi.robot.Robot.load` accepts by name, with a short description.

    Returns:
        Name -> description: the URDFs shipped in ``urdf/`` first, then the
        example-robot-data arms, each group sorted by name.
    """
    out: dict[str, str] = {}
    for name in list_names("urdf", ".urdf"):
        text = check_urdf(data_dir("urdf") / f"{name}.urdf").description
        out[name] = text.removeprefix(f"{name}:").strip() or f"shipped URDF {name}.urdf"
    for name in sorted(EXAMPLE_ARMS):
        out.setdefault(name, EXAMPLE_ARMS[name].description)
    return out


def frame_id(model: pin.Model, name: str, source: str) -> int:
    """Frame id of ``name``, preferring a link (BODY) frame when names repeat."""
    if model.existFrame(name, pin.FrameType.BODY):
        return int(model.getFrameId(name, pin.FrameType.BODY))
    if model.existFrame(name):
        return int(model.getFrameId(name))
    names = list(dict.fromkeys(f.name for f in model.frames if f.name != "universe"))
    raise RobotLoadError(
        f"{source}: end-effector frame {name!r} does not exist; available frames: "
        + ", ".join(names)
    )


def default_ee_frame(model: pin.Model) -> str:
    """``tool0`` if present, else the last link frame on the deepest joint."""
    if model.existFrame("tool0"):
        return "tool0"
    bodies = [f for f in model.frames if f.type == pin.FrameType.BODY]
    return str(max(reversed(bodies), key=lambda f: f.parentJoint).name)


def _example_robot_path(name: str) -> Path:
    """The URDF of the example-robot-data arm ``name``, from the installed package."""
    try:
        from example_robot_data import robots_loader

        loader = getattr(robots_loader, EXAMPLE_ARMS[name].loader)
        sub = os.path.join(loader.path, loader.urdf_subpath, loader.urdf_filename)
        return (Path(robots_loader.getModelPath(sub)) / sub).resolve()
    except (ImportError, AttributeError, OSError) as e:
        raise RobotLoadError(
            f"robot {name!r}: the example-robot-data URDF cannot be found ({e}); "
            "install example-robot-data-loaders >= 5.0"
        ) from e


def resolve(name_or_path: str | os.PathLike[str]) -> tuple[str | None, Path]:
    """Return (known name or None, URDF path) for a shipped name, example name or path."""
    text = os.fspath(name_or_path)
    if isinstance(name_or_path, os.PathLike) or text.endswith(".urdf") or os.sep in text:
        return None, Path(text)
    if text in list_names("urdf", ".urdf"):
        return text, data_dir("urdf") / f"{text}.urdf"
    if text in EXAMPLE_ARMS:
        return text, _example_robot_path(text)
    raise RobotLoadError(
        f"unknown robot {text!r}; valid names: {', '.join(available_robots())}, "
        "or a path to a .urdf file"
    )
