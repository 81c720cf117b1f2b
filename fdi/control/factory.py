"""Controller choice and settings, as filled from a scenario's ``[controller]`` table.

:class:`ControllerSpec` is that table (a ``...Spec`` is what a scenario's TOML
loads into); :class:`fdi.control.pid.PIDConfig` the PID law's settings that the
controllers are built with (a ``...Config`` is a component's settings, made in code).

Example::

    [controller]
    kind = "fuzzy_pid"          # "pid", "fuzzy_pid" or "computed_torque"
    rules = "liu7x7"
    gravity_compensation = true
    error_rate = "observer"     # ec = v_ref - v_hat for the rule base (default "measured")
    error = "measured"          # e = q_ref - q_hat for the rule base with "observer"

``error_rate`` and ``error`` choose what the fuzzy inference reads, and
``observer_derivative`` what the derivative term's velocity is: the measured
sample or the loop's state estimate from the diagnosis's Kalman observer
(:mod:`fdi.sim.estimate`, which states which estimate at which step and the
fallback where it is not valid). The P and I terms always act on the measured error.

Base gains come from, in order of precedence: ``kp``/``ki``/``kd`` given
explicitly, a ``gain_preset`` from ``control/gains/``, or pole placement
(:func:`fdi.control.tuning.tune_pid`) with ``bandwidth`` or, when it is not
set, the bandwidth rule. Computed torque uses the same ``ω`` per joint
(``Kp = ω²``, ``Kd = 2ω``), so that its error dynamics are as fast as the PID's,
but without the derivative-step limit (its ``M(q)`` decouples the joints).
"""

from __future__ import annotations

import dataclasses
import enum
import math
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from fdi._fields import validated
from fdi.control.base import Controller, NominalModel
from fdi.control.gains import PIDGains, load_gain_preset
from fdi.control.inference import InferenceMethod
from fdi.control.pid_config import AntiWindup, DerivativeMode, PIDConfig, SignalSource
from fdi.control.rulebase import load_rule_base, rule_base_names
from fdi.control.tuning import PolePlacement, tune_pid
from fdi.errors import ConfigError

__all__ = ["ControllerKind", "ControllerSpec", "make_controller"]


class ControllerKind(enum.Enum):
    """The controllers :func:`make_controller` builds."""

    PID = "pid"
    FUZZY_PID = "fuzzy_pid"
    COMPUTED_TORQUE = "computed_torque"


def _is_path(name: str) -> bool:
    return name.endswith(".toml") or "/" in name or "\\" in name


@validated
@dataclass(frozen=True)
class ControllerSpec:
    """Controller choice and settings: the ``[controller]`` table of a scenario.

    Attributes:
        kind: ``pid``, ``fuzzy_pid`` or ``computed_torque``.
        rules: Rule base of the fuzzy PID: a shipped name (``control/*.toml``)
            or a path to a ``.toml`` file.
        inference: ``surface`` (interpolated, for the loop) or ``exact``.
        bandwidth: Pole magnitude ``ω``, rad/s, for all joints; ``None`` applies
            the bandwidth rule per joint.
        expected_error: Error of the bandwidth rule's effort check, rad.
        effort_fraction: Fraction of the effort limit the rule's proportional
            action may use at ``expected_error``.
        gain_preset: Name or path of a gain preset (``control/gains/*.toml``).
        kp: Base proportional gains per joint, N·m/rad (with ``ki`` and ``kd``).
        ki: Base integral gains per joint, N·m/(rad·s).
        kd: Base derivative gains per joint, N·m·s/rad.
        gravity_compensation: Add ``g(q_meas)`` of the nominal model (PID kinds).
        feedforward: Add ``M(q_ref) a_ref + C(q_ref, v_ref) v_ref`` (PID kinds).
        derivative: ``error_rate`` (``Kd (v_ref - v_meas)``) or ``measurement``
            (``-Kd v_meas``).
        anti_windup: ``clamping`` (conditional integration) or ``none``.
        e_range: Error at the rule base's universe edge, rad (default: the rule base's).
        ec_range: Error rate at the universe edge, rad/s (default: the rule base's).
        error_rate: Source of the fuzzy inference's error rate ``ec``:
            ``measured`` (``v_ref - v_meas``) or ``observer`` (``v_ref - v_hat``).
            A fixed PID has no inference and ignores it.
        error: Source of the fuzzy inference's error ``e``: ``measured``
            (``q_ref - q_meas``) or ``observer`` (``q_ref - q_hat``).
        observer_derivative: The derivative term acts on ``v_hat`` instead of
            ``v_meas`` (PID kinds).
    """

    kind: ControllerKind = ControllerKind.FUZZY_PID
    rules: str = "liu7x7"
    inference: InferenceMethod = InferenceMethod.SURFACE
    bandwidth: float | None = None
    expected_error: float = 0.05
    effort_fraction: float = 0.5
    gain_preset: str | None = None
    kp: tuple[float, ...] | None = None
    ki: tuple[float, ...] | None = None
    kd: tuple[float, ...] | None = None
    gravity_compensation: bool = True
    feedforward: bool = False
    derivative: DerivativeMode = DerivativeMode.ERROR_RATE
    anti_windup: AntiWindup = AntiWindup.CLAMPING
    e_range: float | None = None
    ec_range: float | None = None
    error_rate: SignalSource = SignalSource.MEASURED
    error: SignalSource = SignalSource.MEASURED
    observer_derivative: bool = False

    def __post_init__(self) -> None:
        if not _is_path(self.rules) and self.rules not in rule_base_names():
            raise ConfigError(
                f"unknown rule base {self.rules!r}; shipped rule bases: "
                f"{', '.join(rule_base_names())}; or give a path to a .toml file",
                key="rules",
            )
        positive = ("bandwidth", "expected_error", "e_range", "ec_range")
        for name in positive:
            value = getattr(self, name)
            if value is not None and not (math.isfinite(value) and value > 0):
                raise ConfigError(f"must be a finite number > 0, got {value}", key=name)
        if not 0 < self.effort_fraction <= 1:
            raise ConfigError(
                f"must be in (0, 1], got {self.effort_fraction}", key="effort_fraction"
            )
        given = [g for g in ("kp", "ki", "kd") if getattr(self, g) is not None]
        if given and len(given) != 3:
            missing = sorted({"kp", "ki", "kd"} - set(given))
            raise ConfigError(
                f"give kp, ki and kd together; missing {', '.join(missing)}", key=missing[0]
            )
        for name in given:
            values = getattr(self, name)
            if not values or any(not (math.isfinite(x) and x >= 0) for x in values):
                raise ConfigError(
                    f"must be finite values >= 0, one per joint, got {list(values)}", key=name
                )
        counts = [len(getattr(self, g)) for g in given]
        if len(set(counts)) > 1:  # one value per joint each (the joint count: base_gains)
            raise ConfigError(
                f"kp, ki, kd need the same length, got {', '.join(map(str, counts))}",
                key=given[counts.index(min(counts, key=counts.count))],
            )
        if self.kind is ControllerKind.COMPUTED_TORQUE:
            for name in ("error_rate", "error"):
                if getattr(self, name) is SignalSource.OBSERVER:
                    raise ConfigError(
                        "computed torque reads the measured state only; use 'measured' or a "
                        "PID kind",
                        key=name,
                    )
            if self.observer_derivative:
                raise ConfigError(
                    "computed torque has no derivative term of its own; use a PID kind",
                    key="observer_derivative",
                )
        if given and self.gain_preset is not None:
            raise ConfigError("give either gain_preset or kp/ki/kd, not both", key="gain_preset")

    @property
    def pid_config(self) -> PIDConfig:
        """The PID law settings of this table."""
        fuzzy = self.kind is ControllerKind.FUZZY_PID
        return PIDConfig(
            gravity_compensation=self.gravity_compensation,
            feedforward=self.feedforward,
            derivative=self.derivative,
            anti_windup=self.anti_windup,
            # the fixed PID has no schedule: its settings read the measurements
            schedule_error=self.error if fuzzy else SignalSource.MEASURED,
            schedule_rate=self.error_rate if fuzzy else SignalSource.MEASURED,
            derivative_source=(
                SignalSource.OBSERVER if self.observer_derivative else SignalSource.MEASURED
            ),
        )

    @property
    def uses_estimate(self) -> bool:
        """Whether the controller built from this table reads the loop's state estimate."""
        if self.kind is ControllerKind.COMPUTED_TORQUE:
            return False
        return self.pid_config.uses_estimate

    def base_gains(self, robot: NominalModel, *, dt: float) -> PIDGains:
        """The PID base gains for ``robot`` (see the module docstring for the precedence)."""
        nv = robot.nv
        if self.kp is not None and self.ki is not None and self.kd is not None:
            for name in ("kp", "ki", "kd"):
                if len(getattr(self, name)) != nv:
                    raise ConfigError(
                        f"needs {nv} values (one per joint), got {len(getattr(self, name))}",
                        key=name,
                    )
            return PIDGains.from_values(self.kp, self.ki, self.kd)
        if self.gain_preset is not None:
            return load_gain_preset(self.gain_preset, nv=nv)
        return self._tuned(robot, dt=dt).gains

    def _tuned(self, robot: NominalModel, *, dt: float) -> PolePlacement:
        return tune_pid(
            robot,
            dt=dt,
            omega=self.bandwidth,
            expected_error=self.expected_error,
            effort_fraction=self.effort_fraction,
        )


def make_controller(
    kind: ControllerSpec | ControllerKind | str,
    robot: NominalModel,
    *,
    dt: float,
    **options: Any,
) -> Controller:
    """Build a controller for the nominal ``robot``.

    Args:
        kind: A full :class:`ControllerSpec`, or a kind (``"pid"``,
            ``"fuzzy_pid"``, ``"computed_torque"``) completed by ``options``.
        robot: The nominal model the controller uses.
        dt: Control period, s.
        **options: :class:`ControllerSpec` fields, overriding ``kind``'s.

    Raises:
        ConfigError: Unknown kind or option, invalid option values, an unknown
            rule base or gain preset (listing the shipped ones), or gains of the
            wrong length.
    """
    try:
        if isinstance(kind, ControllerSpec):
            spec = dataclasses.replace(kind, **options) if options else kind
        else:
            try:
                k = ControllerKind(kind)
            except ValueError as e:
                raise ConfigError(
                    f"unknown controller kind {kind!r}; valid: "
                    f"{', '.join(m.value for m in ControllerKind)}",
                    key="kind",
                ) from e
            spec = ControllerSpec(kind=k, **options)
    except TypeError as e:
        valid = ", ".join(f.name for f in dataclasses.fields(ControllerSpec))
        raise ConfigError(f"{e}; valid options: {valid}") from e
    # the controllers load with the first one built, not with the scenario's table
    from fdi.control.computed_torque import ComputedTorque
    from fdi.control.fuzzy_pid import FuzzyPID
    from fdi.control.pid import PID

    if spec.kind is ControllerKind.COMPUTED_TORQUE:
        tuned = spec._tuned(robot, dt=dt)
        # M(q) decouples the joints: the derivative-step limit of a decoupled PID
        # (fdi.control.tuning) does not apply
        omega = (
            tuned.omega
            if spec.bandwidth is not None
            else np.minimum(tuned.omega_sampling, tuned.omega_effort)
        )
        return ComputedTorque(robot=robot, omega=omega, dt=dt)
    gains = spec.base_gains(robot, dt=dt)
    if spec.kind is ControllerKind.PID:
        return PID(robot=robot, gains=gains, dt=dt, config=spec.pid_config)
    rules = load_rule_base(Path(spec.rules) if _is_path(spec.rules) else spec.rules)
    return FuzzyPID(
        robot=robot,
        gains=gains,
        dt=dt,
        rule_base=rules,
        method=spec.inference,
        config=spec.pid_config,
        e_range=spec.e_range,
        ec_range=spec.ec_range,
    )
