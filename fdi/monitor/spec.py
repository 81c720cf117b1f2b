"""What a scenario's diagnosis runs: observers, detectors, calibration, isolation, tolerance.

The ``[diagnosis]`` table of a scenario::

    [diagnosis]
    momentum_gain = 100.0                  # K of the momentum observer, 1/s
    observers = ["momentum", "kalman"]     # from the observer table (fdi.observers.registry)
    detectors = ["threshold", "cusum", {kind = "glr", window = 50}, "chi2"]   # kinds or tables
    primary = "cusum"                      # drives isolation and fault-tolerant control
    false_alarms_per_hour = 1.0            # the false-alarm target
    calibration_margin = 1.0               # thresholds fitted for target / margin
    calibration = "calibration.toml"       # saved thresholds; "" = calibrate from fault-free runs
    calibration_runs = 4                   # fault-free runs a calibration is fitted on
    model = "nominal"                      # observers' model: "nominal", "identified" or a file
    identification_runs = 2                # fault-free runs "identified" is fitted on
    # [diagnosis.identification]: their trajectory and the held-out check
    # (fdi.monitor.identification_spec)
    holdout_runs = 8                       # further fault-free runs `fdi calibrate` checks it on
    calibration_check = true               # refuse a saved set fitted for another scenario
    calibration_motions = "auto"           # thresholds on the "task" or "training" motions
    threshold_check = "warn"               # a threshold > 10x its output's median: "refuse", "off"

    [diagnosis.kalman]
    disturbance_intensity = 1e-3           # (N m)^2/s; "calibrated": fitted on fault-free runs

    [diagnosis.tolerance]
    adapt = true                           # fuzzy PID gains from the diagnosed state
    compensate = true                      # tau <- tau - d_hat after an actuator/external diagnosis
    gain_boost = 2.0                       # largest factor on Kp, Ki of a diagnosed joint
    full_boost_at = 0.1                    # |d_hat| / effort limit at which the boost is full

    [diagnosis.adaptation]                 # online model adaptation (fdi.monitor.adaptation)
    enabled = false

    [diagnosis.normalisation]              # residual / its spread along the motion
    kind = "none"                          # (fdi.monitor.normalise)

    [diagnosis.rebase]                     # keep watching after an isolated fault
    enabled = false                        # (fdi.monitor.rebase)

    [diagnosis.tail]                       # a threshold's tail fit (fdi.detect.tail.TailSpec)
    peaks = 20                             # fewest largest excursion peaks it is fitted to
    margin = 0.0                           # standard errors of its scale added (0: point estimate)

    [diagnosis.training]                   # the fault-free motions a fitted normalisation and
    runs = 4                               # calibration_motions = "training" train on
                                           # (fdi.monitor.training_spec)
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any

from fdi._config import OMIT_DEFAULT
from fdi._fields import validated
from fdi.detect.factory import detector_config_to_dict
from fdi.detect.kinds import SHIPPED
from fdi.detect.protocol import Detector
from fdi.detect.registry import DETECTORS, DetectorContext, entry_for_config
from fdi.detect.tail import TailSpec
from fdi.errors import ConfigError
from fdi.monitor.adaptation import AdaptationSpec
from fdi.monitor.identification_spec import IdentificationSpec
from fdi.monitor.normalise import NormalisationSpec
from fdi.monitor.rebase import RebaseSpec
from fdi.monitor.threshold_sanity import THRESHOLD_CHECKS
from fdi.monitor.training_spec import CALIBRATION_MOTIONS, TrainingSpec
from fdi.observers.kalman import KalmanSpec
from fdi.observers.registry import OBSERVERS, SHIPPED_OBSERVERS

__all__ = [
    "DETECTOR_KINDS",
    "MODEL_IDENTIFIED",
    "MODEL_NOMINAL",
    "REQUIRED_OBSERVERS",
    "VALIDITY",
    "DetectorTable",
    "DiagnosisSpec",
    "ToleranceSpec",
]

#: The detectors a diagnosis runs by default: every shipped kind of the detector
#: table (:mod:`fdi.detect.kinds`); any registered kind may be listed.
DETECTOR_KINDS = tuple(e.kind for e in SHIPPED)
#: The observers every diagnosis runs (isolation and fault tolerance read their
#: outputs); ``diagnosis.observers`` may add registered ones.
REQUIRED_OBSERVERS = tuple(e.name for e in SHIPPED_OBSERVERS)
#: ``diagnosis.model`` for the robot's own URDF model (the default).
MODEL_NOMINAL = "nominal"
#: ``diagnosis.model`` for a model identified on fault-free runs of the scenario's arm.
MODEL_IDENTIFIED = "identified"
#: Name of the measurement validity check (a non-finite sample is an alarm on its joint);
#: it always runs and needs no calibration.
VALIDITY = "validity"


class DetectorTable(dict[str, Any]):
    """One ``diagnosis.detectors`` entry given as a table: its ``kind`` and settings.

    A read-only, hashable table (it is part of a scenario, which groups and keys
    runs), written out as a plain table. A bare kind name is the shorthand for a
    table with the kind's default settings.
    """

    def __init__(self, table: Mapping[str, Any]) -> None:
        super().__init__({k: _frozen(v) for k, v in table.items()})

    @property
    def kind(self) -> str:
        """The detector kind."""
        return str(self["kind"])

    def options(self) -> dict[str, Any]:
        """The settings other than ``kind``."""
        return {k: v for k, v in self.items() if k != "kind"}

    def __hash__(self) -> int:  # type: ignore[override]
        return hash(tuple(sorted(self.items())))

    def _read_only(self, *args: Any, **kwargs: Any) -> Any:
        raise TypeError("a detector table is read-only; build a new one")

    __setitem__ = __delitem__ = update = pop = popitem = clear = setdefault = _read_only

    def __reduce__(self) -> tuple[Any, ...]:  # pickles and copies through __init__
        return (DetectorTable, (dict(self),))

    def __repr__(self) -> str:
        return f"DetectorTable({dict(self)!r})"


def _frozen(value: Any) -> Any:
    return tuple(_frozen(v) for v in value) if isinstance(value, list | tuple) else value


def _detector_item(item: Any, i: int, window: int) -> str | DetectorTable:
    """A ``detectors`` entry checked against the detector table: a kind name or a table."""
    key = f"detectors[{i}]"
    if isinstance(item, str):
        DETECTORS.get(item, key=key)
        return item
    if isinstance(item, Mapping):
        table = DetectorTable(item)
    else:
        try:
            entry_for_config(item)
        except TypeError as e:
            if isinstance(item, Detector):
                raise ConfigError(
                    f"detector {item!r}: its class is not registered; register it "
                    f"(fdi.DETECTORS.register({type(item).__name__})) or pass the object to "
                    "fdi.simulate(scenario, detectors=[...])",
                    key=key,
                ) from e
            raise ConfigError(
                f"expected a detector kind, a table with a 'kind', or a detector "
                f"configuration, got {item!r}",
                key=key,
            ) from e
        table = DetectorTable(detector_config_to_dict(item))
    if "kind" not in table:
        raise ConfigError("required key is missing", key=f"{key}.kind")
    entry = DETECTORS.get(table["kind"], key=f"{key}.kind")
    entry.make_config(DetectorContext(nv=1, window=window), table.options(), key=key)
    return table.kind if not table.options() else table


@validated
@dataclass(frozen=True)
class ToleranceSpec:
    """Fault-tolerant control: what the controller does with the diagnosis.

    Both actions start on a joint once the isolator names an actuator or external
    fault there (see :mod:`fdi.monitor.tolerance` for the laws).

    Attributes:
        adapt: Feed the diagnosed state into the fuzzy PID's gain adaptation: on
            a diagnosed joint, ``Kp`` and ``Ki`` (as the rule base schedules them)
            are multiplied by ``β = 1 + (gain_boost - 1) σ``, with ``σ`` in [0, 1]
            the Kalman disturbance estimate ``|d̂|`` (less 3 standard deviations)
            relative to ``full_boost_at`` times the joint's effort limit.
        compensate: Subtract the Kalman disturbance estimate from the command of
            a diagnosed joint (``tau <- tau - d_hat``).
        gain_boost: Largest factor ``β`` on the proportional and integral gains of
            a diagnosed joint under ``adapt``, >= 1 (1 turns the boost off).
        full_boost_at: Estimated fault torque at which ``β`` reaches
            ``gain_boost``, as a fraction of the joint's effort limit, in (0, 1].
    """

    adapt: bool = False
    compensate: bool = False
    gain_boost: float = 2.0
    full_boost_at: float = 0.1

    def __post_init__(self) -> None:
        for name in ("adapt", "compensate"):
            if not isinstance(getattr(self, name), bool):
                raise ConfigError(f"must be true or false, got {getattr(self, name)!r}", key=name)
        if not (math.isfinite(self.gain_boost) and self.gain_boost >= 1.0):
            raise ConfigError(
                f"must be a finite number >= 1, got {self.gain_boost}", key="gain_boost"
            )
        if not (math.isfinite(self.full_boost_at) and 0.0 < self.full_boost_at <= 1.0):
            raise ConfigError(
                f"must be a fraction of the effort limit in (0, 1], got {self.full_boost_at}",
                key="full_boost_at",
            )

    @property
    def active(self) -> bool:
        """Whether the controller uses the diagnosis at all."""
        return self.adapt or self.compensate


@validated
@dataclass(frozen=True)
class DiagnosisSpec:
    """The diagnosis of a scenario (see the module docstring).

    Attributes:
        enabled: Run observers and detectors; ``None`` (default) runs them when the
            sensors have velocity noise (the Kalman filter's measurement noise).
        momentum_gain: Gain ``K`` of the momentum observer, 1/s (time constant 1/K).
        observers: Observers to run, by name in the observer table
            (:mod:`fdi.observers.registry`); must include :data:`REQUIRED_OBSERVERS`.
        kalman: Disturbance model of the Kalman observer.
        detectors: Detectors to run: each a registered kind's name (its default
            settings) or a table with its ``kind`` and settings (a
            :class:`DetectorTable`; a mapping or a detector configuration is
            turned into one), one per kind. See :attr:`detector_names`.
        primary: The detector whose events drive isolation and tolerance; one of ``detectors``.
        false_alarms_per_hour: False-alarm target per detector, 1/h, > 0: what the
            fault-free runs are held to (a campaign's budget warning checks its
            fault-free hours against it).
        calibration_margin: Factor the thresholds are calibrated below the target,
            >= 1: they are fitted for ``false_alarms_per_hour / calibration_margin``
            (:attr:`calibration_rate`), a margin for the tail fit's extrapolation
            (:data:`fdi.derive.CALIBRATION_MARGIN` on a derived scenario).
        calibration: Saved calibration set (TOML) to reuse; ``""`` calibrates on
            fault-free copies of the scenario before the runs.
        calibration_runs: Fault-free runs of the scenario's length for calibration, >= 1.
        model: The model the observers and the isolator run on: ``"nominal"`` (the
            robot's URDF), a model file written by ``fdi identify``
            (:class:`fdi.identify.IdentifiedModel`: its inertias, and its friction
            subtracted from the torque the observers see), or ``"identified"``: one
            fitted before calibration on ``identification_runs`` fault-free runs of the
            scenario's arm following an excitation trajectory, and refused when it
            predicts held-out motions worse than the URDF (``identification``; see
            :mod:`fdi.sim.identification`). The controller always keeps the nominal model.
        identification_runs: Fault-free runs ``model = "identified"`` is fitted on, >= 1.
        identification: Their trajectory and length, and the held-out check
            (:class:`~fdi.monitor.identification_spec.IdentificationSpec`).
        holdout_runs: Further fault-free runs (new noise seeds, the same arm) on which
            ``fdi calibrate`` counts each calibrated detector's false alarms, >= 0.
        calibration_check: Refuse a saved ``calibration`` fitted for another scenario
            (robot, period, sensors, plant, model, detectors); ``false`` uses it as it is.
        chi2_window: Samples summed by the χ² test on the NIS, >= 1.
        min_separation: Shortest gap between two events of a detector on a joint, s.
        isolation_delay: Time after a detection the isolator waits for, s (its window).
        grace: Settling margin after a fault's active window, s: an alarm there is a late
            alarm, neither a detection nor a false alarm (fdi.analysis.scoring).
        tolerance: Fault-tolerant control options.
        adaptation: Online adaptation of the model's friction and offset
            (:mod:`fdi.monitor.adaptation`).
        normalisation: Normalisation of the residual by its spread along the motion
            (:mod:`fdi.monitor.normalise`).
        rebase: Re-basing on an isolated persistent fault (:mod:`fdi.monitor.rebase`).
        compiled: Step the Kalman observer and the detectors with their compiled
            kernels (numba; compiled once and cached on disk, loaded when the first
            diagnosis is built: :mod:`fdi.monitor.compiled`); ``false`` runs the numpy
            reference. The detectors agree bit for bit, the Kalman observer too on arms
            of up to 2 joints, and up to rounding in ``S^-1`` on larger ones.
        calibration_motions: What a fitted calibration's fault-free copies follow:
            ``"task"``, the scenario's trajectory (``calibration_runs`` copies), or
            ``"training"``, the training motions (``training.runs`` copies of each);
            ``"auto"``: ``"training"`` with a normalisation left to the fit (whose
            training runs then serve both), else ``"task"`` (:attr:`calibrates_on_training`).
        threshold_check: What the fit does with a calibrated threshold above
            :data:`~fdi.monitor.threshold_sanity.DEFAULT_FACTOR` times the median of its
            output's channels (:func:`~fdi.monitor.threshold_sanity.review_thresholds`):
            ``"warn"``, ``"refuse"`` (a :class:`~fdi.errors.ThresholdOutlierError`) or
            ``"off"``.
        training: The fault-free training motions of a fitted normalisation and of
            ``calibration_motions = "training"`` (:mod:`fdi.monitor.training_spec`).
        tail: How a calibration extrapolates a threshold beyond its data: the tail
            fit's fewest peaks and its margin in standard errors
            (:class:`~fdi.detect.tail.TailSpec`).
    """

    enabled: bool | None = None
    momentum_gain: float = 100.0
    observers: tuple[str, ...] = REQUIRED_OBSERVERS
    kalman: KalmanSpec = field(default_factory=KalmanSpec)
    detectors: tuple[Any, ...] = DETECTOR_KINDS
    primary: str = "cusum"
    false_alarms_per_hour: float = 1.0
    calibration_margin: float = field(default=1.0, metadata={OMIT_DEFAULT: True})
    calibration: str = ""
    calibration_runs: int = 4
    model: str = MODEL_NOMINAL
    identification_runs: int = 2
    identification: IdentificationSpec = field(default_factory=IdentificationSpec)
    holdout_runs: int = 8
    calibration_check: bool = True
    chi2_window: int = 20
    min_separation: float = 0.05
    isolation_delay: float = 0.05
    grace: float = 0.2
    tolerance: ToleranceSpec = field(default_factory=ToleranceSpec)
    adaptation: AdaptationSpec = field(default_factory=AdaptationSpec)
    normalisation: NormalisationSpec = field(default_factory=NormalisationSpec)
    rebase: RebaseSpec = field(default_factory=RebaseSpec)
    compiled: bool = True
    calibration_motions: str = "auto"
    threshold_check: str = field(default="warn", metadata={OMIT_DEFAULT: True})
    training: TrainingSpec = field(default_factory=TrainingSpec)
    tail: TailSpec = field(default_factory=TailSpec)

    def __post_init__(self) -> None:
        if self.calibration_motions not in CALIBRATION_MOTIONS:
            raise ConfigError(
                f"unknown value {self.calibration_motions!r}; valid: "
                f"{', '.join(CALIBRATION_MOTIONS)}",
                key="calibration_motions",
            )
        if self.threshold_check not in THRESHOLD_CHECKS:
            raise ConfigError(
                f"unknown value {self.threshold_check!r}; valid: {', '.join(THRESHOLD_CHECKS)}",
                key="threshold_check",
            )
        for name in ("momentum_gain", "false_alarms_per_hour", "isolation_delay"):
            value = getattr(self, name)
            if not (math.isfinite(value) and value > 0):
                raise ConfigError(f"must be a finite number > 0, got {value}", key=name)
        margin = self.calibration_margin
        if isinstance(margin, bool) or not (math.isfinite(margin) and margin >= 1):
            raise ConfigError(
                f"must be a finite factor >= 1 (thresholds fitted for false_alarms_per_hour "
                f"/ calibration_margin), got {margin!r}",
                key="calibration_margin",
            )
        for name in ("min_separation", "grace"):
            value = getattr(self, name)
            if not (math.isfinite(value) and value >= 0):
                raise ConfigError(f"must be a finite number >= 0 s, got {value}", key=name)
        if not isinstance(self.model, str) or not self.model.strip():
            raise ConfigError(
                f"must be {MODEL_NOMINAL!r}, {MODEL_IDENTIFIED!r} or the path of a model file "
                f"(.toml, from `fdi identify`), got {self.model!r}",
                key="model",
            )
        for name in ("calibration_runs", "identification_runs", "chi2_window"):
            if getattr(self, name) < 1:
                raise ConfigError(f"must be an integer >= 1, got {getattr(self, name)}", key=name)
        if self.holdout_runs < 0:
            raise ConfigError(
                f"must be an integer >= 0, got {self.holdout_runs}", key="holdout_runs"
            )
        for i, name in enumerate(self.observers):
            OBSERVERS.get(name, key=f"observers[{i}]")
        missing = [o for o in REQUIRED_OBSERVERS if o not in self.observers]
        if missing or len(set(self.observers)) != len(self.observers):
            raise ConfigError(
                f"must list each observer once and include {', '.join(REQUIRED_OBSERVERS)}; got "
                f"{list(self.observers)}",
                key="observers",
            )
        if isinstance(self.detectors, str | Mapping) or not self.detectors:
            raise ConfigError(
                f"needs an array of at least one detector; valid: {', '.join(DETECTOR_KINDS)}",
                key="detectors",
            )
        items = tuple(_detector_item(d, i, self.chi2_window) for i, d in enumerate(self.detectors))
        object.__setattr__(self, "detectors", items)
        names = self.detector_names
        if len(set(names)) != len(names):
            raise ConfigError(f"lists a detector twice: {list(names)}", key="detectors")
        if self.primary not in names:
            raise ConfigError(
                f"{self.primary!r} is not among the detectors {list(names)}", key="primary"
            )
        if self.rebase.enabled and self.rebase.delay <= self.isolation_delay:
            raise ConfigError(
                f"must be longer than isolation_delay = {self.isolation_delay} s (the fault is "
                f"estimated after it is isolated), got {self.rebase.delay}",
                key="rebase.delay",
            )

    def plain(self) -> DiagnosisSpec:
        """A copy with the plain residual evaluation: the robust options off.

        ``adaptation``, ``normalisation``, ``rebase``, ``calibration_motions``,
        ``training`` and ``tail`` at their defaults, the rest as it is: the detectors
        watch the fixed model's momentum residual as it is, calibrated on the task's
        copies (the tail's fewest peaks are sized to the training runs' length, so they
        go back with them). The shipped bases turn the robust options on
        (``docs/robustness.md``).
        """
        return dataclasses.replace(
            self,
            adaptation=AdaptationSpec(),
            normalisation=NormalisationSpec(),
            rebase=RebaseSpec(),
            calibration_motions="auto",
            training=TrainingSpec(),
            tail=TailSpec(),
        )

    @property
    def calibration_rate(self) -> float:
        """False alarms per hour the thresholds are fitted for: the target over the margin."""
        return self.false_alarms_per_hour / self.calibration_margin

    @property
    def calibrates_on_training(self) -> bool:
        """Whether a fitted calibration runs on the training motions (``calibration_motions``)."""
        if self.calibration_motions == "auto":
            return self.normalisation.to_fit
        return self.calibration_motions == "training"

    @property
    def detector_names(self) -> tuple[str, ...]:
        """The kind of each detector, in order (also its name in events and calibrations)."""
        return tuple(d if isinstance(d, str) else d.kind for d in self.detectors)

    def detector_options(self, name: str) -> dict[str, Any]:
        """The settings a ``detectors`` table gives detector ``name`` (``{}`` for a bare name)."""
        for d in self.detectors:
            if d == name:
                return {}
            if isinstance(d, DetectorTable) and d.kind == name:
                return d.options()
        raise KeyError(name)
