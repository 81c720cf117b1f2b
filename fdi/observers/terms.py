"""Nominal-model quantities of one control step, computed once and shared by the observers.

The loop calls the observers once per step ``k`` (time ``t_k = k dt``) with the
measured ``q_k``, ``v_k`` and the commanded ``tau_k``, which is then held over
``[t_k, t_{k+1}]``. Every observer of :mod:`fdi.observers` is built on the
one-step inverse-dynamics residual, available from step 1 on (one batched RNEA
call per step)::

    a_{k-1} = (v_k - v_{k-1}) / dt                          mean acceleration over the step
    raw_k   = RNEA(q_{k-1}, v_{k-1}, a_{k-1}) - tau_{k-1}    (N m)

For a plant integrated by semi-implicit Euler with the torque held (the loop's
default), ``M(q_{k-1}) a_{k-1} = tau_{k-1} + tau_ext - C v - g`` exactly, so
noise-free ``raw_k`` equals the unmodelled torque ``tau_ext`` of step ``k-1``; for a
continuous plant it is first-order accurate in ``dt``. It also carries the whole
momentum balance of the step: with ``p = M(q) v`` and ``dM/dt = C + C^T``,

    p_k - p_{k-1} = du_k + dt raw_k,   du_k = (M_k - M_{k-1}) v_k + dt (tau_{k-1} - C v - g)

where ``du_k`` is the integral of ``tau + C^T v - g`` over the step (``C^T v - g =
dM/dt v - C v - g``, with ``dt dM/dt v = (M_k - M_{k-1}) v_k``, exact over the
step). So the momentum observer and the Kalman filter need ``raw_k`` only; the
mass matrix ``M(q_k)`` (Pinocchio's CRBA, one call per row, about 3 µs on the
7-joint Panda against 25 µs for the ``nv + 1`` RNEA columns ``M e_j = RNEA(q, 0,
e_j) - RNEA(q, 0, 0)``, which it equals to 1.4e-14 of its norm) is evaluated every
``mass_every`` steps for the Kalman filter's measurement covariance.

In a closed loop the terms of step ``k`` are taken in two calls:
:meth:`DynamicsTerms.measure` with ``q_k``, ``v_k`` (``raw_k`` needs ``tau_{k-1}``
only, so the observers can step before the controller acts) and
:meth:`DynamicsTerms.command` with ``tau_k``; :meth:`DynamicsTerms.update` is both.

Measurements that are not finite (a sensor dropout) are replaced, row by row,
by the last finite sample (zeros before the first); :attr:`DynamicsTerms.measured`
flags the rows whose current sample was finite.
"""

from __future__ import annotations

import math
from types import ModuleType
from typing import ClassVar

import numpy as np

from fdi import _interrupt
from fdi.robot import Robot

__all__ = ["DynamicsTerms"]


class DynamicsTerms:
    """Shared per-step quantities over a batch (see the module docstring for the equations).

    Args:
        robot: The nominal model.
        dt: Control period, s.
        mass_every: Evaluate ``M(q_k)`` at the steps ``k`` that are multiples of this
            (0: never).

    Attributes:
        batch: Number of rows since the last :meth:`reset`.
        step: Index ``k`` of the last update (-1 before the first).
        q, v, tau: Held measured position, velocity and commanded torque of step ``k``, (B, nv).
        measured: Rows whose position and velocity at step ``k`` were finite, (B,).
        raw: One-step residual ``raw_k`` (zeros at step 0), (B, nv), N m.
        mass: ``M(q_j)`` at the last evaluation step ``j <= k``, (B, nv, nv).
        mass_updated: Whether ``mass`` was evaluated at this step.
    """

    #: :mod:`fdi.observers._terms_kernel`, once a terms object has switched to it.
    _kernels: ClassVar[ModuleType | None] = None

    def __init__(self, robot: Robot, dt: float, *, mass_every: int = 0) -> None:
        if not (math.isfinite(dt) and dt > 0.0):
            raise ValueError(f"dt must be a finite period > 0 s, got {dt}")
        if isinstance(mass_every, bool) or not isinstance(mass_every, int) or mass_every < 0:
            raise ValueError(f"mass_every must be an integer >= 0 (steps), got {mass_every!r}")
        self.robot = robot
        self.dt = float(dt)
        self.mass_every = mass_every
        self._compiled = False  # measure() takes the samples in the kernel (use_compiled)
        self.reset(1)

    @property
    def compiled(self) -> bool:
        """Whether :meth:`measure` runs the compiled kernel (:mod:`fdi.observers._terms_kernel`)."""
        return self._compiled

    def use_compiled(self, on: bool = True) -> None:
        """Take the samples with the compiled kernel (``on``, bit for bit) or numpy.

        The kernel module (and numba) is imported on the first call with ``on``.
        """
        if on and DynamicsTerms._kernels is None:
            # compiled at import (Ctrl-C waits for its end); on the class: picklable instances
            DynamicsTerms._kernels = _interrupt.import_module("fdi.observers._terms_kernel")
        self._compiled = bool(on)

    def reset(self, batch: int) -> None:
        """Forget the past and size the buffers for ``batch`` rows."""
        if isinstance(batch, bool) or not isinstance(batch, int | np.integer) or batch < 1:
            raise ValueError(f"batch must be an integer >= 1, got {batch!r}")
        nv = self.robot.nv
        self.batch = b = int(batch)
        self.step = -1
        shape = (b, nv)
        self.q, self.v, self.tau = np.zeros(shape), np.zeros(shape), np.zeros(shape)
        self._q0, self._v0, self._tau0 = np.zeros(shape), np.zeros(shape), np.zeros(shape)
        self.measured = np.ones(b, dtype=bool)
        self.raw = np.zeros(shape)
        self._acc = np.zeros(shape)
        self.mass = np.zeros((b, nv, nv))
        self.mass_updated = False

    def update(self, q_meas: np.ndarray, v_meas: np.ndarray, tau_cmd: np.ndarray) -> None:
        """Take step ``k``'s measurements and command, arrays (B, nv); compute the terms.

        The same as :meth:`measure` then :meth:`command`.
        """
        self.measure(q_meas, v_meas)
        self.command(tau_cmd)

    def measure(self, q_meas: np.ndarray, v_meas: np.ndarray) -> None:
        """Take step ``k``'s measurements (B, nv) and compute the terms of step ``k``.

        ``raw_k`` needs the command of step ``k - 1`` only, so the terms (and the
        observers stepped on them) are known before the controller gives ``tau_k``,
        which :meth:`command` then takes.
        """
        self._check("q_meas", q_meas)
        self._check("v_meas", v_meas)
        # Swap buffers: what was step k is now step k - 1.
        self._q0, self.q = self.q, self._q0
        self._v0, self.v = self.v, self._v0
        self.step += 1
        kernels = DynamicsTerms._kernels if self._compiled else None
        if kernels is not None:  # the same, compiled (fdi.observers._terms_kernel)
            kernels.measure_step(
                np.ascontiguousarray(q_meas, dtype=np.float64),
                np.ascontiguousarray(v_meas, dtype=np.float64),
                self.q,
                self.v,
                self._q0,
                self._v0,
                self.measured,
                self._acc,
                1.0 / self.dt,
                self.step == 0,
            )
        else:
            np.copyto(self.q, q_meas)
            np.copyto(self.v, v_meas)
            if math.isfinite(float(self.q.sum() + self.v.sum())):
                self.measured.fill(True)
            else:
                # rows that are not finite keep the previous step's values (zeros after a reset)
                for cur, old in ((self.q, self._q0), (self.v, self._v0)):
                    bad = ~np.isfinite(cur)
                    cur[bad] = old[bad]
                finite = np.isfinite(q_meas).all(axis=1) & np.isfinite(v_meas).all(axis=1)
                np.copyto(self.measured, finite)
            if self.step > 0:
                # a_{k-1} = (v_k - v_{k-1}) / dt
                acc = np.subtract(self.v, self._v0, out=self._acc)
                acc *= 1.0 / self.dt
        self._dynamics()

    def _dynamics(self) -> None:
        """``M(q_k)`` when due, and ``raw_k`` from ``a_{k-1}`` (in ``_acc``) after step 0."""
        self.mass_updated = bool(self.mass_every) and self.step % self.mass_every == 0
        if self.mass_updated:
            self._mass()
        if self.step == 0:
            return
        # raw_k = RNEA(q_{k-1}, v_{k-1}, a_{k-1}) - tau_{k-1}   (tau still holds step k - 1's)
        if self.batch == 1:  # one row: Pinocchio's single-state call, as a batch of one takes
            rnea = self.robot.inverse_dynamics(self._q0[0], self._v0[0], self._acc[0])
            np.subtract(rnea, self.tau[0], out=self.raw[0])
            return
        rnea = self.robot.inverse_dynamics(self._q0, self._v0, self._acc)
        np.subtract(rnea, self.tau, out=self.raw)

    def command(self, tau_cmd: np.ndarray) -> None:
        """Take step ``k``'s command (B, nv), held over the step; a non-finite one holds."""
        self._check("tau_cmd", tau_cmd)
        self._tau0, self.tau = self.tau, self._tau0
        np.copyto(self.tau, tau_cmd)
        if not math.isfinite(float(self.tau.sum())):
            bad = ~np.isfinite(self.tau)
            self.tau[bad] = self._tau0[bad]

    def _check(self, name: str, x: np.ndarray) -> None:
        shape = (self.batch, self.robot.nv)
        if getattr(x, "shape", None) != shape:
            raise ValueError(
                f"{name} must have shape {shape} (batch, nv), got {np.shape(x)}; "
                "call reset(batch) first"
            )

    def _mass(self) -> None:
        """``M(q_k)`` of each row: the composite-rigid-body algorithm (CRBA), symmetric."""
        mass_matrix = self.robot.mass_matrix
        for i in range(self.batch):
            self.mass[i] = mass_matrix(self.q[i])
