"""The detector protocol: a detector of your own is one class.

A detector watches ``c`` channels of the diagnosis (the normalised momentum
residual of each joint, by default) in ``B`` runs at once. Its parameters are
its ``__init__`` keywords; :meth:`Detector.fit` sets what it fits (its
threshold) from fault-free data; :meth:`Detector.update` turns one sample
``z (B, c)`` into the decision statistic ``s (B, c)``, and a channel is in alarm
where ``s > threshold``::

    class AbsAbove(fdi.Detector):
        \"\"\"Alarm while |z| > h; fit: h = margin · max |z| of the fault-free data.\"\"\"

        name, watches, statistic_name, unit = "abs_above", ("residual",), "|z|", "σ"

        def __init__(self, threshold: float = math.inf, margin: float = 1.2) -> None:
            self.threshold, self.margin = threshold, margin

        def fit(self, z, dt, false_alarms_per_hour):
            self.threshold = self.margin * float(np.nanmax(np.abs(z)))
            return self

        def update(self, z):
            return np.abs(z)

An instance runs as it is (``fdi.simulate(s, detectors=[AbsAbove(margin=1.5)])``)
and the class registers by its :attr:`~Detector.name` for scenario files, the
command line and entry points (``fdi.DETECTORS.register(AbsAbove)``), where the
table's keys are its parameters: ``detectors = [{kind = "abs_above", margin = 1.5}]``.

The toolkit normalises each channel, ``z = (r - offset) / scale`` with the
median and ``1.4826 · MAD`` of the fault-free series (:class:`NoiseModel`),
before :meth:`~Detector.fit` and :meth:`~Detector.update` see it, and fits a
copy of the detector (:meth:`Detector.clone`) in the calibration, where the
fitted parameters (:meth:`Detector.get_params`) are stored and read back. So
what :meth:`~Detector.fit` fits must be ``__init__`` parameters, as
``threshold`` is above. :class:`ProtocolDetector` runs an instance where the
diagnosis runs a batched detector (:class:`~fdi.detect.base.BatchDetector`).
"""

from __future__ import annotations

import abc
import inspect
import math
import re
from typing import TYPE_CHECKING, Any, ClassVar

import numpy as np
from numpy.typing import ArrayLike, NDArray

from fdi.detect.base import BatchDetector
from fdi.detect.noise import NoiseModel, as_series
from fdi.errors import ConfigError, PluginError

if TYPE_CHECKING:
    from fdi.detect.record import Calibration, CalibrationTarget
    from fdi.detect.registry import DetectorEntry

__all__ = ["Detector", "ProtocolDetector", "entry_of", "fit_protocol"]


class Detector(abc.ABC):
    """A change detector written as one class (see the module docstring).

    Class attributes:
        name: Its name in scenario files, events and calibration files (default:
            the class name in snake case).
        watches: The diagnosis outputs it watches, concatenated channel-wise
            (``("residual",)``: the momentum residual, one channel per joint).
        statistic_name: Name of its statistic, for the log and listings.
        unit: Unit of its statistic.

    Attributes:
        threshold: ``h``: alarm where the statistic exceeds it; one value for every
            channel or one per channel ``(c,)``, set by :meth:`fit`.
    """

    name: ClassVar[str] = ""
    watches: ClassVar[tuple[str, ...]] = ("residual",)
    statistic_name: ClassVar[str] = "statistic"
    unit: ClassVar[str] = "1"
    threshold: float | NDArray[np.float64] | tuple[float, ...] = math.inf

    @abc.abstractmethod
    def fit(self, z: NDArray[np.float64], dt: float, false_alarms_per_hour: float) -> Detector:
        """Fit the detector (its threshold) on fault-free data; returns ``self``.

        Args:
            z: The normalised fault-free series ``(n, B, c)`` (NaN: a lost sample).
            dt: Sampling period, s.
            false_alarms_per_hour: The scenario's target, summed over the channels, 1/h.
        """

    @abc.abstractmethod
    def update(self, z: NDArray[np.float64]) -> ArrayLike:
        """The statistic ``(B, c)`` after the normalised sample ``z (B, c)``.

        ``z`` is overwritten by the next sample: copy what you keep.
        """

    def reset(self, rows: NDArray[np.intp]) -> None:  # noqa: B027 (stateless by default)
        """Return rows ``rows`` of the batch to the state before any sample (default: none)."""

    @classmethod
    def kind(cls) -> str:
        """Its registry name: :attr:`name`, or the class name in snake case."""
        return cls.name or re.sub(r"(?<!^)(?=[A-Z])", "_", cls.__name__).lower()

    def get_params(self) -> dict[str, Any]:
        """The ``__init__`` parameters and their values (arrays as tuples of floats)."""
        out: dict[str, Any] = {}
        for p in _init_parameters(type(self)):
            value = getattr(self, p)
            if isinstance(value, np.ndarray):
                value = tuple(float(v) for v in value.reshape(-1))
            elif isinstance(value, np.generic):
                value = value.item()
            out[p] = value
        return out

    def clone(self) -> Detector:
        """A new, unfitted-state detector with the same parameters."""
        return type(self)(**self.get_params())

    def __repr__(self) -> str:
        params = ", ".join(f"{k}={v!r}" for k, v in self.get_params().items())
        return f"{type(self).__name__}({params})"

    def __eq__(self, other: object) -> bool:
        return type(other) is type(self) and other.get_params() == self.get_params()  # type: ignore[attr-defined]

    def __hash__(self) -> int:
        return hash((type(self), tuple(sorted(self.get_params().items()))))


def _init_parameters(cls: type) -> tuple[str, ...]:
    """The keyword parameters of ``cls.__init__`` (``self`` and ``*args``/``**kwargs`` left out)."""
    kinds = (inspect.Parameter.POSITIONAL_OR_KEYWORD, inspect.Parameter.KEYWORD_ONLY)
    params = list(inspect.signature(cls.__init__).parameters.values())[1:]
    return tuple(p.name for p in params if p.kind in kinds)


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
    from fdi.detect.registry import DetectorEntry

    where = (
        f"detector {cls.__module__}.{cls.__qualname__}"
        if isinstance(cls, type)
        else f"detector {cls!r}"
    )
    if not (isinstance(cls, type) and issubclass(cls, Detector)):
        what = f"a {type(cls).__name__}" if not isinstance(cls, type) else "a class"
        raise PluginError(
            f"{where}: names {what} that is neither a subclass of fdi.Detector nor a "
            "DetectorEntry"
        )
    missing = sorted(getattr(cls, "__abstractmethods__", ()))
    if missing:
        raise PluginError(f"{where}: does not define {', '.join(missing)} (see fdi.Detector)")
    _check_signature(cls, "fit", ("z", "dt", "false_alarms_per_hour"), where)
    _check_signature(cls, "update", ("z",), where)
    _check_signature(cls, "reset", ("rows",), where)
    try:
        instance = cls()
    except Exception as e:
        raise PluginError(
            f"{where}: cannot be made without arguments ({type(e).__name__}: {e}); every "
            "__init__ parameter needs a default"
        ) from e
    for p in _init_parameters(cls):
        if not hasattr(instance, p):
            raise PluginError(f"{where}: keeps no attribute {p!r} for its parameter {p!r}")
    if not cls.watches or not all(isinstance(w, str) for w in cls.watches):
        raise PluginError(f"{where}: watches must name diagnosis outputs, got {cls.watches!r}")
    return DetectorEntry(
        cls.kind(),
        cls,
        ProtocolDetector,
        tuple(cls.watches),
        cls.statistic_name,
        cls.unit,
        fit=fit_protocol,
        description=(inspect.getdoc(cls) or "").split("\n")[0],
    )


def make_instance(cls: type[Detector], options: dict[str, Any], *, key: str = "") -> Detector:
    """``cls(**options)``; an unknown or bad option is a :class:`ConfigError` naming it."""
    known = _init_parameters(cls)
    prefix = f"{key}." if key else ""
    for name in options:
        if name not in known:
            raise ConfigError(
                f"unknown key {name!r}; valid: {', '.join(known) or 'none'}", key=prefix + name
            )
    try:
        return cls(**options)
    except (TypeError, ValueError) as e:
        raise ConfigError(f"{cls.kind()}: {e}", key=key) from e


class ProtocolDetector(BatchDetector):
    """A :class:`Detector` run as a batched detector of the diagnosis.

    Args:
        config: The (fitted) detector; a copy of it runs (:meth:`Detector.clone`).
        noise: Input normalisation (identity when ``None``).
        dt: Sampling period, s.
        name: Name reported in events (default: its kind).
    """

    kind = "protocol"

    def __init__(
        self,
        config: Detector,
        *,
        noise: NoiseModel | None = None,
        dt: float = 1e-3,
        name: str | None = None,
    ) -> None:
        super().__init__(noise=noise, dt=dt, name=name if name is not None else config.kind())
        self.detector = config.clone()
        self._h = np.zeros(0)

    @property
    def threshold(self) -> NDArray[np.float64]:
        """``h`` per channel ``(c,)``."""
        return self._h.copy()

    def _reset_state(self) -> None:
        h = np.asarray(self.detector.threshold, dtype=np.float64).reshape(-1)
        if h.size not in (1, self.nv):
            raise ValueError(
                f"detector {self.name!r}: threshold has {h.size} values for {self.nv} channels"
            )
        self._h = np.broadcast_to(h, (self.nv,)).copy()
        self.detector.reset(np.arange(self.batch))

    def restart(self, rows: ArrayLike) -> None:
        """Return rows ``rows`` to a fresh state (:meth:`Detector.reset`)."""
        idx = np.asarray(rows, dtype=np.intp).reshape(-1)
        if idx.size:
            self.detector.reset(idx)
            self._stat[idx] = 0.0

    def _step(self, z: NDArray[np.float64]) -> NDArray[np.bool_]:
        s = np.asarray(self.detector.update(z), dtype=np.float64)
        if s.shape != z.shape:
            raise ValueError(
                f"detector {self.name!r}: update returned shape {s.shape}, expected {z.shape}"
            )
        self._stat[...] = s
        return self._stat > self._h


def fit_protocol(
    residuals: Any,
    detector: Any,
    *,
    dt: float,
    target: CalibrationTarget | None,
    robot: str = "",
    joint_names: tuple[str, ...] = (),
    source: str = "",
    quantum: ArrayLike | None = None,
) -> Calibration:
    """The calibration of a protocol detector: the noise, then its own :meth:`~Detector.fit`.

    The noise model is the median and ``1.4826 · MAD`` of each channel (the mean
    and standard deviation when ``target.robust`` is false); a copy of
    ``detector`` is fitted on the normalised series, then run on it, and the
    alarms it raises there give the recorded rate.

    Raises:
        PluginError: If its ``fit`` does not return the detector (or ``None``).
    """
    from fdi.detect.events import alarm_onsets
    from fdi.detect.record import Calibration, CalibrationData, CalibrationMethod
    from fdi.detect.record import CalibrationTarget as Target

    target = target if target is not None else Target()
    x = as_series(residuals, name="residuals")
    n, runs, nv = x.shape
    noise = NoiseModel.fit(x, robust=target.robust, quantum=quantum)
    z = noise.normalise(x)
    fitted = detector.clone()
    out = fitted.fit(z, dt, target.false_alarms_per_hour)
    if out is not None and out is not fitted:
        raise PluginError(f"detector {fitted.kind()!r}: fit must return self, got {out!r}")
    trace = ProtocolDetector(fitted, dt=dt).run(z)
    alarms = int(alarm_onsets(trace.alarms, trace.t).sum())
    hours = n * runs * dt / 3600.0
    zc = z - np.nanmean(z, axis=0)
    rho = np.nansum(zc[1:] * zc[:-1], axis=(0, 1)) / np.nansum(zc * zc, axis=(0, 1))
    data = CalibrationData(
        dt=dt,
        n_samples=n,
        n_runs=runs,
        hours=hours,
        autocorrelation=tuple(float(r) for r in rho),
        max_statistic=float(np.nanmax(trace.statistic)),
        alarms=alarms,
        source=source,
    )
    return Calibration(
        detector=fitted.clone(),
        noise=noise,
        method=CalibrationMethod.EMPIRICAL,
        false_alarms_per_hour=alarms / hours,
        target=target,
        data=data,
        robot=robot,
        joint_names=tuple(joint_names),
    )
