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
from typing import Any, ClassVar

import numpy as np
from numpy.typing import ArrayLike, NDArray

from fdi.detect.base import BatchDetector, DetectorTrace
from fdi.detect.noise import NoiseModel
from fdi.errors import ConfigError

__all__ = ["Detector", "ProtocolDetector", "init_parameters", "make_instance"]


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
    description: ClassVar[str] = ""
    #: The batched detector the diagnosis runs it as (``None``: :class:`ProtocolDetector`).
    engine: ClassVar[type[BatchDetector] | None] = None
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
        """Return rows ``rows`` of the batch to their state before any sample (default: none).

        Called when the diagnosis restarts some rows (a re-based model); a new
        batch starts from a fresh copy instead (:meth:`clone`), so state may be
        allocated on the first :meth:`update`.
        """

    @classmethod
    def kind(cls) -> str:
        """Its registry name: :attr:`name`, or the class name in snake case."""
        return cls.name or re.sub(r"(?<!^)(?=[A-Z])", "_", cls.__name__).lower()

    @classmethod
    def defaults(cls, ctx: Any) -> dict[str, Any]:
        """Its parameters in a diagnosis from the context (a ``DetectorContext``); default none."""
        return {}

    def batched(
        self, *, noise: NoiseModel | None = None, dt: float = 1e-3, name: str | None = None
    ) -> BatchDetector:
        """The batched detector running it (:attr:`engine`, else :class:`ProtocolDetector`)."""
        engine: Any = type(self).engine or ProtocolDetector
        out: BatchDetector = engine(self, noise=noise, dt=dt, name=name or self.kind())
        return out

    def run(self, z: ArrayLike, dt: float = 1e-3) -> DetectorTrace:
        """Its alarms, statistic and threshold over a whole series ``(n, c)`` or ``(n, B, c)``.

        Args:
            z: The normalised series (NaN: a lost sample).
            dt: Sampling period, s.
        """
        return self.batched(dt=dt).run(z)

    def get_params(self) -> dict[str, Any]:
        """The ``__init__`` parameters and their values (arrays as tuples of floats)."""
        out: dict[str, Any] = {}
        for p in init_parameters(type(self)):
            value = getattr(self, p)
            if isinstance(value, np.ndarray):
                value = tuple(float(v) for v in value.reshape(-1))
            elif isinstance(value, np.generic):
                value = value.item()
            out[p] = value
        return out

    def clone(self) -> Detector:
        """A new detector with the same parameters and no state (sklearn's ``clone``)."""
        return type(self)(**self.get_params())

    def __repr__(self) -> str:
        params = ", ".join(f"{k}={v!r}" for k, v in self.get_params().items())
        return f"{type(self).__name__}({params})"

    def __eq__(self, other: object) -> bool:
        return (
            isinstance(other, Detector)
            and type(other) is type(self)
            and (other.get_params() == self.get_params())
        )

    def __hash__(self) -> int:
        return hash((type(self), tuple(sorted(self.get_params().items()))))


def init_parameters(cls: type) -> tuple[str, ...]:
    """The keyword parameters of ``cls.__init__`` (``self`` and ``*args``/``**kwargs`` left out)."""
    kinds = (inspect.Parameter.POSITIONAL_OR_KEYWORD, inspect.Parameter.KEYWORD_ONLY)
    init = vars(cls).get("__init__") or next(
        vars(c)["__init__"] for c in cls.__mro__ if "__init__" in vars(c)
    )
    params = list(inspect.signature(init).parameters.values())[1:]
    return tuple(p.name for p in params if p.kind in kinds)


def make_instance(cls: type[Detector], options: dict[str, Any], *, key: str = "") -> Detector:
    """``cls(**options)``; an unknown or bad option is a :class:`ConfigError` naming it."""
    known = init_parameters(cls)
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

    Each :meth:`reset` runs a fresh copy of ``config`` (:meth:`Detector.clone`);
    :meth:`restart` calls its :meth:`Detector.reset` on the rows.

    Args:
        config: The (fitted) detector; copies of it run.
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
        self._template = config.clone()
        self.detector = self._template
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
        self.detector = self._template.clone()  # a new batch starts from a fresh copy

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
