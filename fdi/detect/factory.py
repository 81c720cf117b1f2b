"""Detector configurations by kind: building detectors and reading/writing their tables.

A detector table names its kind and that kind's settings, e.g. in TOML::

    [detector]
    kind = "cusum"
    shift = 1.0
    threshold = 14.6
"""

from __future__ import annotations

from typing import Any, TypeAlias

from fdi._config import from_dict, to_dict
from fdi.detect.base import Detector, DetectorKind
from fdi.detect.chi2 import Chi2Config, Chi2Detector
from fdi.detect.cusum import CusumConfig, CusumDetector
from fdi.detect.glr import GlrConfig, GlrDetector
from fdi.detect.noise import NoiseModel
from fdi.detect.threshold import ThresholdConfig, ThresholdDetector
from fdi.errors import ConfigError

__all__ = [
    "DetectorConfig",
    "detector_config_from_dict",
    "detector_config_to_dict",
    "make_detector",
]

#: Any detector's configuration.
DetectorConfig: TypeAlias = ThresholdConfig | CusumConfig | GlrConfig | Chi2Config

_CONFIGS: dict[DetectorKind, type] = {
    DetectorKind.THRESHOLD: ThresholdConfig,
    DetectorKind.CUSUM: CusumConfig,
    DetectorKind.GLR: GlrConfig,
    DetectorKind.CHI2: Chi2Config,
}

_DETECTORS: dict[DetectorKind, type[Detector]] = {
    DetectorKind.THRESHOLD: ThresholdDetector,
    DetectorKind.CUSUM: CusumDetector,
    DetectorKind.GLR: GlrDetector,
    DetectorKind.CHI2: Chi2Detector,
}


def make_detector(
    config: DetectorConfig,
    *,
    noise: NoiseModel | None = None,
    dt: float = 1e-3,
    name: str | None = None,
) -> Detector:
    """The detector for ``config`` (its kind is the config's class).

    Args:
        config: A :data:`DetectorConfig`.
        noise: Input normalisation (identity when ``None``).
        dt: Sampling period, s.
        name: Name reported in events (default: the kind, e.g. ``"cusum"``).
    """
    kind = getattr(type(config), "kind", None)
    if kind not in _DETECTORS:
        raise TypeError(f"not a detector configuration: {config!r}")
    cls: Any = _DETECTORS[kind]
    return cls(config, noise=noise, dt=dt, name=name)


def detector_config_from_dict(
    data: dict[str, Any], *, key: str = "", source: str = ""
) -> DetectorConfig:
    """Build a detector configuration from a table with a ``kind`` entry.

    Raises:
        ConfigError: On a missing or unknown kind (listing the valid ones), or
            an unknown, mistyped or out-of-range setting, naming its key path.
    """
    prefix = f"{key}." if key else ""
    valid = ", ".join(repr(k.value) for k in DetectorKind)
    if "kind" not in data:
        raise ConfigError(
            f"required key is missing; valid: {valid}", key=prefix + "kind", source=source
        )
    try:
        kind = DetectorKind(data["kind"])
    except ValueError as e:
        raise ConfigError(
            f"unknown detector {data['kind']!r}; valid: {valid}", key=prefix + "kind", source=source
        ) from e
    rest = {k: v for k, v in data.items() if k != "kind"}
    config: DetectorConfig = from_dict(_CONFIGS[kind], rest, key=key, source=source)
    return config


def detector_config_to_dict(config: DetectorConfig) -> dict[str, Any]:
    """The configuration as a plain table with its ``kind`` first (``None`` entries left out)."""
    out: dict[str, Any] = {"kind": type(config).kind.value}
    out.update({k: v for k, v in to_dict(config).items() if v is not None})
    return out
