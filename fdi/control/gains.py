"""PID gains per joint, and gain presets shipped in ``control/gains/*.toml``.

A preset file holds one value per joint::

    description = "..."
    robot = "arm2dof"
    kp = [1180.0, 152.0]   # N·m/rad
    ki = [5900.0, 760.0]   # N·m/(rad·s)
    kd = [70.8, 9.1]       # N·m·s/rad
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np
from numpy.typing import ArrayLike, NDArray

from fdi._config import from_dict, read_toml
from fdi._data import data_dir, resolve_file
from fdi.errors import ConfigError

__all__ = ["PIDGains", "gain_preset_names", "load_gain_preset"]


@dataclass(frozen=True, eq=False)
class PIDGains:
    """Gains of ``u = Kp e + Ki ∫e dt + Kd ė`` for each joint.

    The inputs are copied into read-only float arrays of shape ``(nv,)``.

    Attributes:
        kp: Proportional gains, N·m/rad.
        ki: Integral gains, N·m/(rad·s).
        kd: Derivative gains, N·m·s/rad.
    """

    kp: NDArray[np.float64]
    ki: NDArray[np.float64]
    kd: NDArray[np.float64]

    def __post_init__(self) -> None:
        arrays = {}
        for name in ("kp", "ki", "kd"):
            a = np.array(getattr(self, name), dtype=float, copy=True).reshape(-1)
            if not np.all(np.isfinite(a)) or np.any(a < 0):
                raise ValueError(f"{name} must be finite and >= 0, got {a.tolist()}")
            a.setflags(write=False)
            arrays[name] = a
        if not (arrays["kp"].shape == arrays["ki"].shape == arrays["kd"].shape):
            raise ValueError(
                f"kp, ki, kd must have one value per joint each, got lengths "
                f"{arrays['kp'].size}, {arrays['ki'].size}, {arrays['kd'].size}"
            )
        for name, a in arrays.items():
            object.__setattr__(self, name, a)

    @classmethod
    def from_values(cls, kp: ArrayLike, ki: ArrayLike, kd: ArrayLike) -> PIDGains:
        """Build from any array-likes (a convenience for keyword construction)."""
        return cls(kp=np.asarray(kp), ki=np.asarray(ki), kd=np.asarray(kd))

    @property
    def nv(self) -> int:
        """Number of joints."""
        return int(self.kp.size)

    def as_array(self) -> NDArray[np.float64]:
        """Gains stacked as ``(nv, 3)``: columns ``Kp, Ki, Kd``."""
        return np.stack([self.kp, self.ki, self.kd], axis=1)

    def __repr__(self) -> str:
        return f"PIDGains(kp={self.kp.tolist()}, ki={self.ki.tolist()}, kd={self.kd.tolist()})"


@dataclass(frozen=True)
class _PresetFile:
    kp: tuple[float, ...]
    ki: tuple[float, ...]
    kd: tuple[float, ...]
    description: str = ""
    robot: str = ""


def _preset_dir() -> Path:
    return data_dir("control") / "gains"


def gain_preset_names() -> list[str]:
    """Names of the shipped gain presets (files ``control/gains/*.toml``)."""
    folder = _preset_dir()
    return sorted(p.stem for p in folder.glob("*.toml")) if folder.is_dir() else []


def load_gain_preset(name_or_path: str | Path, *, nv: int | None = None) -> PIDGains:
    """Load a shipped gain preset by name, or a preset file by path.

    Args:
        name_or_path: A name from :func:`gain_preset_names` or a ``.toml`` path.
        nv: If given, the number of joints the gains must have.

    Raises:
        ConfigError: Unknown name (listing the shipped ones), invalid content, or
            a number of joints other than ``nv``, naming the file and key.
    """
    path = resolve_file(_preset_dir(), name_or_path, "gain preset")
    spec = from_dict(_PresetFile, read_toml(path), source=str(path))
    for key in ("kp", "ki", "kd"):
        values = getattr(spec, key)
        if nv is not None and len(values) != nv:
            raise ConfigError(
                f"needs {nv} values (one per joint), got {len(values)}", key=key, source=str(path)
            )
        if any(not np.isfinite(x) or x < 0 for x in values):
            raise ConfigError(
                f"gains must be finite and >= 0, got {list(values)}", key=key, source=str(path)
            )
    if not len(spec.kp) == len(spec.ki) == len(spec.kd):
        raise ConfigError(
            f"kp, ki, kd need the same length, got {len(spec.kp)}, {len(spec.ki)}, {len(spec.kd)}",
            source=str(path),
        )
    return PIDGains.from_values(spec.kp, spec.ki, spec.kd)
