"""The controller interface shared by every joint-space controller.

All arrays are batched: ``B`` scenarios by ``nv`` joints. A controller is
configured at construction only; :meth:`Controller.reset` allocates its state
for a batch size and :meth:`Controller.step` runs one control period.
"""

from __future__ import annotations

import abc
from typing import Protocol, runtime_checkable

import numpy as np
from numpy.typing import ArrayLike, NDArray

__all__ = ["Controller", "GainScaled", "NominalModel"]


class NominalModel(Protocol):
    """What a controller needs from the nominal robot (:class:`fdi.robot.Robot` provides it).

    Each method takes one state ``(nv,)`` or a batch ``(B, nv)`` and returns the
    matching leading shape.
    """

    @property
    def nv(self) -> int:
        """Number of joints."""
        ...

    @property
    def effort_max(self) -> NDArray[np.float64]:
        """Effort limit per joint, N·m, shape ``(nv,)``."""
        ...

    @property
    def q_min(self) -> NDArray[np.float64]:
        """Lower position limits, rad, shape ``(nv,)`` (for tuning over the workspace)."""
        ...

    @property
    def q_max(self) -> NDArray[np.float64]:
        """Upper position limits, rad, shape ``(nv,)``."""
        ...

    def gravity(self, q: ArrayLike) -> NDArray[np.float64]:
        """Generalised gravity torque ``g(q)``, N·m."""
        ...

    def inverse_dynamics(self, q: ArrayLike, v: ArrayLike, a: ArrayLike) -> NDArray[np.float64]:
        """``tau = M(q) a + C(q, v) v + g(q)``, N·m."""
        ...

    def mass_matrix(self, q: ArrayLike) -> NDArray[np.float64]:
        """Joint-space inertia ``M(q)``, shape ``(nv, nv)`` or ``(B, nv, nv)``."""
        ...


class Controller(abc.ABC):
    """A batched joint-space controller running at a fixed period.

    Attributes:
        nv: Number of joints.
        dt: Control period, s.
    """

    nv: int
    dt: float

    @abc.abstractmethod
    def reset(self, batch: int) -> None:
        """Allocate and zero the controller state for ``batch`` scenarios."""

    @abc.abstractmethod
    def step(
        self,
        q_ref: NDArray[np.float64],
        v_ref: NDArray[np.float64],
        a_ref: NDArray[np.float64],
        q_meas: NDArray[np.float64],
        v_meas: NDArray[np.float64],
    ) -> NDArray[np.float64]:
        """Run one control period.

        Args:
            q_ref: Reference positions ``(B, nv)``, rad.
            v_ref: Reference velocities ``(B, nv)``, rad/s.
            a_ref: Reference accelerations ``(B, nv)``, rad/s².
            q_meas: Measured positions ``(B, nv)``, rad.
            v_meas: Measured velocities ``(B, nv)``, rad/s.

        Returns:
            Commanded joint torques ``(B, nv)``, N·m, within the effort limits.
        """

    @property
    def uses_estimate(self) -> bool:
        """Whether :meth:`step_estimated` reads the state estimate (else it is :meth:`step`)."""
        return False

    def step_estimated(
        self,
        q_ref: NDArray[np.float64],
        v_ref: NDArray[np.float64],
        a_ref: NDArray[np.float64],
        q_meas: NDArray[np.float64],
        v_meas: NDArray[np.float64],
        q_hat: NDArray[np.float64],
        v_hat: NDArray[np.float64],
    ) -> NDArray[np.float64]:
        """Run one control period with a state estimate beside the measurements.

        Args:
            q_ref: Reference positions ``(B, nv)``, rad.
            v_ref: Reference velocities ``(B, nv)``, rad/s.
            a_ref: Reference accelerations ``(B, nv)``, rad/s².
            q_meas: Measured positions ``(B, nv)``, rad.
            v_meas: Measured velocities ``(B, nv)``, rad/s.
            q_hat: Estimated positions ``(B, nv)``, rad (the measured ones where
                the estimate is not valid).
            v_hat: Estimated velocities ``(B, nv)``, rad/s (likewise).

        Returns:
            Commanded joint torques ``(B, nv)``, N·m. A controller that uses no
            estimate (the default) returns :meth:`step` of the measurements.
        """
        return self.step(q_ref, v_ref, a_ref, q_meas, v_meas)

    @property
    @abc.abstractmethod
    def gains(self) -> NDArray[np.float64]:
        """Gains in use at the last step, ``(B, nv, 3)`` holding ``Kp, Ki, Kd``."""

    def _check_batch(self, batch: int) -> int:
        if isinstance(batch, bool) or not isinstance(batch, int | np.integer) or batch < 1:
            raise ValueError(f"batch must be a positive integer, got {batch!r}")
        return int(batch)


@runtime_checkable
class GainScaled(Protocol):
    """A controller whose proportional and integral gains a factor ``β`` can scale.

    The hook of fault-tolerant control (:mod:`fdi.monitor.tolerance`);
    :class:`fdi.control.pid.PID` and the fuzzy PID provide it.
    """

    def set_gain_scale(self, scale: ArrayLike | None) -> None:
        """Scale ``Kp`` and ``Ki`` by ``β`` ``(B, nv)`` from the next step on; ``None`` unscales."""
        ...
