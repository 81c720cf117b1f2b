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

import dataclasses
from typing import TYPE_CHECKING, Any, TypeAlias

from fdi._config import to_dict
from fdi.detect.protocol import Detector
from fdi.detect.registry import DETECTORS, entry_for_config, make_detector
from fdi.errors import ConfigError

if TYPE_CHECKING:
    from fdi.detect.chi2 import Chi2
    from fdi.detect.cusum import Cusum
    from fdi.detect.glr import Glr
    from fdi.detect.threshold import Threshold

__all__ = [
    "DetectorConfig",
    "detector_config_from_dict",
    "detector_config_to_dict",
    "make_detector",
]

#: A shipped detector (a registered entry's configuration is any protocol detector,
#: :class:`fdi.Detector`, or a dataclass).
DetectorConfig: TypeAlias = "Threshold | Cusum | Glr | Chi2"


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
    return entry.make_config(None, rest, key=key, source=source)


def detector_config_to_dict(config: Any) -> dict[str, Any]:
    """The configuration as a plain table with its ``kind`` first (``None`` entries left out).

    The table of a shipped detector (a dataclass) holds its fields; that of
    another protocol detector the parameters that differ from its class's defaults.
    """
    out: dict[str, Any] = {"kind": entry_for_config(config).kind}
    if isinstance(config, Detector) and not dataclasses.is_dataclass(config):
        defaults = type(config)().get_params()
        out.update({k: v for k, v in config.get_params().items() if v != defaults.get(k)})
        return out
    out.update({k: v for k, v in to_dict(config).items() if v is not None})
    return out
