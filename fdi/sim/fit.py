"""``fdi.fit``: a scenario's diagnosis fitted on fault-free copies of it, cached by one fingerprint.

:func:`fit` returns a :class:`~fdi.sim.fitted.Fitted` for a scenario, made in
this order (each part on fault-free copies of the scenario's physical arm):

1. the observers' model: ``diagnosis.model = "identified"`` fits one
   (:func:`fdi.sim.identification.fit_model`), a path reads that file, and
   ``"nominal"`` keeps the robot's URDF model (``None``);
2. the Kalman intensity: ``disturbance_intensity = "calibrated"`` fits it on that
   model (:func:`fdi.sim.calibration_kalman.fit_intensity`), a number is kept;
3. the motion normalisation: ``[diagnosis.normalisation] kind = "motion"``
   without coefficients fits them on fault-free runs of the training motions
   (``[diagnosis.training]``, :mod:`fdi.sim.training`); given ones are kept;
4. the detector calibration: the set ``diagnosis.calibration`` names (checked
   against the scenario), else a fit on ``diagnosis.calibration_runs`` copies
   whose observers run on that model and intensity
   (:func:`fdi.sim.calibration.fit_calibration`), or with
   ``calibration_motions = "training"`` (``"auto"``, the default, when the
   normalisation is left to the fit) on the union of the training motions' runs
   (:func:`fdi.sim.training.calibrate_training`).

:class:`Fitter` makes each fit once per :attr:`~fdi.sim.fitted.Fitted.fingerprint`
in one call (the scenarios of a family share the fit of the first of them) and
keeps it in the disk cache (:class:`FitCache`) when it fits anything
(:func:`fits_anything`; a fit that only reads the files a scenario names is not
cached): one ``<fingerprint>-<seed>-<source>.json``
file per fit in the ``fits`` folder of the cache folder
(:func:`fdi.sim.disk_cache.default_cache_dir`). The seed is in the file's name
because the calibration's copies draw their noise from it, and the source digest
(:func:`fdi._source_digest.source_digest`) because other code may fit otherwise:
a cached fit is exactly the one this build would make for the scenario.
"""

from __future__ import annotations

import dataclasses
import logging
import warnings
from pathlib import Path
from typing import Any

import numpy as np

from fdi._source_digest import source_digest
from fdi._version import __version__
from fdi.detect.calibration_set import CalibrationSet
from fdi.detect.events import alarm_onsets
from fdi.detect.rates import RateEstimate
from fdi.errors import ConfigError, FdiError, ShortDataError
from fdi.monitor.spec import MODEL_IDENTIFIED, MODEL_NOMINAL
from fdi.monitor.threshold_sanity import review_thresholds
from fdi.monitor.wiring import detector_slots, stack, warmup_steps
from fdi.observers.kalman import CALIBRATED
from fdi.scenario import Scenario
from fdi.sim.calibration import Calibrator
from fdi.sim.calibration_kalman import IntensityFit, intensity_seeds, resolve_intensity
from fdi.sim.disk_cache import default_cache_dir
from fdi.sim.fitted import Fitted, fit_fingerprint, fit_record, load_fitted
from fdi.sim.holdout import copy_seeds, fault_free_outputs
from fdi.sim.identification import Identifier
from fdi.sim.identification import copy_seeds as identification_seeds
from fdi.sim.prepare import RobotCache, load_model
from fdi.sim.sections import SectionsKey
from fdi.sim.training import fit_on_training, training_fingerprint

__all__ = [
    "FitCache",
    "Fitter",
    "calibrate_scenario",
    "calibration_scenario",
    "check_holdout_length",
    "default_fit_dir",
    "fit",
    "fits_anything",
    "holdout_rates",
]

log = logging.getLogger("fdi.fit")


def default_fit_dir() -> Path:
    """The fit cache folder: ``fits`` in the cache folder."""
    return default_cache_dir() / "fits"


class FitCache:
    """Fits on disk, one ``<fingerprint>-<seed>-<source>.json`` each.

    Args:
        folder: The folder (default: :func:`default_fit_dir`, read when used).

    Attributes:
        hits: Fits read from the folder so far.
        writes: Fits written so far.
    """

    def __init__(self, folder: str | Path | None = None) -> None:
        self._folder = Path(folder) if folder is not None else None
        self.hits = 0
        self.writes = 0

    @property
    def folder(self) -> Path:
        """The cache folder."""
        return self._folder if self._folder is not None else default_fit_dir()

    def path(self, key: str) -> Path:
        """The file of cache key ``key``."""
        return self.folder / f"{key}.json"

    def get(self, key: str, fp: str) -> Fitted | None:
        """The fit cached under ``key`` for fingerprint ``fp``, or ``None``.

        ``None`` also for a file that does not read or records another
        fingerprint, with a warning (the caller refits and overwrites it).
        """
        path = self.path(key)
        if not path.is_file():
            return None
        try:
            got = load_fitted(path)
        except (FdiError, OSError, ValueError) as e:
            warnings.warn(
                f"ignoring the unreadable cached fit {path} ({e}); fitting it anew",
                RuntimeWarning,
                stacklevel=3,
            )
            return None
        if got.fingerprint != fp:
            warnings.warn(
                f"ignoring the cached fit {path}: it records fingerprint {got.fingerprint!r}; "
                "fitting it anew",
                RuntimeWarning,
                stacklevel=3,
            )
            return None
        self.hits += 1
        return got

    def put(self, key: str, fitted: Fitted) -> Path | None:
        """Write ``fitted`` under ``key`` (atomically); ``None`` if the folder is not writable."""
        try:
            path = fitted.save(self.path(key))
        except OSError as e:
            warnings.warn(
                f"could not write the fit cache {self.folder} ({e})", RuntimeWarning, stacklevel=3
            )
            return None
        self.writes += 1
        return path


#: The scenario's fields its fit does not depend on (:func:`fdi.sim.fitted.fit_record`).
_NOT_FITTED_ON = frozenset({"name", "seed", "faults"})


class Fitter:
    """The fit of each scenario (see the module docstring).

    Args:
        robots: Robot cache to load through.
        cache: Read and write the disk cache (:class:`FitCache`); ``False`` refits.

    Attributes:
        fits: Fits made (not found in this call or the cache) so far.
        cache: The disk cache, or ``None``.
    """

    def __init__(self, robots: RobotCache | None = None, *, cache: bool = True) -> None:
        self.robots = robots if robots is not None else RobotCache()
        self.cache = FitCache() if cache else None
        self.fits = 0
        self._done: dict[str, Fitted] = {}
        self._same: dict[SectionsKey, Fitted] = {}

    def __call__(self, scenario: Scenario) -> Fitted:
        """The fit of ``scenario``: from this call, the disk cache, or new.

        A calibration with a threshold far above its output's other channels is
        warned about, or refused, as ``diagnosis.threshold_check`` says
        (:func:`fdi.monitor.threshold_sanity.review_thresholds`).

        Raises:
            FdiError: A fit that fails (every copy diverged, an identification
                refused, a saved calibration of another scenario, a threshold
                outlier with ``threshold_check = "refuse"``), naming the key.
        """
        # a copy that differs in its name, seed or faults only has the same record
        same = SectionsKey(scenario, _NOT_FITTED_ON)
        if same in self._same:
            return self._same[same]
        record = fit_record(scenario)
        fp = fit_fingerprint(record)
        if fp not in self._done:
            # a scenario that names every part (a model file or the URDF, a number, a
            # saved set) is read, not fitted: nothing to cache
            cache = self.cache if fits_anything(scenario, record) else None
            key = f"{fp}-{scenario.seed:x}-{source_digest()}"
            got = cache.get(key, fp) if cache is not None else None
            if got is None:
                got = _fit(scenario, self.robots, record, fp)
                self.fits += 1
                if cache is not None:
                    cache.put(key, got)
            if got.calibration is not None:  # a fit's or a file's thresholds, as the spec says
                spec = scenario.diagnosis
                review_thresholds(got.calibration, spec.threshold_check, source=scenario.name)
            self._done[fp] = got
        self._same[same] = self._done[fp]
        return self._done[fp]


def fits_anything(scenario: Scenario, record: dict[str, Any] | None = None) -> bool:
    """Whether ``scenario``'s fit fits a part on fault-free copies (else it only reads files).

    That is a diagnosed scenario with ``"identified"``, ``"calibrated"``, a motion
    normalisation without coefficients, or no ``diagnosis.calibration``.
    """
    diagnosed = fit_record(scenario)["diagnosed"] if record is None else record["diagnosed"]
    spec = scenario.diagnosis
    return bool(diagnosed) and (
        spec.model == MODEL_IDENTIFIED
        or spec.kalman.disturbance_intensity == CALIBRATED
        or spec.normalisation.to_fit
        or not spec.calibration
    )


def fit(scenario: Scenario | str, *, cache: bool = True) -> Fitted:
    """Fit a scenario's diagnosis: observers' model, Kalman intensity, detector calibration.

    Args:
        scenario: A :class:`fdi.Scenario`, or a shipped scenario name or path.
        cache: Take the fit from, and save a new one to, the disk cache
            (:class:`FitCache`); ``False`` refits and writes nothing.

    Returns:
        The fit, for :func:`fdi.simulate` (``fitted=``) and :meth:`Fitted.save`.

    Raises:
        FdiError: On an invalid scenario or a fit that fails, naming the key.
    """
    s = scenario if isinstance(scenario, Scenario) else Scenario.load(str(scenario))
    return Fitter(cache=cache)(s)


def calibration_scenario(scenario: Scenario | str, runs: int | None = None) -> Scenario:
    """The scenario whose fit calibrates ``scenario``'s detectors anew.

    Its ``diagnosis.calibration`` emptied (a fit, not a saved set) and, given
    ``runs``, ``diagnosis.calibration_runs`` set to it.
    """
    s = scenario if isinstance(scenario, Scenario) else Scenario.load(str(scenario))
    diag = dataclasses.replace(s.diagnosis, calibration="")
    if runs is not None:
        diag = dataclasses.replace(diag, calibration_runs=runs)
    return s.replace(diagnosis=diag)


def calibrate_scenario(
    scenario: Scenario | str, runs: int | None = None, *, cache: bool = True
) -> CalibrationSet:
    """Fit a scenario's detectors on fault-free copies of it: its fit's calibration.

    Args:
        scenario: A :class:`fdi.Scenario`, or a shipped scenario name or path.
        runs: Fault-free runs (default: the scenario's ``diagnosis.calibration_runs``).
        cache: Read and write the fit cache (:class:`FitCache`); ``False`` refits.

    Raises:
        ConfigError: The scenario runs no diagnosis, or its fit fails.
    """
    s = calibration_scenario(scenario, runs)
    fitted = fit(s, cache=cache)
    if fitted.calibration is None:
        raise ConfigError(
            "the scenario runs no diagnosis: nothing to calibrate",
            key="diagnosis.enabled",
            source=s.name,
        )
    return fitted.calibration


def holdout_rates(
    scenario: Scenario | str,
    cal: CalibrationSet,
    runs: int | None = None,
    *,
    robots: RobotCache | None = None,
    cache: bool = True,
    fitted: Fitted | None = None,
) -> dict[str, RateEstimate]:
    """Count each calibrated detector's false alarms on fault-free runs it was not fitted on.

    The held-out copies are those of :func:`~fdi.sim.holdout.fault_free_outputs` with
    ``holdout``: the same arm, trajectory and sensors, new noise seeds, the observers
    on the fit's model and Kalman intensity. Each detector runs (offline, which gives
    the loop's alarms) on its input after the observer warm-up, and its alarm onsets
    are counted over every channel.

    Args:
        scenario: The scenario (or a shipped name or path) the set was fitted for.
        cal: The calibration set.
        runs: Held-out runs (default: the scenario's ``diagnosis.holdout_runs``), >= 1.
        robots: Robot cache to load through.
        cache: Read and write the fit cache when ``fitted`` is not given.
        fitted: The scenario's fit (default: :func:`fit`).

    Returns:
        Detector name -> its alarm count and the fault-free hours it was counted on.
    """
    s = scenario if isinstance(scenario, Scenario) else Scenario.load(str(scenario))
    spec = s.diagnosis
    n_runs = spec.holdout_runs if runs is None else runs
    if n_runs < 1:
        raise ConfigError(f"must be >= 1, got {n_runs}", key="diagnosis.holdout_runs")
    check_holdout_length(s)
    k0 = warmup_steps(spec, s.dt)
    robots = robots if robots is not None else RobotCache()
    if fitted is None:
        fitted = Fitter(robots, cache=cache)(s)
    else:
        fitted.check(s)
    series, n_ok, _ = fault_free_outputs(s, robots, n_runs, holdout=True, fitted=fitted)
    nominal = robots(s.robot, options=s.robot_options)
    warm = {name: a[k0:] for name, a in series.items()}
    n = next(iter(warm.values())).shape[0]
    hours = n * n_ok * s.dt / 3600.0
    out = {}
    for slot in detector_slots(spec, nominal.nv, tuple(nominal.joint_names)):
        trace = cal.detectors[slot.name].make_detector().run(stack(slot, warm))
        alarms = int(np.count_nonzero(alarm_onsets(trace.alarms, trace.t)))
        out[slot.name] = RateEstimate(alarms=alarms, hours=hours)
    return out


def check_holdout_length(scenario: Scenario) -> None:
    """Refuse held-out runs of ``scenario`` that end before its detectors watch.

    Raises:
        ShortDataError: The run ends within the warm-up (:func:`warmup_steps`: five
            observer time constants, or ``diagnosis.adaptation.settle`` with the
            adaptation on), naming both lengths.
    """
    k0 = warmup_steps(scenario.diagnosis, scenario.dt)
    if scenario.n_steps <= k0:
        raise ShortDataError(
            f"held-out runs of {scenario.duration:g} s end within the {k0 * scenario.dt:g} s "
            "before the detectors watch (5 / momentum_gain, or diagnosis.adaptation.settle "
            "with the adaptation on): no time to count false alarms on; make the runs longer",
            key="duration",
            source=scenario.name,
        )


def _fit(scenario: Scenario, robots: RobotCache, record: dict[str, Any], fp: str) -> Fitted:
    """Fit ``scenario`` (see the module docstring); nothing is read from or written to a cache."""
    provenance: dict[str, Any] = {
        "scenario": scenario.name,
        "seed": scenario.seed,
        "package_version": __version__,
    }
    if not record["diagnosed"]:
        return Fitted(fp, record, False, provenance=provenance)
    if fits_anything(scenario, record):
        log.info("fitting the diagnosis of %r on fault-free copies of it", scenario.name)
    spec = scenario.diagnosis
    nominal = robots(scenario.robot, options=scenario.robot_options)
    # the stages hand on a private copy whose model is a file and intensity a number
    identifier = Identifier(robots)  # its model file lives in a folder it removes
    resolved = identifier(scenario)
    model = None
    if resolved.diagnosis.model != MODEL_NOMINAL:
        model = load_model(resolved.diagnosis.model, nominal, source=scenario.name)
    provenance["model"] = _model_provenance(scenario, model)
    resolved, intensity_fit = resolve_intensity(resolved, robots)
    provenance["intensity"] = _intensity_provenance(resolved, intensity_fit)
    intensity = resolved.diagnosis.kalman.disturbance_intensity
    if isinstance(intensity, str):  # the fitter leaves no sentinel behind
        raise RuntimeError(f"unresolved Kalman intensity {intensity!r}")
    # the training motions: a normalisation left to the fit, thresholds across motions
    observers = Fitted(fp, record, True, model=model, intensity=intensity)
    seeds_fp = training_fingerprint(record)
    resolved, norm, calibration, trained = fit_on_training(resolved, robots, observers, seeds_fp)
    provenance.update(trained)
    if calibration is None:
        calibration = Calibrator(robots)(resolved)
    del identifier
    if spec.calibration:
        provenance["calibration"] = {"source": "file", "path": spec.calibration}
    elif "calibration" not in provenance:
        data = [c.data for c in calibration.detectors.values()]
        provenance["calibration"] = {
            "source": "fitted",
            "runs": spec.calibration_runs,
            "seeds": [int(x) for x in copy_seeds(scenario, spec.calibration_runs)],
            "copy_s": max((d.n_samples * d.dt for d in data), default=0.0),
            "description": data[0].source if data else "",
        }
    return dataclasses.replace(
        Fitted(fp, record, True, provenance=provenance),
        model=model,
        intensity=intensity,
        calibration=calibration,
        normalisation=norm,
    )


def _model_provenance(scenario: Scenario, model: Any) -> dict[str, Any]:
    """Where the observers' model came from and how it did on held-out runs."""
    spec = scenario.diagnosis
    if spec.model == MODEL_NOMINAL:
        return {"source": "nominal"}
    if spec.model != MODEL_IDENTIFIED:
        return {"source": "file", "path": spec.model}
    n = spec.identification_runs
    report = model.report
    return {
        "source": "identified",
        "runs": n,
        "copy_s": spec.identification.duration,
        "seeds": [int(x) for x in identification_seeds(scenario, n + 2)],
        "holdout_runs": list(report.holdout_runs),
        "holdout_rms_nominal": list(report.holdout_rms_nominal),
        "holdout_rms_identified": list(report.holdout_rms_identified),
    }


def _intensity_provenance(scenario: Scenario, fitted: IntensityFit | None) -> dict[str, Any]:
    """Where the Kalman intensity came from, and its consistency on the fit's copies."""
    if fitted is None:
        return {"source": "given"}
    return {
        "source": "calibrated",
        "seeds": [int(x) for x in intensity_seeds(scenario)],
        "copy_s": scenario.duration,
        **dataclasses.asdict(fitted),
    }
