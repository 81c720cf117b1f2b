"""An identified arm: link inertias, joint friction and the fit's report, saved as TOML.

The model's torque::

    tau = M(q) a + C(q, v) v + g(q) + friction(v)
    friction(v)_j = viscous_j v_j + (coulomb_j + stribeck_j exp(-(v_j / v_st)^2)) tanh(v_j / v_s)
                    + offset_j

``M, C, g`` from the identified inertias (:meth:`IdentifiedModel.to_robot`);
``friction(v)`` is the torque the drive spends on friction (the plant's
``friction`` fault adds its negative to the applied torque).

File layout (``format = "fdi.identified_model"``, ``version = 1``): top-level
``format, version, robot, joint_names, v_s`` and ``stribeck_velocity`` (``v_st``,
rad/s); ``[friction]`` with ``viscous``, ``coulomb``, ``stribeck`` and ``offset``
lists (a file without ``stribeck``, ``offset`` or ``stribeck_velocity``, as
written before the Stribeck term, reads them as 0, 0 and
:data:`DEFAULT_STRIBECK_VELOCITY`); one ``[[link]]`` per moving body with ``name``,
``joint``, ``mass`` (kg), ``first_moment`` (``m c``, kg m, joint frame) and
``inertia`` (``I_xx, I_xy, I_yy, I_xz, I_yz, I_zz`` about the joint-frame
origin, kg m^2); ``[fit]`` with the report's fields (among them
``condition_number`` and, when the model was checked on held-out runs,
``holdout_runs``, ``holdout_rms_nominal`` and ``holdout_rms_identified``). Any
other key is an error.
"""

from __future__ import annotations

import os
from collections.abc import Callable
from dataclasses import dataclass, fields
from pathlib import Path
from typing import Any

import numpy as np
import pinocchio as pin

from fdi._config import read_toml
from fdi._output import write_text
from fdi._toml import dumps
from fdi.errors import ConfigError
from fdi.identify.consistency import check_link
from fdi.robot import Robot

__all__ = ["DEFAULT_STRIBECK_VELOCITY", "FORMAT", "VERSION", "FitReport", "IdentifiedModel"]

#: Value of the file's ``format`` key.
FORMAT = "fdi.identified_model"
#: Version of the file layout this code writes and reads.
VERSION = 1
#: ``v_st`` of a model without a Stribeck term (it multiplies ``stribeck = 0``), rad/s.
DEFAULT_STRIBECK_VELOCITY = 0.05


def _floats(x: Any) -> tuple[float, ...]:
    return tuple(float(v) for v in np.asarray(x, dtype=np.float64).reshape(-1))


@dataclass(frozen=True)
class FitReport:
    """How the identified model was fitted and how well it explains its data.

    Attributes:
        rms_before: Torque residual RMS per joint of the nominal model without
            friction, N·m (or N).
        rms_after: The same for the identified model.
        rank: Number of identifiable parameter combinations (base parameters).
        n_params: Number of parameters fitted (10 per body + 2 per joint, 4 with the
            Stribeck term and offset).
        condition_number: Of the base regressor, columns normalised.
        samples: Samples used (after the dropped margins), over every run.
        runs: Names of the source runs.
        torque_sources: Per run, ``"tau_meas"``, ``"tau_applied"`` or ``"tau_cmd"``.
        cutoff_hz: Cut-off of the zero-phase filter, Hz.
        ridge: Weight of the pull toward the nominal parameters.
        friction_at_bound: Friction coefficients held at 0, e.g. ``"coulomb[2]"``.
        trajectory: What the fitting runs followed (e.g. the excitation's design), or ``""``.
        holdout_runs: Names of the held-out runs the model was checked on (none: not checked).
        holdout_rms_nominal: Per joint, the URDF model's torque-prediction RMS error on
            them, N·m (or N) (:mod:`fdi.identify.holdout`).
        holdout_rms_identified: The same for the identified model.
        holdout_rms_coulomb: The same for the model fitted without the Stribeck term
            and offset (none: not fitted).
    """

    rms_before: tuple[float, ...]
    rms_after: tuple[float, ...]
    rank: int
    n_params: int
    condition_number: float
    samples: int
    runs: tuple[str, ...]
    torque_sources: tuple[str, ...]
    cutoff_hz: float
    ridge: float
    friction_at_bound: tuple[str, ...] = ()
    trajectory: str = ""
    holdout_runs: tuple[str, ...] = ()
    holdout_rms_nominal: tuple[float, ...] = ()
    holdout_rms_identified: tuple[float, ...] = ()
    holdout_rms_coulomb: tuple[float, ...] = ()


#: ``[fit]`` keys a file may leave out (their defaults: none given).
_OPTIONAL_FIT = {
    "friction_at_bound",
    "trajectory",
    "holdout_runs",
    "holdout_rms_nominal",
    "holdout_rms_identified",
    "holdout_rms_coulomb",
}


@dataclass(frozen=True)
class IdentifiedModel:
    """An arm's identified dynamics (see the module docstring).

    Attributes:
        robot: Robot name (:meth:`fdi.Robot.load` accepts it).
        joint_names: Moving joints, in joint-space order.
        links: Per moving body, its link name (the first link frame on its joint).
        inertial: Per body ``(m, m c_x, m c_y, m c_z, I_xx, I_xy, I_yy, I_xz, I_yz,
            I_zz)``, kg, kg m, kg m^2, in its joint frame, ``I`` about the frame origin.
        viscous: Per joint, N·m·s/rad (>= 0).
        coulomb: Per joint, N·m (>= 0).
        v_s: Velocity scale of the smooth Coulomb term, rad/s.
        report: The fit.
        stribeck: Per joint, the Stribeck excess over Coulomb at rest, N·m (>= 0);
            empty: 0 on every joint.
        offset: Per joint, a constant friction torque, N·m; empty: 0 on every joint.
        stribeck_velocity: ``v_st``, the velocity over which the Stribeck excess
            decays, rad/s.

    Raises:
        ConfigError: On sizes that do not match, a negative friction coefficient,
            or a link that is not physically consistent (the message names it).
    """

    robot: str
    joint_names: tuple[str, ...]
    links: tuple[str, ...]
    inertial: tuple[tuple[float, ...], ...]
    viscous: tuple[float, ...]
    coulomb: tuple[float, ...]
    v_s: float
    report: FitReport
    stribeck: tuple[float, ...] = ()
    offset: tuple[float, ...] = ()
    stribeck_velocity: float = DEFAULT_STRIBECK_VELOCITY

    def __post_init__(self) -> None:
        # plain floats (not numpy scalars), so that the TOML writer and == see numbers
        nv = len(self.joint_names)
        object.__setattr__(self, "inertial", tuple(_floats(t) for t in self.inertial))
        for kind in ("viscous", "coulomb", "stribeck", "offset"):
            values = _floats(getattr(self, kind))
            if kind in ("stribeck", "offset") and not values:
                values = (0.0,) * nv
            if len(values) != nv:
                raise ConfigError(
                    f"{len(values)} values; the robot has {nv} joints", key=f"friction.{kind}"
                )
            object.__setattr__(self, kind, values)
        object.__setattr__(self, "v_s", float(self.v_s))
        object.__setattr__(self, "stribeck_velocity", float(self.stribeck_velocity))
        if len(self.links) != len(self.inertial):
            raise ConfigError(f"{len(self.links)} link names for {len(self.inertial)} bodies")
        for kind in ("viscous", "coulomb", "stribeck"):
            for j, value in enumerate(getattr(self, kind)):
                if not (np.isfinite(value) and value >= 0):
                    raise ConfigError(f"must be >= 0, got {value}", key=f"friction.{kind}[{j}]")
        for j, value in enumerate(self.offset):
            if not np.isfinite(value):
                raise ConfigError(f"must be finite, got {value}", key=f"friction.offset[{j}]")
        for key in ("v_s", "stribeck_velocity"):
            value = getattr(self, key)
            if not (np.isfinite(value) and value > 0):
                raise ConfigError(f"must be > 0 rad/s, got {value}", key=key)
        for kind in ("holdout_rms_nominal", "holdout_rms_identified", "holdout_rms_coulomb"):
            values = getattr(self.report, kind)
            if values and len(values) != nv:
                raise ConfigError(
                    f"{len(values)} values; the robot has {nv} joints", key=f"fit.{kind}"
                )
        for name, theta in zip(self.links, self.inertial, strict=True):
            if len(theta) != 10:
                raise ConfigError(f"link {name!r}: expected 10 parameters, got {len(theta)}")
            why = check_link(np.asarray(theta))
            if why:
                raise ConfigError(f"link {name!r} is not physically consistent: {why}")

    @property
    def inertial_array(self) -> np.ndarray:
        """Per body ``[m, m c, I]``, ``(L, 10)``."""
        return np.array(self.inertial, dtype=np.float64)

    @property
    def has_stribeck(self) -> bool:
        """Whether any joint has a Stribeck excess or an offset."""
        return any(self.stribeck) or any(self.offset)

    def friction_function(self) -> Callable[[np.ndarray], np.ndarray]:
        """:meth:`friction` without its checks, its coefficients as arrays (a loop's own)."""
        viscous, coulomb, v_s = np.array(self.viscous), np.array(self.coulomb), self.v_s
        if not self.has_stribeck:

            def tau_f(v: np.ndarray) -> np.ndarray:
                # tau_f(v) = viscous v + coulomb tanh(v / v_s)
                return viscous * v + coulomb * np.tanh(v / v_s)

            return tau_f
        stribeck, offset = np.array(self.stribeck), np.array(self.offset)
        v_st = self.stribeck_velocity

        def tau_f_stribeck(v: np.ndarray) -> np.ndarray:
            # tau_f(v) = viscous v + (coulomb + stribeck exp(-(v / v_st)²)) tanh(v / v_s) + offset
            level = coulomb + stribeck * np.exp(-np.square(v / v_st))
            return viscous * v + level * np.tanh(v / v_s) + offset

        return tau_f_stribeck

    def friction(self, v: Any) -> np.ndarray:
        """The module docstring's ``friction(v)``, N·m, for velocities ``v`` ``(..., nv)``."""
        v = np.asarray(v, dtype=np.float64)
        if v.shape[-1:] != (len(self.joint_names),):
            raise ValueError(
                f"friction takes velocities of shape (..., {len(self.joint_names)}), got {v.shape}"
            )
        return self.friction_function()(v)

    def to_robot(self, base: Robot | None = None) -> Robot:
        """A new robot whose Pinocchio model carries the identified inertias.

        Args:
            base: The arm to copy kinematics, limits and the end-effector frame from;
                default ``Robot.load(self.robot)``. Its own inertias (and payload) are
                replaced.

        Returns:
            The robot (same name, ``payload_kg = 0``: any payload is in the inertias).

        Raises:
            ConfigError: When ``base`` has other joints or bodies than the model.
        """
        base = Robot.load(self.robot) if base is None else base
        if base.joint_names != self.joint_names or base.model.njoints - 1 != len(self.inertial):
            raise ConfigError(
                f"the identified model of {self.robot!r} has joints {list(self.joint_names)}; "
                f"robot {base.name!r} has {list(base.joint_names)}; pass base=, the robot "
                "the model was fitted on (with its locked joints)"
            )
        model = pin.Model(base.model)
        for i, theta in enumerate(self.inertial_array):
            model.inertias[i + 1] = pin.Inertia.FromDynamicParameters(theta)
        return Robot(model, ee_frame=base.ee_frame, name=base.name, urdf_path=base.urdf_path)

    # -- TOML ----------------------------------------------------------------------------------

    def to_dict(self) -> dict[str, Any]:
        """The model as plain TOML values (the file layout of the module docstring)."""
        rep = {f.name: getattr(self.report, f.name) for f in fields(FitReport)}
        rep = {k: list(v) if isinstance(v, tuple) else v for k, v in rep.items()}
        return {
            "format": FORMAT,
            "version": VERSION,
            "robot": self.robot,
            "joint_names": list(self.joint_names),
            "v_s": self.v_s,
            "stribeck_velocity": self.stribeck_velocity,
            "friction": {
                "viscous": list(self.viscous),
                "coulomb": list(self.coulomb),
                "stribeck": list(self.stribeck),
                "offset": list(self.offset),
            },
            "link": [
                {
                    "name": name,
                    "joint": self.joint_names[i] if i < len(self.joint_names) else "",
                    "mass": t[0],
                    "first_moment": list(t[1:4]),
                    "inertia": list(t[4:10]),
                }
                for i, (name, t) in enumerate(zip(self.links, self.inertial, strict=True))
            ],
            "fit": rep,
        }

    def save(self, path: str | os.PathLike[str]) -> Path:
        """Write the model as TOML, whole or not at all (an old file stays intact on failure).

        Returns:
            The path.

        Raises:
            OutputError: The file cannot be written (one line: the path and the cause).
        """
        return write_text(path, dumps(self.to_dict()))

    @classmethod
    def load(cls, path: str | os.PathLike[str]) -> IdentifiedModel:
        """Read a model written by :meth:`save`.

        Raises:
            ConfigError: On a missing file, another format or a newer version, a
                missing or unknown key (named), or invalid values.
        """
        source = os.fspath(path)
        data = read_toml(Path(path))
        try:
            return cls.from_dict(data)
        except ConfigError as e:
            raise ConfigError(e.detail, key=e.key, source=source) from e

    @classmethod
    def from_dict(cls, data: dict[str, Any]) -> IdentifiedModel:
        """The model of :meth:`to_dict`'s table (see :meth:`load`)."""
        if data.get("format") != FORMAT:
            raise ConfigError(f"expected {FORMAT!r}, got {data.get('format')!r}", key="format")
        if data.get("version") != VERSION:
            raise ConfigError(
                f"version {data.get('version')!r} is not supported; this reads {VERSION}",
                key="version",
            )
        top = {"format", "version", "robot", "joint_names", "v_s", "friction", "link", "fit"}
        _keys(data, top | {"stribeck_velocity"}, optional={"stribeck_velocity"})
        friction = _table(data, "friction")
        _keys(
            friction,
            {"viscous", "coulomb", "stribeck", "offset"},
            "friction.",
            optional={"stribeck", "offset"},
        )
        links = data["link"] if isinstance(data.get("link"), list) else None
        if not links:
            raise ConfigError("expected one [[link]] table per moving body", key="link")
        for i, link in enumerate(links):
            _keys(link, {"name", "joint", "mass", "first_moment", "inertia"}, f"link[{i}].")
        fit = _table(data, "fit")
        names = {f.name for f in fields(FitReport)}
        _keys(fit, names, "fit.", optional=_OPTIONAL_FIT)
        try:
            values: dict[str, Any] = {
                k: tuple(v) if isinstance(v, list) else v for k, v in fit.items()
            }
            report = FitReport(**values)
            return cls(
                robot=str(data["robot"]),
                joint_names=tuple(str(n) for n in data["joint_names"]),
                links=tuple(str(link["name"]) for link in links),
                inertial=tuple(
                    (
                        float(link["mass"]),
                        *_floats(link["first_moment"]),
                        *_floats(link["inertia"]),
                    )
                    for link in links
                ),
                viscous=_floats(friction["viscous"]),
                coulomb=_floats(friction["coulomb"]),
                v_s=float(data["v_s"]),
                report=report,
                stribeck=_floats(friction.get("stribeck", [])),
                offset=_floats(friction.get("offset", [])),
                stribeck_velocity=float(data.get("stribeck_velocity", DEFAULT_STRIBECK_VELOCITY)),
            )
        except (TypeError, ValueError) as e:
            if isinstance(e, ConfigError):
                raise
            raise ConfigError(f"invalid value: {e}") from e


def _table(data: dict[str, Any], key: str) -> dict[str, Any]:
    value = data.get(key)
    if not isinstance(value, dict):
        raise ConfigError("expected a table", key=key)
    return value


def _keys(
    table: dict[str, Any], known: set[str], prefix: str = "", optional: set[str] | None = None
) -> None:
    for key in table:
        if key not in known:
            raise ConfigError(
                f"unknown key; valid keys: {', '.join(sorted(known))}", key=prefix + key
            )
    for key in sorted(known - set(table) - (optional or set())):
        raise ConfigError("missing", key=prefix + key)
