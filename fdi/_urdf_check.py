"""Check a URDF file before Pinocchio builds a model from it.

Pinocchio's URDF parser reports a bad file as a C++ exception, or not at all
(a massless moving link gives a singular mass matrix that only shows up as
NaN accelerations). :func:`check_urdf` reads the file with a strict XML parser
(for line numbers) and with yourdfpy, and raises :class:`~fdi.errors.RobotLoadError`
naming the file, the element and what would be valid. A file that passed is
remembered by the SHA-256 of its bytes (and the yourdfpy version) under
``<cache>/urdf`` (:func:`fdi.sim.disk_cache.default_cache_dir`), so that a
process checking it again reads the summary instead of importing yourdfpy
and trimesh (about 1.5 s).
"""

from __future__ import annotations

import hashlib
import json
from collections.abc import Mapping
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from fdi import _interrupt
from fdi.errors import RobotLoadError

if TYPE_CHECKING:
    import yourdfpy

__all__ = ["SUPPORTED_JOINT_TYPES", "UrdfSummary", "check_urdf"]

#: Joint types the dynamics layer accepts. A ``continuous`` joint is modelled as a
#: revolute joint without position limits (its angle is the coordinate, so nq == nv;
#: see :meth:`fdi.robot.Robot.load`); ``floating`` and ``planar`` are not arm joints.
SUPPORTED_JOINT_TYPES = ("revolute", "continuous", "prismatic", "fixed")
_MOVING = ("revolute", "continuous", "prismatic")
_LIMIT_ATTRS = ("lower", "upper", "effort", "velocity")
#: Version of the remembered checks (part of their key).
_CHECK_FORMAT = 1


@dataclass(frozen=True)
class UrdfSummary:
    """What :func:`check_urdf` learnt about a valid file.

    Attributes:
        path: The file.
        robot_name: The ``name`` attribute of ``<robot>``.
        link_names: Every link, in file order.
        moving_joints: Revolute, continuous and prismatic joints, in file order.
        continuous_joints: The continuous ones among them.
        description: First line of the file's leading XML comment (``""`` if none).
    """

    path: Path
    robot_name: str
    link_names: tuple[str, ...]
    moving_joints: tuple[str, ...]
    description: str
    continuous_joints: tuple[str, ...] = ()


def _fail(path: Path, message: str, line: int | None = None) -> RobotLoadError:
    where = f"{path}:{line}" if line else f"{path}"
    return RobotLoadError(f"{where}: {message}")


def _parse_xml(path: Path) -> Any:
    """Strictly parse the XML and return the root element (lxml)."""
    from lxml import etree  # with the check, not with fdi

    if not path.is_file():
        raise RobotLoadError(f"{path}: no such URDF file")
    try:
        tree = etree.parse(str(path), etree.XMLParser(remove_comments=False))
    except etree.XMLSyntaxError as e:
        raise _fail(path, f"malformed XML: {e.msg}", e.lineno) from e
    except OSError as e:
        raise RobotLoadError(f"{path}: cannot read the file: {e}") from e
    return tree.getroot()


def _leading_comment(root: Any) -> str:
    from lxml import etree

    node = root.getprevious()
    while node is not None and not isinstance(node, etree._Comment):
        node = node.getprevious()
    if node is None:
        return ""
    for line in (node.text or "").splitlines():
        if line.strip():
            return line.strip()
    return ""


def _children(root: Any, tag: str) -> list[Any]:
    return [el for el in root if isinstance(el.tag, str) and el.tag == tag]


def _structure(path: Path, root: Any) -> tuple[dict[str, Any], dict[str, Any]]:
    """Check names, types and the tree shape; return link and joint elements by name."""
    if root.tag != "robot":
        raise _fail(path, f"root element is <{root.tag}>, expected <robot>", root.sourceline)
    if not root.get("name"):
        raise _fail(path, "<robot> has no 'name' attribute", root.sourceline)
    links: dict[str, Any] = {}
    for el in _children(root, "link"):
        name = el.get("name")
        if not name:
            raise _fail(path, "<link> has no 'name' attribute", el.sourceline)
        if name in links:
            raise _fail(path, f"link {name!r} is defined twice", el.sourceline)
        links[name] = el
    joints: dict[str, Any] = {}
    parent_of: dict[str, str] = {}
    for el in _children(root, "joint"):
        name = el.get("name")
        if not name:
            raise _fail(path, "<joint> has no 'name' attribute", el.sourceline)
        if name in joints:
            raise _fail(path, f"joint {name!r} is defined twice", el.sourceline)
        jtype = el.get("type")
        if jtype not in SUPPORTED_JOINT_TYPES:
            raise _fail(
                path,
                f"joint {name!r} has type {jtype!r}, which is not supported; "
                f"supported joint types: {', '.join(SUPPORTED_JOINT_TYPES)}",
                el.sourceline,
            )
        limit = el.find("limit")
        if jtype in _MOVING:
            attrs = _LIMIT_ATTRS[2:] if jtype == "continuous" else _LIMIT_ATTRS
            missing = [a for a in attrs if limit is None or limit.get(a) is None]
            if missing:
                raise _fail(
                    path,
                    f"{jtype} joint {name!r} needs <limit {' '.join(attrs)}>; "
                    f"missing: {', '.join(missing)}",
                    el.sourceline,
                )
            _check_limit(path, name, jtype, limit)
        for role in ("parent", "child"):
            sub = el.find(role)
            link = None if sub is None else sub.get("link")
            if not link:
                raise _fail(path, f"joint {name!r} has no <{role} link=...>", el.sourceline)
            if link not in links:
                raise _fail(
                    path,
                    f"joint {name!r} names {role} link {link!r}, which is not defined",
                    el.sourceline,
                )
        child = el.find("child").get("link")
        if child in parent_of:
            raise _fail(
                path,
                f"link {child!r} is the child of both joint {parent_of[child]!r} "
                f"and joint {name!r}",
                el.sourceline,
            )
        parent_of[child] = name
        joints[name] = el
    roots = [n for n in links if n not in parent_of]
    if len(roots) != 1:
        raise _fail(path, f"the links must form one tree with one root; root links found: {roots}")
    children: dict[str, list[str]] = {n: [] for n in links}
    for el in joints.values():
        children[el.find("parent").get("link")].append(el.find("child").get("link"))
    reached, stack = set(roots), list(roots)
    while stack:
        for child in children[stack.pop()]:
            if child not in reached:
                reached.add(child)
                stack.append(child)
    if len(reached) != len(links):
        loose = [n for n in links if n not in reached]
        raise _fail(path, f"links {loose} are not connected to root link {roots[0]!r} (a loop?)")
    return links, joints


def _check_limit(path: Path, joint: str, jtype: str, limit: Any) -> None:
    """A moving joint's ``<limit>``: numbers, ``lower < upper``, ``effort > 0``, ``velocity > 0``.

    A joint whose range is empty (``lower = upper``, e.g. both 0, as some
    descriptions leave a joint they do not limit) would make every reference leave
    its limits, a zero effort limit clip every command to nothing, and a zero
    velocity limit stop the planner: each is refused here, naming the joint, rather
    than failing later in inverse kinematics or in the loop.
    """
    values: dict[str, float] = {}
    attrs = _LIMIT_ATTRS[2:] if jtype == "continuous" else _LIMIT_ATTRS  # no range to check
    for attr in attrs:
        text = limit.get(attr)
        try:
            values[attr] = float(text)
        except ValueError:
            raise _fail(
                path, f"joint {joint!r}: <limit {attr}={text!r}> is not a number", limit.sourceline
            ) from None
        if not np.isfinite(values[attr]):
            raise _fail(
                path, f"joint {joint!r}: <limit {attr}={text!r}> is not finite", limit.sourceline
            )
    lower, upper = values.get("lower", -np.inf), values.get("upper", np.inf)
    if not lower < upper:
        raise _fail(
            path,
            f"{jtype} joint {joint!r} has an empty range: <limit lower={lower:g} "
            f"upper={upper:g}>; a moving joint needs lower < upper (lock the joint with "
            'type="fixed" if it does not move)',
            limit.sourceline,
        )
    for attr, unit in (("effort", "N·m or N"), ("velocity", "rad/s or m/s")):
        if not values[attr] > 0.0:
            raise _fail(
                path,
                f"{jtype} joint {joint!r} has <limit {attr}={values[attr]:g}>; a moving "
                f"joint needs {attr} > 0 ({unit})",
                limit.sourceline,
            )


def _read_yourdfpy(path: Path) -> yourdfpy.URDF:
    # with trimesh about 1 s to import, only when a URDF is checked; trimesh catches
    # BaseException around its optional imports, so Ctrl-C is deferred past the import
    yourdfpy = _interrupt.import_module("yourdfpy")

    try:
        urdf = yourdfpy.URDF.load(
            str(path),
            build_scene_graph=False,
            build_collision_scene_graph=False,
            load_meshes=False,
            load_collision_meshes=False,
        )
    except Exception as e:  # yourdfpy raises KeyError/ValueError/AttributeError on bad values
        raise RobotLoadError(f"{path}: cannot read the URDF ({type(e).__name__}: {e})") from e
    errors: list[Any] = []

    def collect(errs: list[Any]) -> bool:
        errors.extend(errs)
        return not errs

    if not urdf.validate(validation_fn=collect):
        raise RobotLoadError(f"{path}: invalid URDF: " + "; ".join(str(e) for e in errors))
    return urdf


def _subtree_mass(
    link: str, mass: Mapping[str, float], child_joints: Mapping[str, list[Any]]
) -> float:
    # m_subtree(link) = m(link) + sum over child joints of m_subtree(child link)
    return mass[link] + sum(_subtree_mass(j.child, mass, child_joints) for j in child_joints[link])


def _check_inertia(path: Path, urdf: yourdfpy.URDF, links: Mapping[str, Any]) -> None:
    """Physical inertias and no massless moving subtree (singular mass matrix)."""
    mass: dict[str, float] = {}
    for link in urdf.robot.links:
        inertial = link.inertial
        m = 0.0 if inertial is None or inertial.mass is None else float(inertial.mass)
        line = links[link.name].sourceline
        if not np.isfinite(m) or m < 0.0:
            raise _fail(path, f"link {link.name!r} has mass {m}; a mass must be >= 0 kg", line)
        if inertial is not None and inertial.inertia is not None:
            inertia = np.asarray(inertial.inertia, dtype=float)
            scale = max(float(np.trace(inertia)), 1.0)
            if not np.all(np.isfinite(inertia)) or np.linalg.eigvalsh(inertia)[0] < -1e-9 * scale:
                raise _fail(
                    path,
                    f"link {link.name!r} has an inertia tensor that is not positive "
                    f"semi-definite: {inertia.tolist()}",
                    line,
                )
        mass[link.name] = m
    child_joints: dict[str, list[Any]] = {name: [] for name in mass}
    for joint in urdf.robot.joints:
        child_joints[joint.parent].append(joint)
    for joint in urdf.robot.joints:
        if joint.type in _MOVING and _subtree_mass(joint.child, mass, child_joints) <= 0.0:
            raise _fail(
                path,
                f"link {joint.child!r}, moved by {joint.type} joint {joint.name!r}, has no mass "
                "and carries none (no <inertial>, or mass 0), so the mass matrix would be "
                f"singular; give link {joint.child!r} an <inertial> with a mass > 0 and an inertia",
                links[joint.child].sourceline,
            )


def check_urdf(path: str | Path) -> UrdfSummary:
    """Check that a URDF file describes a fixed-base arm fit for dynamics.

    Checks, in order: the file exists; the XML is well formed; the root is
    ``<robot name=...>``; links and joints are named, joints name existing parent
    and child links and have a supported type (:data:`SUPPORTED_JOINT_TYPES`);
    the links form one tree; every moving joint has numeric limits with
    ``lower < upper``, ``effort > 0`` and ``velocity > 0``; yourdfpy reads and
    validates the file; at least one joint moves; masses are >= 0 and
    inertia tensors positive semi-definite; every moving joint moves some mass
    (else column ``i`` of M(q) is zero). A revolute joint whose mass sits on its
    axis with no inertia passes here; the mass-matrix check after the build
    catches it.

    Args:
        path: The ``.urdf`` file.

    Returns:
        A summary of the file.

    Raises:
        RobotLoadError: Naming the file (and line), the element and what is expected.
    """
    path = Path(path)
    known = _checked_before(path)
    if known is not None:
        return known
    root = _parse_xml(path)
    links, joints = _structure(path, root)
    urdf = _read_yourdfpy(path)
    moving = tuple(j.name for j in urdf.robot.joints if j.type in _MOVING)
    if not moving:
        raise _fail(
            path,
            f"robot {root.get('name')!r} has no movable joint (found "
            f"{len(joints)} fixed joint(s)); an arm needs revolute, continuous or prismatic joints",
        )
    for j in urdf.robot.joints:
        if j.type in _MOVING and not np.linalg.norm(j.axis) > 0.0:
            raise _fail(path, f"joint {j.name!r} has a zero <axis>", joints[j.name].sourceline)
    _check_inertia(path, urdf, links)
    summary = UrdfSummary(
        path=path,
        robot_name=str(root.get("name")),
        link_names=tuple(links),
        moving_joints=moving,
        description=_leading_comment(root),
        continuous_joints=tuple(j.name for j in urdf.robot.joints if j.type == "continuous"),
    )
    _remember(summary)
    return summary


def _entry(path: Path) -> Path | None:
    """The cache file of a URDF's check, ``None`` when the file cannot be read."""
    from importlib.metadata import PackageNotFoundError, version

    from fdi.sim.disk_cache import default_cache_dir

    try:
        data = path.read_bytes()
    except OSError:
        return None
    try:
        reader = version("yourdfpy")
    except PackageNotFoundError:  # pragma: no cover - a dependency
        reader = "?"
    key = hashlib.sha256(f"urdf-check-v{_CHECK_FORMAT} yourdfpy {reader}\n".encode() + data)
    return default_cache_dir() / "urdf" / f"{key.hexdigest()}.json"


def _checked_before(path: Path) -> UrdfSummary | None:
    """The summary of a file with these bytes that passed the check, or ``None``."""
    entry = _entry(path)
    if entry is None or not entry.is_file():
        return None
    try:
        fields = json.loads(entry.read_text())
        return UrdfSummary(
            path=path,
            robot_name=str(fields["robot_name"]),
            link_names=tuple(fields["link_names"]),
            moving_joints=tuple(fields["moving_joints"]),
            description=str(fields["description"]),
            continuous_joints=tuple(fields["continuous_joints"]),
        )
    except (OSError, ValueError, KeyError, TypeError):  # unreadable: check the file again
        return None


def _remember(summary: UrdfSummary) -> None:
    """Store a passed check (a read-only cache is left alone)."""
    from fdi._output import write_text

    entry = _entry(summary.path)
    if entry is None:
        return
    fields = {k: v for k, v in asdict(summary).items() if k != "path"}
    try:
        entry.parent.mkdir(parents=True, exist_ok=True)
        write_text(entry, json.dumps(fields, indent=1))
    except OSError:
        pass
