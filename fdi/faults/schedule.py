"""A batch's faults over a common time grid, applied step by step by the closed loop.

:class:`FaultSchedule` resolves every row's faults once (see
:func:`~fdi.faults.validate_faults`) and splits the run into segments between
consecutive onset and end steps; inside a segment the set of active faults is
constant, so each segment's parameters (summed biases, multiplied gains, reduced
limits, masks) are computed once and every step costs a handful of numpy
operations over the batch. The loop calls, at step ``k`` (``t = k dt``)::

    y_q, y_v = faults.sensor(y_q, y_v, k)         measured signals
    tau = faults.actuator(tau_cmd, k)             before the effort-limit clip
    tau += faults.external(q, k) + faults.friction(v, k)     true state
    labels = faults.labels(k)                     ground truth (B, nv)

In a window, per joint (several faults on one joint compose in this order)::

    actuator:  tau = (1 - s_loe) tau_cmd + s_bias ; tau = clip(tau, -s_sat, s_sat) ;
               stuck: tau = tau(k0)
    sensor:    y = (1 + s_gain) y + s_bias + s_drift (t - t0) + s_noise n_k ;
               freeze: y = y(k0) ; dropout: y = NaN (with the dropout probability)
    external:  tau_ext = s_step + A sin(2 pi f (t - t0) + phase)
                         + s_imp sin(pi (k - k0 + 1/2) / N)       (impulse, N window steps)
                         + J_p(q)^T F                             (collision, world force F)

The half-sine impulse over its ``N`` steps has the integral
``s_imp dt / sin(pi / (2 N))``, which tends to ``2 s_imp duration / pi``.
The stuck torque and the frozen value are latched at the first step of the
window the function is called for (the onset, when called every step);
:meth:`FaultSchedule.reset` clears the latches.

Each fault is applied by the family its kind names (:mod:`fdi.faults.family`);
the families of one stage apply in the order their kinds were registered (the
shipped ones in the order above).

Label codes: pinned in each kind's entry (:mod:`fdi.faults.table`; 0 healthy,
else the kind's ``code``).
Where two faults overlap on a joint, its label is the fault started last (on a
tie, the later one in the scenario's list).
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np

from fdi.errors import ConfigError
from fdi.faults.family import FamilyContext, Items, Stage
from fdi.faults.plant import PlantChanges
from fdi.faults.spec import FAULTS, FaultSpec
from fdi.faults.validate import ResolvedFault, validate_faults
from fdi.robot import Robot

__all__ = ["LABEL_DTYPE", "FaultSchedule"]

#: dtype of the ground-truth label arrays.
LABEL_DTYPE = np.int8

_Entry = tuple[int, ResolvedFault]  # (row, fault)


class FaultSchedule:
    """The faults of a batch of scenarios that share a robot and a time grid.

    Args:
        robot: The nominal arm (joint names, links, effort limits, kinematics
            for collision forces).
        faults: Per row of the batch, its faults (specs, scenario tables,
            command-line strings or resolved faults).
        dt: Control period, s.
        n_steps: Steps in the run (its duration is ``n_steps * dt``).
        seeds: Per row, the scenario's seed (default 0), for random faults
            without a ``seed`` of their own.
        sources: Per row, a name for error messages (default ``"row <b>"``).

    Attributes:
        robot: The nominal arm.
        dt: Control period, s.
        n_steps: Steps in the run.
        batch: Number of rows ``B``.
        nv: Number of joints.
        seeds: Per row, the seed of its random faults.
        faults: Per row, its resolved faults (joints, frames, window steps).
        entries: Every ``(row, fault)`` of the batch, row by row; the order of
            :meth:`active`.

    Raises:
        ConfigError: On any bad fault, naming ``faults[i].<key>`` and its row.
    """

    def __init__(
        self,
        robot: Robot,
        faults: Sequence[Sequence[FaultSpec | ResolvedFault | Mapping[str, Any] | str]],
        *,
        dt: float,
        n_steps: int,
        seeds: Sequence[int] | None = None,
        sources: Sequence[str] | None = None,
    ) -> None:
        batch = len(faults)
        if batch == 0:
            raise ConfigError("a fault schedule needs a batch of at least one row", key="faults")
        if seeds is not None and len(seeds) != batch:
            raise ConfigError(f"expected {batch} seeds, got {len(seeds)}", key="seeds")
        if sources is not None and len(sources) != batch:
            raise ConfigError(f"expected {batch} sources, got {len(sources)}", key="sources")
        if not (isinstance(n_steps, int | np.integer) and n_steps > 0):
            raise ConfigError(f"must be an integer > 0, got {n_steps!r}", key="n_steps")
        self.robot = robot
        self.dt = float(dt)
        self.n_steps = int(n_steps)
        self.batch = batch
        self.nv = robot.nv
        self.seeds = tuple(int(s) for s in (seeds if seeds is not None else [0] * batch))
        names = list(sources) if sources is not None else [f"row {b}" for b in range(batch)]
        self.faults: tuple[tuple[ResolvedFault, ...], ...] = tuple(
            validate_faults(row, robot, duration=n_steps * self.dt, dt=self.dt, source=names[b])
            for b, row in enumerate(faults)
        )
        self.entries: tuple[_Entry, ...] = tuple(
            (b, f) for b, row in enumerate(self.faults) for f in row
        )
        ent = self.entries
        self._k0 = np.array([f.k_start for _, f in ent], dtype=np.int64)
        self._k1 = np.array([f.k_end for _, f in ent], dtype=np.int64)
        self._changes = np.unique(np.concatenate([[0, self.n_steps], self._k0, self._k1]))
        ctx = FamilyContext(robot, (batch, self.nv), self.dt, self.seeds)
        self._families: list[Any] = []  # one per family with items, in registration order
        self._stage: dict[Stage, list[Any]] = {s: [] for s in Stage}
        present = {f.spec.type for _, f in ent}
        kinds = [k for k in FAULTS.entries() if k.name in present]
        for family in dict.fromkeys(k.family for k in kinds):
            items = Items(ent, {k.name for k in kinds if k.family is family})
            if items.n:
                instance = family(items, ctx)
                self._families.append(instance)
                self._stage[family.STAGE].append(instance)
        self._payload = np.zeros(batch)
        self._prepare_labels()
        self.reset()

    # -- construction ---------------------------------------------------------------------------

    def _prepare_labels(self) -> None:
        """One label item per (fault, joint it marks), ranked by (onset, list order)."""
        rows, joints, codes, rank_keys, e = [], [], [], [], []
        for i, (b, f) in enumerate(self.entries):
            for j in f.label_joints:
                rows.append(b)
                joints.append(j)
                codes.append(f.spec.code)
                rank_keys.append((f.k_start, i))
                e.append(i)
        order = sorted(range(len(rows)), key=lambda n: rank_keys[n])
        rank = np.empty(len(rows), dtype=np.int64)
        rank[order] = np.arange(len(rows))
        self._l_row = np.array(rows, dtype=np.intp)
        self._l_joint = np.array(joints, dtype=np.intp)
        self._l_code = np.array(codes, dtype=LABEL_DTYPE)
        self._l_rank = rank
        self._l_code_by_rank = self._l_code[order] if rows else self._l_code
        self._l_e = np.array(e, dtype=np.intp)
        self._l_seg = (-1, -1)
        self._l_cache = np.zeros((self.batch, self.nv), dtype=LABEL_DTYPE)

    # -- segments ------------------------------------------------------------------------------

    def reset(self) -> None:
        """Forget the latched stuck torques and frozen values (before a new run)."""
        for family in self._families:
            family.reset()
        self._seg = (-1, -1)  # [k_lo, k_hi) of the cached segment

    def _segment(self, k: int) -> tuple[int, int]:
        if not 0 <= k < self.n_steps:
            raise ValueError(f"step {k} is outside the run [0, {self.n_steps})")
        s = int(np.searchsorted(self._changes, k, side="right"))
        return int(self._changes[s - 1]), int(self._changes[s])

    def active(self, k: int) -> np.ndarray:
        """Per entry of :attr:`entries`, whether its window holds step ``k``: ``(E,)`` bool."""
        return (self._k0 <= k) & (k < self._k1)

    def _at(self, k: int) -> None:
        """Enter the segment of step ``k`` unless it is the current one."""
        lo, hi = self._seg
        if lo <= k < hi:
            return
        self._seg = self._segment(k)
        on = self.active(k)
        for family in self._families:
            family.enter(on)
        self._payload = np.zeros(self.batch)
        for family in self._stage[Stage.PLANT]:
            self._payload += family.payload_kg

    # -- what the loop calls each step ---------------------------------------------------------

    @property
    def has_actuator(self) -> bool:
        """Whether some row has an actuator fault."""
        return bool(self._stage[Stage.ACTUATOR])

    @property
    def has_sensor(self) -> bool:
        """Whether some row has a sensor fault."""
        return bool(self._stage[Stage.SENSOR])

    @property
    def has_external(self) -> bool:
        """Whether some row has an external torque or collision."""
        return bool(self._stage[Stage.EXTERNAL])

    @property
    def has_friction(self) -> bool:
        """Whether some row has a friction fault."""
        return bool(self._stage[Stage.FRICTION])

    def actuator(self, tau_cmd: np.ndarray, k: int, out: np.ndarray | None = None) -> np.ndarray:
        """Torque the actuators deliver at step ``k`` for the commanded ``tau_cmd`` (B, nv).

        Args:
            tau_cmd: Controller output, N·m, ``(B, nv)``; not modified.
            k: Step index.
            out: Array to write into (may be ``tau_cmd``); default a new one.
        """
        self._at(k)
        if out is None:
            out = np.array(tau_cmd, dtype=np.float64)
        elif out is not tau_cmd:
            out[...] = tau_cmd
        for family in self._stage[Stage.ACTUATOR]:
            family.apply(out, k)
        return out

    def sensor(
        self,
        q_meas: np.ndarray,
        v_meas: np.ndarray,
        k: int,
        out: tuple[np.ndarray, np.ndarray] | None = None,
    ) -> tuple[np.ndarray, np.ndarray]:
        """Measured positions and velocities at step ``k`` with the sensor faults applied.

        Args:
            q_meas: Healthy measured positions, rad, ``(B, nv)``; not modified.
            v_meas: Healthy measured velocities, rad/s, ``(B, nv)``; not modified.
            k: Step index.
            out: Arrays to write into (may be the inputs); default new ones.
        """
        self._at(k)
        if out is None:
            out = (np.array(q_meas, dtype=np.float64), np.array(v_meas, dtype=np.float64))
        else:
            for src, dst in zip((q_meas, v_meas), out, strict=True):
                if dst is not src:
                    dst[...] = src
        for family in self._stage[Stage.SENSOR]:
            family.apply(out[0], 0, k)
            family.apply(out[1], 1, k)
        return out

    def external(self, q: np.ndarray, k: int, out: np.ndarray | None = None) -> np.ndarray:
        """External joint torque at step ``k`` for the true positions ``q`` (B, nv), N·m.

        Args:
            q: True joint positions, rad, ``(B, nv)`` (collision kinematics).
            k: Step index.
            out: Array to write into; default a new one.
        """
        self._at(k)
        if out is None:
            out = np.zeros((self.batch, self.nv))
        else:
            out[...] = 0.0
        for family in self._stage[Stage.EXTERNAL]:
            family.apply(out, q, k)
        return out

    def friction(self, v: np.ndarray, k: int, out: np.ndarray | None = None) -> np.ndarray:
        """Added friction torque at step ``k`` for the true velocities ``v`` (B, nv), N·m.

        ``tau_f = -(viscous v + coulomb tanh(v / epsilon))`` on the faulty joints, 0 elsewhere.
        """
        self._at(k)
        if out is None:
            out = np.zeros((self.batch, self.nv))
        else:
            out[...] = 0.0
        for family in self._stage[Stage.FRICTION]:
            family.apply(out, v, k)
        return out

    def payload_kg(self, k: int) -> np.ndarray:
        """Mass each row's true model carries at its end-effector at step ``k``, kg: ``(B,)``."""
        self._at(k)
        return self._payload.copy()

    def plant_changes(self) -> PlantChanges:
        """When and how the true models of the batch change (payload masses, friction rows)."""
        plant = [f.items for f in self._stage[Stage.PLANT]]
        e = np.concatenate([p.e for p in plant]) if plant else np.zeros(0, dtype=np.intp)
        rows = np.concatenate([p.row for p in plant]) if plant else e
        sizes = np.concatenate([p.size for p in plant]) if plant else np.zeros(0)
        bounds = np.concatenate([self._k0[e], self._k1[e]])
        steps = sorted({int(x) for x in bounds} - {self.n_steps})
        masses: set[float] = set()
        for k in sorted(set(steps) | {0}):
            on = self.active(k)[e]
            m = np.zeros(self.batch)
            np.add.at(m, rows[on], sizes[on])
            masses.update(float(x) for x in m)
        friction = [int(r) for f in self._stage[Stage.FRICTION] for r in f.items.row]
        return PlantChanges(
            payload_steps=tuple(steps),
            payload_masses=tuple(sorted(masses)) if steps else (),
            friction_rows=tuple(sorted(set(friction))),
        )

    # -- ground truth --------------------------------------------------------------------------

    def labels(self, k: int) -> np.ndarray:
        """Ground-truth label codes at step ``k``: ``(B, nv)`` of :data:`LABEL_DTYPE`.

        0 is healthy, else the :attr:`FaultKind.code` of the fault active on the
        joint (the one started last where faults overlap).
        """
        lo, hi = self._l_seg
        if not lo <= k < hi:
            self._l_seg = self._segment(k)
            self._l_cache = self._labels_at(k)
        return self._l_cache.copy()

    def _labels_at(self, k: int) -> np.ndarray:
        out = np.zeros((self.batch, self.nv), dtype=LABEL_DTYPE)
        on = self.active(k)[self._l_e] if self._l_e.size else np.zeros(0, dtype=bool)
        if on.any():
            best = np.full((self.batch, self.nv), -1, dtype=np.int64)
            np.maximum.at(best, (self._l_row[on], self._l_joint[on]), self._l_rank[on])
            hit = best >= 0
            out[hit] = self._l_code_by_rank[best[hit]]
        return out

    def label_series(self, start: int = 0, stop: int | None = None) -> np.ndarray:
        """Label codes of steps ``start .. stop - 1``: ``(steps, B, nv)`` of :data:`LABEL_DTYPE`."""
        stop = self.n_steps if stop is None else stop
        if not 0 <= start <= stop <= self.n_steps:
            raise ValueError(f"steps [{start}, {stop}) are outside the run [0, {self.n_steps}]")
        out = np.zeros((stop - start, self.batch, self.nv), dtype=LABEL_DTYPE)
        k = start
        while k < stop:
            _, hi = self._segment(k)
            out[k - start : min(hi, stop) - start] = self._labels_at(k)
            k = hi
        return out
