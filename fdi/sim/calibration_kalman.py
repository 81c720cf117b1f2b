"""The Kalman observer's disturbance intensity, fitted so the filter is consistent on its arm.

``diagnosis.kalman.disturbance_intensity = "calibrated"`` chooses ``q_d`` (one
value for every joint, (N m)²/s) on fault-free runs of the scenario's arm, by
covariance matching on the innovations: with the model right, the NIS
``y^T S^-1 y`` of each step is ``χ²(nv)``, and ``q_d`` is the intensity at which
the fault-free NIS has that mean. The mean is taken over the steps the loop's
NIS gate passes (:data:`fdi.sim.estimate.GATE_RATE`, NIS ≤ ``c``, the
``1 - 1e-3`` quantile), against the mean of ``χ²(nv)`` below ``c``::

    m(q_d) = mean(nis_k | nis_k <= c)                 over the runs, after the warm-up
    m*     = E[χ²(nv) | χ²(nv) <= c] = nv F_{nv+2}(c) / F_nv(c)     (1.986 for nv = 2)
    q_d    : m(q_d) = m*        (Brent on log q_d in [1e-3, 1e4]; 3 significant digits)

The steps above the gate are left out because no intensity of a random walk
makes them consistent: while the command slews (the response to a reference
step), the arm's unmodelled actuator delay puts a torque error of the whole
one-step change into the innovation, up to thousands of times ``S``. ``m``
falls as ``q_d`` grows (the walk follows the model error faster). The search
starts at the default 1e-3, the response chosen for an exact model: there
every smaller intensity is consistent too (on the ideal arm the fit keeps
1e-3); a filter inconsistent at the largest is an error.

Measured on the shipped true arms (4 runs of 8 s; the fuzzy and the fixed PID's
copies): ``paper`` 1e-3 (the search's start: the gated NIS mean is already 1.96 there)
and 0.00154, ``paper-feasible`` 0.0033-0.0034 (N m)²/s; the NIS then has median
1.39-1.41 (``χ²(2)``: 1.386) and exceeds the gate on 1.7-2.0 % of the steps after the
warm-up, nearly all in the reference step's response (on ``paper`` 0.07 % from 0.5 s
on). That is with the identified Coulomb term's width fitted
(:func:`fdi.identify.fit.coulomb_velocity`); with it fixed at 0.01 rad/s (the arm's is
0.2) the model kept a 0.39 N·m torque error on the elbow, mostly at its velocity
reversals, and the fit gave 0.268 and 0.0915 (N m)²/s.

The runs are ``diagnosis.calibration_runs`` fault-free copies of the scenario
(no faults, no actuator or sensor disturbances, the reference steps kept), the
same physical arm, with the controller on the measured signals and no diagnosis
(as the identification's copies), on seeds derived from the identification
fingerprint and a salt of their own: the fit does not depend on the scenario's
noise seed, and it sees noise neither the identification nor the detector
calibration saw. Each candidate ``q_d`` replays the scenario's diagnosis
(:func:`fdi.sim.execute.make_diagnosis`: its model, friction and sensor model)
on the copies' measured samples and commands, which gives the NIS the loop's
observer would compute on them. The fit runs before the calibration, whose
detectors (the χ² test of the NIS among them) are then fitted with the number.

:func:`resolve_intensity` puts the fitted number in a scenario's place of
``"calibrated"``; on disk the fit is cached as part of the scenario's whole fit
(:class:`fdi.sim.fit.FitCache`).
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass

import numpy as np

from fdi.errors import ConfigError, ShortDataError
from fdi.monitor.spec import MODEL_IDENTIFIED
from fdi.monitor.wiring import warmup_steps
from fdi.observers.kalman import CALIBRATED, DEFAULT_INTENSITY
from fdi.robot import Robot
from fdi.scenario import Scenario
from fdi.sim.estimate import GATE_RATE
from fdi.sim.execute import make_diagnosis
from fdi.sim.identification import fault_free_runs
from fdi.sim.identification import fingerprint as arm_fingerprint
from fdi.sim.prepare import Prepared, RobotCache, diagnosis_enabled, prepare

__all__ = [
    "BOUNDS",
    "IntensityFit",
    "consistent_mean",
    "fault_free_samples",
    "fit_intensity",
    "gated_mean",
    "intensity_seeds",
    "replay_nis",
    "resolve_intensity",
]

#: Intensities the fit searches, (N m)²/s: from the default, the response chosen for an
#: exact model (on which every smaller intensity is consistent too), up.
BOUNDS = (DEFAULT_INTENSITY, 1e4)
#: Seed salts of the fit's copies and of held-out ones (the identification and the
#: calibration use others).
_SALT = 0xC0F1D
_HOLDOUT_SALT = 0xC0F1E


def _gate(nv: int) -> float:
    from scipy import stats

    return float(stats.chi2.ppf(1.0 - GATE_RATE, nv))


def consistent_mean(nv: int, gate: float) -> float:
    """``E[χ²(nv) | χ²(nv) <= gate]``: the gated NIS mean of a consistent filter."""
    from scipy import stats

    # E[X 1(X <= c)] = nv F_{nv+2}(c) for X ~ chi2(nv)
    return float(nv * stats.chi2.cdf(gate, nv + 2) / stats.chi2.cdf(gate, nv))


def gated_mean(nis: np.ndarray, gate: float) -> float:
    """Mean of the finite NIS values at or below ``gate`` (NaN when there are none)."""
    kept = nis[np.isfinite(nis) & (nis <= gate)]
    return float(kept.mean()) if kept.size else math.nan


@dataclass(frozen=True)
class IntensityFit:
    """A fitted intensity and the consistency it gives on the fit's runs.

    Attributes:
        intensity: ``q_d``, (N m)²/s, every joint.
        gated_mean: NIS mean over the steps at or below the gate, at ``intensity``.
        target: That mean for a consistent filter (:func:`consistent_mean`).
        mean: NIS mean over every step after the warm-up, at ``intensity``.
        median: Its median (``χ²(nv)``: 1.386 for nv = 2).
        above_gate: Share of the steps above the gate (consistent: ``GATE_RATE``).
        runs: Fault-free runs it was fitted on.
    """

    intensity: float
    gated_mean: float
    target: float
    mean: float
    median: float
    above_gate: float
    runs: int


def _with_intensity(scenario: Scenario, q_d: float | tuple[float, ...] | str) -> Scenario:
    spec = scenario.diagnosis
    kalman = dataclasses.replace(spec.kalman, disturbance_intensity=q_d)
    return scenario.replace(diagnosis=dataclasses.replace(spec, kalman=kalman))


def intensity_seeds(scenario: Scenario, *, holdout: bool = False) -> np.ndarray:
    """Noise seeds of the fit's ``diagnosis.calibration_runs`` copies (or the held-out ones)."""
    arm = int(arm_fingerprint(scenario), 16) % 2**32
    salt = _HOLDOUT_SALT if holdout else _SALT
    return np.random.SeedSequence([arm, salt]).generate_state(scenario.diagnosis.calibration_runs)


def fault_free_samples(
    scenario: Scenario, robots: RobotCache, *, holdout: bool = False
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Measured ``q``, ``v`` and observer torques ``(n, B, nv)`` of the fit's fault-free copies.

    The torque is what the observers read in the loop: the measured torque
    (``Run.tau_meas``) where the scenario measures one, else the command.
    ``holdout``: as many copies on another seed sequence, which the fit never sees.
    """
    spec = scenario.diagnosis
    seeds = intensity_seeds(scenario, holdout=holdout)
    copies = dataclasses.replace(spec, enabled=False, calibration="")
    ok = fault_free_runs(scenario, copies, seeds, robots, "kalman")
    if not ok:
        raise ConfigError(
            "every fault-free run of the Kalman intensity fit diverged",
            key="diagnosis.kalman.disturbance_intensity",
            source=scenario.name,
        )
    q, v = (np.stack([getattr(r, a) for r in ok], axis=1) for a in ("q_meas", "v_meas"))
    tau = np.stack([r.tau_cmd if r.tau_meas is None else r.tau_meas for r in ok], axis=1)
    return q, v, tau


def replay_nis(
    prepared: Prepared,
    nominal: Robot,
    q_meas: np.ndarray,
    v_meas: np.ndarray,
    tau_cmd: np.ndarray,
) -> np.ndarray:
    """The NIS ``(n, B)`` a prepared scenario's diagnosis computes on logged samples and commands.

    Args:
        prepared: A diagnosed scenario with a numeric intensity and its model resolved
            (a file or ``"nominal"``), of ``n`` steps.
        nominal: The nominal model.
        q_meas: Measured positions ``(n, B, nv)``, rad (NaN: a lost sample).
        v_meas: Measured velocities ``(n, B, nv)``, rad/s.
        tau_cmd: Commands ``(n, B, nv)``, N·m.
    """
    diag = make_diagnosis([prepared] * q_meas.shape[1], nominal)
    if diag is None:
        raise ConfigError(
            "the scenario runs no diagnosis", key="diagnosis", source=prepared.scenario.name
        )
    for k in range(q_meas.shape[0]):
        diag.step(k, q_meas[k], v_meas[k], tau_cmd[k])
    return diag.nis


def fit_intensity(scenario: Scenario, robots: RobotCache) -> IntensityFit:
    """Fit ``q_d`` on fault-free copies of ``scenario`` (see the module docstring).

    Raises:
        ConfigError: If every copy diverged, or the filter is not consistent even at
            the largest intensity of :data:`BOUNDS`.
        ShortDataError: If the runs end within the warm-up (before any copy is run).
    """
    k0 = warmup_steps(scenario.diagnosis, scenario.dt)
    if scenario.n_steps <= k0:
        raise ShortDataError(
            f"fault-free runs of {scenario.duration:g} s end within the {k0 * scenario.dt:g} s "
            "warm-up (5 / momentum_gain, or diagnosis.adaptation.settle with the adaptation "
            "on): no NIS to fit the Kalman intensity on; make the runs longer",
            key="duration",
            source=scenario.name,
        )
    q, v, tau = fault_free_samples(scenario, robots)
    nominal = robots(scenario.robot, options=scenario.robot_options)
    # the scenario's diagnosis alone (no detectors), replayed on the copies' samples
    one = scenario.replace(
        faults=(),
        disturbances=(),
        diagnosis=dataclasses.replace(scenario.diagnosis, calibration=""),
    )
    (prepared,) = prepare([_with_intensity(one, 1.0)], robots)
    nv = q.shape[2]
    gate = _gate(nv)
    target = consistent_mean(nv, gate)
    memo: dict[float, np.ndarray] = {}

    def nis_at(q_d: float) -> np.ndarray:
        if q_d not in memo:
            row = dataclasses.replace(prepared, scenario=_with_intensity(prepared.scenario, q_d))
            memo[q_d] = replay_nis(row, nominal, q, v, tau)[k0:]
        return memo[q_d]

    def excess(log_q: float) -> float:
        return gated_mean(nis_at(_round(10.0**log_q)), gate) - target

    lo, hi = (math.log10(b) for b in BOUNDS)
    if excess(lo) <= 0.0:
        log_q = lo
    elif excess(hi) > 0.0:
        raise ConfigError(
            f"the Kalman observer is not consistent on the fault-free runs even at "
            f"q_d = {BOUNDS[1]:g} (N m)^2/s (gated NIS mean {excess(hi) + target:.3g}, "
            f"consistent {target:.3g}); give a number, or check the model",
            key="diagnosis.kalman.disturbance_intensity",
            source=scenario.name,
        )
    else:
        from scipy import optimize

        # m(q_d) - m* changes sign in [lo, hi]: its root in log q_d, to 3 significant digits
        log_q = float(optimize.brentq(excess, lo, hi, xtol=1e-3))
    q_d = _round(10.0**log_q)
    nis = nis_at(q_d)
    finite = nis[np.isfinite(nis)]
    return IntensityFit(
        intensity=q_d,
        gated_mean=gated_mean(nis, gate),
        target=target,
        mean=float(finite.mean()),
        median=float(np.median(finite)),
        above_gate=float(np.mean(finite > gate)),
        runs=q.shape[1],
    )


def _round(x: float) -> float:
    """``x`` to 3 significant digits."""
    return float(f"{x:.3g}")


def resolve_intensity(
    scenario: Scenario, robots: RobotCache
) -> tuple[Scenario, IntensityFit | None]:
    """``scenario`` with a number for ``"calibrated"``, and the fit that gave it (else ``None``).

    Raises:
        ConfigError: An unresolved ``"identified"`` model, or a failed fit.
    """
    spec = scenario.diagnosis
    if spec.kalman.disturbance_intensity != CALIBRATED or not diagnosis_enabled(scenario):
        return scenario, None
    if spec.model == MODEL_IDENTIFIED:
        raise ConfigError(
            "the Kalman intensity is fitted on the identified model: identify first "
            "(fdi.sim.identification.Identifier)",
            key="diagnosis.kalman.disturbance_intensity",
            source=scenario.name,
        )
    fit = fit_intensity(scenario, robots)
    return _with_intensity(scenario, fit.intensity), fit
