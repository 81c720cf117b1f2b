"""Fault-tolerant control: what the controller does with the diagnosis, per step.

The closed loop (:func:`fdi.sim.loop.run_batch`) asks this module, before the
controller's step ``k``, for two actions per scenario row and joint, computed
from the diagnosis of step ``k - 1`` (the Kalman disturbance estimate
``d̂ ± σ_d``, N·m, and the joints isolated with an actuator or external fault,
:attr:`fdi.monitor.pipeline.BatchDiagnosis.diagnosed`):

``adapt``, the seed's "error rate adjustment" driven by the diagnosed state
rather than by the tracking error alone. The fuzzy rule base keeps scheduling
``Kp, Ki, Kd`` from ``(e, ec)``; on a diagnosed joint the estimated fault torque,
relative to the effort limit, then raises the proportional and integral gains::

    σ = clip((|d̂| - z σ_d) / (f τ_max), 0, 1)       severity; z = 3, f = full_boost_at
    β = 1 + (gain_boost - 1) σ                       on diagnosed joints, else 1
    Kp <- β Kp ,  Ki <- β Ki                         (GainScaled.set_gain_scale), Kd unchanged

so the gains stay within ``β [K_min, K_max]``. ``z σ_d`` keeps the estimate's
noise from boosting anything; ``β`` follows ``d̂`` and falls back to 1 when the
fault goes away. Scaling ``Kp`` and ``Ki`` together leaves the frozen-gain
Routh–Hurwitz condition ``Kd Kp > m Ki`` of the PID on ``m q̈ = u`` as it was.

``compensate``, a disturbance feed-forward on the diagnosed joints::

    tau_cmd <- tau_cmd - d̂

The observers are fed the compensated command, so the momentum residual of an
actuator or external fault (the torque the plant receives minus the command)
keeps showing the fault: compensation and adaptation move the tracking error,
not the residual (see ``benchmarks/tolerance.py`` for what that costs).

Rows without tolerance, and every row until its first diagnosis, leave the
controller and the command untouched (bit-identical to a run without this module).
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
from numpy.typing import ArrayLike, NDArray

from fdi.control.base import GainScaled
from fdi.monitor.spec import ToleranceSpec

__all__ = ["NOISE_MARGIN", "FaultTolerance"]

#: Standard deviations of the disturbance estimate below which it boosts nothing (``z``).
NOISE_MARGIN = 3.0


class FaultTolerance:
    """Gain scale and compensation torque of a batch from its diagnosis.

    Args:
        specs: Per row, its tolerance settings.
        effort_max: Effort limit per joint ``(nv,)``, N·m.
        controller: The controller whose gains ``adapt`` scales: :attr:`gain_scale`
            is handed to it when the first joint is diagnosed, and taken back by
            :meth:`release` (``None``: the caller reads :attr:`gain_scale`).

    Attributes:
        gain_scale: ``β`` ``(B, nv)`` of the last :meth:`update` (1 where nothing
            acts), updated in place (the controller reads it at every step).
        compensation: ``d̂`` on the joints compensated at the last :meth:`update`,
            else 0, ``(B, nv)``, N·m.
        engaged: Whether any row has been diagnosed (before that, nothing acts).
    """

    def __init__(
        self,
        specs: Sequence[ToleranceSpec],
        effort_max: ArrayLike,
        *,
        controller: GainScaled | None = None,
    ) -> None:
        tau_max = np.asarray(effort_max, dtype=float).reshape(-1)
        batch, nv = len(specs), tau_max.size
        if batch == 0 or np.any(~(tau_max > 0)):
            raise ValueError(
                f"need one spec per row and effort limits > 0, got {batch} rows "
                f"and {tau_max.tolist()}"
            )
        shape = (batch, nv)
        self.adapt = bool(any(s.adapt for s in specs))
        self.compensate = bool(any(s.compensate for s in specs))
        self._controller = controller if self.adapt else None
        self._scaling = False  # the controller reads gain_scale
        self._adapt_rows = np.broadcast_to(np.array([[s.adapt] for s in specs]), shape).copy()
        self._comp_rows = np.broadcast_to(np.array([[s.compensate] for s in specs]), shape).copy()
        # β = 1 + (gain_boost - 1) σ ; σ = (|d̂| - z σ_d) / (f τ_max), clipped to [0, 1]
        self._boost = np.broadcast_to(np.array([[s.gain_boost - 1.0] for s in specs]), shape).copy()
        full = np.array([[s.full_boost_at] for s in specs]) * tau_max[None, :]
        self._inv_full = 1.0 / full
        self.gain_scale = np.ones(shape)
        self.compensation = np.zeros(shape)
        self._sigma = np.empty(shape)
        self._tmp = np.empty(shape)
        # Full-shape operands: numpy's same-shape loops are much faster than broadcasting.
        self._margin = np.full(shape, NOISE_MARGIN)
        self._zeros = np.zeros(shape)
        self._ones = np.ones(shape)
        self._mask = np.empty(shape, dtype=bool)
        self.engaged = False

    @property
    def active(self) -> bool:
        """Whether any row adapts or compensates at all."""
        return self.adapt or self.compensate

    def update(
        self,
        diagnosed: NDArray[np.bool_],
        d_hat: NDArray[np.float64],
        d_std: NDArray[np.float64],
    ) -> bool:
        """Compute this step's actions from the previous step's diagnosis.

        Args:
            diagnosed: ``(B, nv)`` joints isolated with an actuator or external fault.
            d_hat: ``(B, nv)`` Kalman disturbance estimate, N·m.
            d_std: ``(B, nv)`` its standard deviation, N·m.

        Returns:
            Whether anything acts (some joint diagnosed); ``False`` leaves
            :attr:`gain_scale` at 1 and :attr:`compensation` at 0.
        """
        if not self.engaged:
            if not diagnosed.any():
                return False
            self.engaged = True
        mask = self._mask
        if self.adapt:
            sigma, tmp = self._sigma, self._tmp
            # σ = clip((|d̂| - z σ_d) / (f τ_max), 0, 1)
            np.abs(d_hat, out=sigma)
            np.subtract(sigma, np.multiply(d_std, self._margin, out=tmp), out=sigma)
            np.multiply(sigma, self._inv_full, out=sigma)
            np.minimum(np.maximum(sigma, self._zeros, out=sigma), self._ones, out=sigma)
            # β = 1 + (gain_boost - 1) σ on the diagnosed joints of adapting rows
            np.logical_and(diagnosed, self._adapt_rows, out=mask)
            np.multiply(sigma, self._boost, out=sigma)
            np.multiply(sigma, mask, out=sigma)
            np.add(sigma, self._ones, out=self.gain_scale)
            if not self._scaling and self._controller is not None:
                # Kp <- β Kp, Ki <- β Ki on the diagnosed joints (β updated in place)
                self._controller.set_gain_scale(self.gain_scale)
                self._scaling = True
        if self.compensate:
            # tau_cmd <- tau_cmd - d̂ on the diagnosed joints of compensating rows
            np.logical_and(diagnosed, self._comp_rows, out=mask)
            np.copyto(self.compensation, np.where(mask, d_hat, 0.0))
        return True

    def release(self) -> None:
        """Give the controller its unscaled gains back (at the end of a run)."""
        if self._scaling and self._controller is not None:
            self._controller.set_gain_scale(None)
        self._scaling = False
