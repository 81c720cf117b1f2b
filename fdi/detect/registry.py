"""The detector registry: one entry per detector kind, the only place a kind is declared.

An entry says what the rest of the toolkit needs to know about a detector: its
configuration (a frozen dataclass, or a class of the detector protocol, see
:mod:`fdi.detect.protocol`) and batched detector class, the diagnosis outputs it
watches, how it is calibrated, and the name and unit of its decision statistic.
Validation of a scenario's ``diagnosis.detectors``, the calibration, the
diagnosis's channel wiring, the CLI listings and the log all read the registry
(:data:`DETECTORS`, also ``fdi.DETECTORS``, with the API of every plugin
family, :class:`fdi.plugins.Registry`)::

    entry = DETECTORS.get("cusum")
    entry.watches                      # ("residual", "consistency"): 2 nv channels
    config = entry.make_config(DetectorContext(nv=2), {"shift": 2.0})

A detector of your own is one class (:class:`fdi.Detector`), registered as it is
(``DETECTORS.register(MyDetector)``); the shipped kinds are the entries of
:mod:`fdi.detect.kinds`.
"""

from __future__ import annotations

import dataclasses
import inspect
from collections.abc import Callable, Mapping
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any, Protocol

from fdi._config import from_dict
from fdi.detect.base import BatchDetector
from fdi.detect.noise import NoiseModel
from fdi.detect.protocol import Detector, ProtocolDetector, init_parameters, make_instance
from fdi.errors import ConfigError, PluginError
from fdi.plugins import Registry

if TYPE_CHECKING:
    from numpy.typing import ArrayLike

    from fdi.detect.record import Calibration, CalibrationTarget

__all__ = [
    "DETECTORS",
    "DetectorContext",
    "DetectorEntry",
    "FitFunction",
    "entry_for_config",
    "entry_of",
    "make_detector",
]


class FitFunction(Protocol):
    """How a detector kind is calibrated (the signature of :func:`fdi.detect.calibrate`)."""

    def __call__(
        self,
        residuals: Any,
        detector: Any,
        *,
        dt: float,
        target: CalibrationTarget | None,
        robot: str,
        joint_names: tuple[str, ...],
        source: str,
        quantum: ArrayLike | None = None,
    ) -> Calibration:
        """Fit ``detector``'s threshold on the fault-free series ``residuals (n, B, c)``."""
        ...


@dataclass(frozen=True)
class DetectorContext:
    """What a detector's default settings may depend on.

    Attributes:
        nv: Joints of the robot.
        window: The diagnosis's window for windowed tests, samples (``chi2_window``).
    """

    nv: int
    window: int = 20


def _no_defaults(ctx: DetectorContext) -> dict[str, Any]:
    return {}


@dataclass(frozen=True)
class DetectorEntry:
    """One detector kind of the table.

    Attributes:
        kind: Its name in scenario files, calibration files and events (e.g. ``"cusum"``).
        config: The frozen configuration dataclass (its ``threshold`` is calibrated),
            or a class of the detector protocol (:class:`fdi.Detector`), whose
            instances are the configuration.
        detector: The :class:`BatchDetector` subclass, built as ``detector(config, noise=,
            dt=, name=)`` (:class:`~fdi.detect.protocol.ProtocolDetector` for the protocol).
        watches: Diagnosis outputs it watches, concatenated channel-wise: per-joint
            outputs give ``nv`` channels each (``("residual", "consistency")``: the
            momentum and consistency residuals, ``2 nv`` channels), a scalar output
            one channel reported as joint 0 (``("nis",)``).
        statistic: Name of its decision statistic.
        unit: Unit of the statistic.
        defaults: The default settings in a diagnosis (as a table), from the context.
        fit: Its calibration; ``None`` is :func:`fdi.detect.calibrate`: the
            theory-or-tail fit of the shipped detectors, and the detector's own
            ``fit`` for the protocol (:func:`fdi.detect.protocol_fit.fit_protocol`).
        description: One line for listings.
    """

    kind: str
    config: type
    detector: type[BatchDetector]
    watches: tuple[str, ...]
    statistic: str
    unit: str
    defaults: Callable[[DetectorContext], dict[str, Any]] = _no_defaults
    fit: FitFunction | None = None
    description: str = ""

    def __post_init__(self) -> None:
        if not self.kind or not isinstance(self.kind, str):
            raise ConfigError(f"must be a non-empty name, got {self.kind!r}", key="kind")
        if not self.watches:
            raise ConfigError("must name at least one diagnosis output", key="watches")

    def make_config(
        self,
        ctx: DetectorContext | None,
        options: Mapping[str, Any] | None = None,
        *,
        key: str = "",
        source: str = "",
    ) -> Any:
        """The configuration: the defaults for ``ctx`` (``None``: none) overridden by ``options``.

        Raises:
            ConfigError: On an unknown or bad option, naming its key path (and ``source``).
        """
        table = {**(self.defaults(ctx) if ctx is not None else {}), **dict(options or {})}
        if dataclasses.is_dataclass(self.config):  # the shipped ones: typed fields
            return from_dict(self.config, table, key=key, source=source)
        try:
            return make_instance(self.config, table, key=key)
        except ConfigError as e:
            raise ConfigError(e.detail, key=e.key, source=source) from e


def _check_signature(cls: type, method: str, expected: tuple[str, ...], where: str) -> None:
    """Refuse a method that cannot be called with the positional arguments ``expected``."""
    fn = getattr(cls, method)
    try:
        inspect.signature(fn).bind(None, *expected)
    except TypeError:
        raise PluginError(
            f"{where}: {method}{inspect.signature(fn)} cannot be called as "
            f"{method}(self, {', '.join(expected)})"
        ) from None


def entry_of(cls: Any) -> DetectorEntry:
    """The registry entry of a class of the protocol, checked.

    Raises:
        PluginError: For a class that is not a :class:`Detector` subclass, lacks
            ``fit`` or ``update``, has them with another signature, or has ``__init__``
            parameters without defaults or that it does not keep as attributes.
    """
    where = (
        f"detector {cls.__module__}.{cls.__qualname__}"
        if isinstance(cls, type)
        else f"detector {cls!r}"
    )
    if not (isinstance(cls, type) and issubclass(cls, Detector)):
        what = f"a {type(cls).__name__}" if not isinstance(cls, type) else "a class"
        raise PluginError(
            f"{where}: names {what} that is neither a subclass of fdi.Detector nor a DetectorEntry"
        )
    missing = sorted(getattr(cls, "__abstractmethods__", ()))
    if missing:
        raise PluginError(f"{where}: does not define {', '.join(missing)} (see fdi.Detector)")
    _check_signature(cls, "fit", ("z", "dt", "false_alarms_per_hour"), where)
    _check_signature(cls, "update", ("z",), where)
    if cls.engine is None:  # the diagnosis calls reset(rows) through ProtocolDetector
        _check_signature(cls, "reset", ("rows",), where)
    try:
        instance = cls()
    except Exception as e:
        raise PluginError(
            f"{where}: cannot be made without arguments ({type(e).__name__}: {e}); every "
            "__init__ parameter needs a default"
        ) from e
    for p in init_parameters(cls):
        if not hasattr(instance, p):
            raise PluginError(f"{where}: keeps no attribute {p!r} for its parameter {p!r}")
    if not cls.watches or not all(isinstance(w, str) for w in cls.watches):
        raise PluginError(f"{where}: watches must name diagnosis outputs, got {cls.watches!r}")
    return DetectorEntry(
        cls.kind(),
        cls,
        cls.engine or ProtocolDetector,
        tuple(cls.watches),
        cls.statistic_name,
        cls.unit,
        defaults=cls.defaults,
        description=cls.description or (inspect.getdoc(cls) or "").split("\n")[0],
    )


def _admit(item: Any, registry: Registry[DetectorEntry]) -> DetectorEntry:
    """A :class:`DetectorEntry`, or the entry of a class of the detector protocol, checked."""
    entry = item if isinstance(item, DetectorEntry) else entry_of(item)
    for other in registry.entries():
        if other.config is entry.config and other.kind != entry.kind:
            raise PluginError(
                f"detector {entry.kind!r}: {entry.config.__name__} is the configuration of "
                f"{other.kind!r} already"
            )
    return entry


#: The detector kinds, by name, in registration order (the shipped ones first).
DETECTORS: Registry[DetectorEntry] = Registry(
    "detector",
    "fdi.detectors",
    name_of=lambda e: e.kind,
    admit=_admit,
    shipped_in="fdi.detect.kinds",
)


def entry_for_config(config: object) -> DetectorEntry:
    """The entry whose configuration class ``config`` is an instance of.

    Raises:
        TypeError: If no registered kind has this configuration class.
    """
    for entry in DETECTORS.entries():
        if type(config) is entry.config:
            return entry
    raise TypeError(f"not a detector configuration: {config!r}")


def make_detector(
    config: Any,
    *,
    noise: NoiseModel | None = None,
    dt: float = 1e-3,
    name: str | None = None,
) -> BatchDetector:
    """The detector for ``config`` (its kind is the one whose config class it is).

    Args:
        config: A registered kind's configuration.
        noise: Input normalisation (identity when ``None``).
        dt: Sampling period, s.
        name: Name reported in events (default: the kind, e.g. ``"cusum"``).
    """
    entry = entry_for_config(config)
    cls: Any = entry.detector
    return cls(config, noise=noise, dt=dt, name=name if name is not None else entry.kind)
