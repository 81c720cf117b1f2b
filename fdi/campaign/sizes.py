"""Turning a campaign's size axis into natural sizes: the peak command and the residuals' σ.

A grid's size in :class:`~fdi.campaign.size_axis.SizeUnit` becomes the value a
:class:`~fdi.faults.FaultSpec` takes through :class:`Sizer`:

* ``fraction``: :func:`fdi.faults.sizing.fault_size`, an ``actuator_saturation``
  relative to :func:`peak_command`;
* ``natural``: the value itself;
* ``sigma``: ``k`` times :func:`fdi.faults.sizing.sigma_unit`, with ``σ_r`` and
  ``σ_c`` per joint read from the base scenario's fitted calibration
  (:func:`residual_sigma`);
* ``noise``: ``k`` times :func:`fdi.faults.sizing.noise_unit`, the σ of the base
  scenario's position measurement (no calibration needed).
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np

from fdi.campaign.size_axis import SizeUnit
from fdi.errors import ConfigError
from fdi.faults import FaultType
from fdi.faults.sizing import NOISE_SIZED, fault_size, noise_unit, sigma_unit

if TYPE_CHECKING:
    from fdi.detect.calibration_set import CalibrationSet
    from fdi.robot import Robot
    from fdi.scenario import Scenario

__all__ = ["Sizer", "peak_command", "residual_sigma"]

#: The two per-joint residuals the σ of a size is taken from (momentum, consistency).
_WATCHED = ("residual", "consistency")


def peak_command(scenario: Scenario, robot: Robot) -> np.ndarray:
    """Peak ``|τ|`` per joint the scenario's trajectory needs, N·m.

    ``τ_peak,j = max_k |RNEA(q_ref[k], qd_ref[k], qdd_ref[k])_j|`` on the nominal
    model along the planned reference: the torque the controller commands when it
    tracks (its feedback adds little on a tracked trajectory).
    """
    from fdi.sim.plan import plan_reference

    ref = plan_reference(scenario, robot)
    tau = np.stack(
        [robot.inverse_dynamics(q, v, a) for q, v, a in zip(ref.q, ref.qd, ref.qdd, strict=True)]
    )
    return np.max(np.abs(tau), axis=0)


def residual_sigma(cal: CalibrationSet, detector: str | None = None) -> tuple[np.ndarray, ...]:
    """``(σ_r, σ_c)`` per joint: the fault-free scales of the momentum and consistency residuals.

    Read from the noise model (:attr:`~fdi.detect.noise.NoiseModel.scale`) of
    ``detector``, or of the first detector of the set that watches both residuals.

    Raises:
        ConfigError: When no detector of the set watches them.
    """
    from fdi.detect.registry import DETECTORS

    names = [detector] if detector is not None else list(cal.detectors)
    for name in names:
        entry = DETECTORS.get(name)
        if tuple(entry.watches) != _WATCHED or name not in cal.detectors:
            continue
        scale = np.asarray(cal.detectors[name].noise.scale, dtype=np.float64)
        nv = cal.nv
        return scale[:nv], scale[nv : 2 * nv]
    raise ConfigError(
        f"no detector of the calibration watches {' and '.join(_WATCHED)}; a size in σ needs "
        f"one (the set has {', '.join(cal.detectors)})",
        key="faults.unit",
    )


class Sizer:
    """Natural sizes of a base scenario's faults from a size in any unit.

    The peak command and the σ are computed on first use (σ calibrates the base
    scenario through the fit cache, as the campaign does before its runs).
    """

    def __init__(self, base: Scenario, robot: Robot) -> None:
        """Size faults of the fault-free ``base`` on ``robot``."""
        self.base = base
        self.robot = robot
        self._peak: np.ndarray | None = None
        self._sigma: tuple[np.ndarray, ...] | None = None

    @property
    def peak(self) -> np.ndarray:
        """:func:`peak_command` of the base, N·m."""
        if self._peak is None:
            self._peak = peak_command(self.base, self.robot)
        return self._peak

    @property
    def sigma(self) -> tuple[np.ndarray, ...]:
        """:func:`residual_sigma` of the base's calibration (primary detector first)."""
        if self._sigma is None:
            from fdi.sim.fit import calibrate_scenario

            cal = calibrate_scenario(self.base.replace(name=f"{self.base.name}-calibration"))
            primary = self.base.diagnosis.primary
            try:
                self._sigma = residual_sigma(cal, primary)
            except ConfigError:
                self._sigma = residual_sigma(cal)
        return self._sigma

    def natural(self, ft: str, unit: SizeUnit, value: float, joint: int) -> float | None:
        """The size in ``ft``'s own unit of ``value`` in ``unit`` on ``joint`` (from 1)."""
        if unit is SizeUnit.NATURAL:
            return value
        if unit is SizeUnit.FRACTION:
            peak = self.peak if ft == FaultType.ACTUATOR_SATURATION else None
            return fault_size(ft, value, self.robot, joint, peak_command=peak)
        if unit is SizeUnit.NOISE:
            sigma_q = noise_unit(ft, self.base.sensors)
            if sigma_q is None:
                raise ConfigError(
                    f"{ft} has no size in measurement-noise σ (only "
                    f"{', '.join(NOISE_SIZED)}); give it its own axis in "
                    f"[faults.by_type.{ft}]",
                    key="faults.unit",
                )
            return value * sigma_q
        one = self.sigma_unit(ft, joint)
        if one is None:
            raise ConfigError(
                f"{ft} has no size in σ (see fdi.faults.sizing); give it its own axis "
                f"in [faults.by_type.{ft}] with unit = 'natural' or 'fraction'",
                key="faults.unit",
            )
        return value * one

    def sigma_unit(self, ft: str, joint: int) -> float | None:
        """:func:`fdi.faults.sizing.sigma_unit` of ``ft`` on ``joint`` (from 1)."""
        sr, sc = self.sigma
        peak = self.peak if ft == FaultType.LOSS_OF_EFFECTIVENESS else None
        return sigma_unit(
            ft,
            self.robot,
            joint,
            sigma_residual=sr,
            sigma_consistency=sc,
            dt=self.base.dt,
            peak_command=peak,
        )
