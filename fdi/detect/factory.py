"""Detector configurations as tables: reading and writing them by kind.

A detector table names its kind and that kind's settings, e.g. in TOML::

    [detector]
    kind = "cusum"
    shift = 1.0
    threshold = 14.6

The kinds are those of the detector registry (:mod:`fdi.detect.registry`); the
settings of a class of the detector protocol (:class:`fdi.Detector`) are its
``__init__`` parameters.
"""

from __future__ import annotations

from typing import Any, TypeAlias

from fdi._config import from_dict, to_dict
from fdi.detect.chi2 import Chi2Config
from fdi.detect.cusum import CusumConfig
from fdi.detect.glr import GlrConfig
from fdi.detect.protocol import Detector, make_instance
from fdi.detect.registry import DETECTORS, entry_for_config, make_detector
from fdi.detect.threshold import ThresholdConfig
from fdi.errors import ConfigError

__all__ = [
    "DetectorConfig",
    "detector_config_from_dict",
    "detector_config_to_dict",
    "make_detector",
]

#: A shipped detector's configuration (a registered entry's is any dataclass, or a
#: protocol detector, :class:`fdi.Detector`).
DetectorConfig: TypeAlias = ThresholdConfig | CusumConfig | GlrConfig | Chi2Config


def detector_config_from_dict(data: dict[str, Any], *, key: str = "", source: str = "") -> Any:
    """Build a detector configuration from a table with a ``kind`` entry.

    Raises:
        ConfigError: On a missing or unknown kind (listing the valid ones), or
            an unknown, mistyped or out-of-range setting, naming its key path.
    """
    prefix = f"{key}." if key else ""
    if "kind" not in data:
        valid = ", ".join(map(repr, DETECTORS.names()))
        raise ConfigError(
            f"required key is missing; valid: {valid}", key=prefix + "kind", source=source
        )
    entry = DETECTORS.get(data["kind"], key=prefix + "kind", source=source)
    rest = {k: v for k, v in data.items() if k != "kind"}
    if issubclass(entry.config, Detector):
        try:
            return make_instance(entry.config, rest, key=key)
        except ConfigError as e:
            raise ConfigError(e.detail, key=e.key, source=source) from e
    return from_dict(entry.config, rest, key=key, source=source)


def detector_config_to_dict(config: Any) -> dict[str, Any]:
    """The configuration as a plain table with its ``kind`` first (``None`` entries left out).

    A protocol detector's table holds the parameters that differ from the defaults
    of its class.
    """
    out: dict[str, Any] = {"kind": entry_for_config(config).kind}
    if isinstance(config, Detector):
        defaults = type(config)().get_params()
        out.update({k: v for k, v in config.get_params().items() if v != defaults.get(k)})
        return out
    out.update({k: v for k, v in to_dict(config).items() if v is not None})
    return out
