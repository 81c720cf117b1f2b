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

Label codes: see :mod:`fdi.faults.spec` (0 healthy, else ``FaultType.code``).
Where two faults overlap on a joint, its label is the fault started last (on a
tie, the later one in the scenario's list).
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np
import pinocchio as pin

from fdi.errors import ConfigError
from fdi.faults._streams import Draws
from fdi.faults.plant import PlantChanges, friction_torque
from fdi.faults.spec import FaultClass, FaultSpec, FaultType, SensorChannel
from fdi.faults.validate import ResolvedFault, validate_faults
from fdi.robot import Robot

__all__ = ["LABEL_DTYPE", "FaultSchedule"]

#: dtype of the ground-truth label arrays.
LABEL_DTYPE = np.int8

_T = FaultType
_Entry = tuple[int, ResolvedFault]  # (row, fault)


class _Items:
    """Arrays of one family: one item per fault entry (per entry and channel for sensors)."""

    def __init__(self, entries: Sequence[_Entry], flat: Sequence[int], types: set[FaultType]):
        sel = []
        for e, (row, f) in zip(flat, entries, strict=True):
            if f.spec.type not in types:
                continue
            ch = f.spec.channel or SensorChannel.POSITION
            channels = {SensorChannel.POSITION: (0,), SensorChannel.VELOCITY: (1,)}.get(ch, (0, 1))
            for c in channels if f.spec.fault_class is FaultClass.SENSOR else (0,):
                sel.append((e, row, f, c))
        self.n = len(sel)
        self.e = np.array([s[0] for s in sel], dtype=np.intp)
        self.row = np.array([s[1] for s in sel], dtype=np.intp)
        self.joint = np.array([-1 if s[2].joint is None else s[2].joint for s in sel], np.intp)
        self.channel = np.array([s[3] for s in sel], dtype=np.intp)
        self.specs = [s[2].spec for s in sel]
        self.faults = [s[2] for s in sel]
        self.size = np.array([s.size if s.size is not None else 0.0 for s in self.specs])
        self.type = [s.type for s in self.specs]

    def of(self, *types: FaultType) -> np.ndarray:
        """Boolean mask of the items of these types."""
        return np.array([t in types for t in self.type], dtype=bool)


def _dense(
    shape: tuple[int, int],
    fill: float,
    rows: np.ndarray,
    cols: np.ndarray,
    values: np.ndarray,
    ufunc: np.ufunc,
) -> np.ndarray:
    out = np.full(shape, fill)
    ufunc.at(out, (rows, cols), values)
    return out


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
        flat = list(range(len(ent)))
        self._act = _Items(
            ent,
            flat,
            {_T.ACTUATOR_BIAS, _T.LOSS_OF_EFFECTIVENESS, _T.ACTUATOR_SATURATION, _T.ACTUATOR_STUCK},
        )
        self._sen = _Items(ent, flat, {t for t in FaultType if t.fault_class is FaultClass.SENSOR})
        self._ext = _Items(
            ent, flat, {_T.EXTERNAL_STEP, _T.EXTERNAL_SINE, _T.EXTERNAL_IMPULSE, _T.COLLISION}
        )
        self._fri = _Items(ent, flat, {_T.FRICTION})
        self._pay = _Items(ent, flat, {_T.PAYLOAD})
        self._prepare_families()
        self._prepare_labels()
        self.reset()

    # -- construction ---------------------------------------------------------------------------

    def _prepare_families(self) -> None:
        s, x, fr = self._sen, self._ext, self._fri
        # Random draws: entropy = the fault's seed, else its scenario's seed.
        ent = np.array(
            [
                sp.seed if sp.seed is not None else self.seeds[r]
                for sp, r in zip(s.specs, s.row, strict=True)
            ],
            dtype=object,
        )
        idx = np.array([f.index for f in s.faults], dtype=np.int64)
        k0 = self._k0[s.e] if s.n else np.zeros(0, np.int64)
        self._prob = np.array([sp.dropout_probability for sp in s.specs])
        # Each random item gets a slot in the draws of its kind.
        noisy = s.of(_T.SENSOR_NOISE)
        lossy = s.of(_T.SENSOR_DROPOUT) & (self._prob < 1.0)
        self._slot = np.full(s.n, -1, dtype=np.intp)
        self._slot[noisy] = np.arange(int(noisy.sum()))
        self._slot[lossy] = np.arange(int(lossy.sum()))
        self._noise = Draws(ent[noisy], idx[noisy], s.channel[noisy], k0[noisy], normal=True)
        self._uniform = Draws(ent[lossy], idx[lossy], s.channel[lossy], k0[lossy], normal=False)
        self._t0 = np.array([sp.t for sp in s.specs])
        # External: sine, impulse and collision parameters.
        self._x_t0 = np.array([sp.t for sp in x.specs])
        self._x_omega = np.array([2 * np.pi * (sp.frequency or 0.0) for sp in x.specs])
        self._x_phase = np.array([sp.phase or 0.0 for sp in x.specs])
        self._x_k0 = np.array([f.k_start for f in x.faults], dtype=np.int64)
        self._x_n = np.array([max(f.n_window, 1) for f in x.faults], dtype=np.float64)
        self._x_frame = [f.frame_id for f in x.faults]
        self._x_point = [np.array(sp.point or (0.0, 0.0, 0.0)) for sp in x.specs]
        self._x_force = [
            sp.size * np.array(sp.direction) / np.linalg.norm(sp.direction)
            if sp.direction is not None
            else np.zeros(3)
            for sp in x.specs
        ]
        self._data = self.robot.model.createData()  # own workspace for the collision kinematics
        # Friction coefficients.
        self._f_visc = np.array([sp.viscous or 0.0 for sp in fr.specs])
        self._f_coul = np.array([sp.coulomb or 0.0 for sp in fr.specs])
        self._f_eps = np.array([sp.friction_epsilon for sp in fr.specs])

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
        self._latched = np.zeros(self._act.n + self._sen.n, dtype=bool)
        self._latch = np.zeros(self._act.n + self._sen.n)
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
        lo, hi = self._seg
        if lo <= k < hi:
            return
        self._seg = self._segment(k)
        on = self.active(k)
        shape = (self.batch, self.nv)
        a, s, x, fr = self._act, self._sen, self._ext, self._fri

        def pick(items: _Items, *types: FaultType) -> np.ndarray:
            return np.flatnonzero(on[items.e] & items.of(*types)) if items.n else np.zeros(0, int)

        # Actuator: products of gains, sums of biases, minimum of limits.
        loe, bias, sat = (
            pick(a, t) for t in (_T.LOSS_OF_EFFECTIVENESS, _T.ACTUATOR_BIAS, _T.ACTUATOR_SATURATION)
        )
        self._a_gain = (
            _dense(shape, 1.0, a.row[loe], a.joint[loe], 1 - a.size[loe], np.multiply)
            if loe.size
            else None
        )
        self._a_bias = (
            _dense(shape, 0.0, a.row[bias], a.joint[bias], a.size[bias], np.add)
            if bias.size
            else None
        )
        self._a_limit = (
            _dense(shape, np.inf, a.row[sat], a.joint[sat], a.size[sat], np.minimum)
            if sat.size
            else None
        )
        self._a_stuck = pick(a, _T.ACTUATOR_STUCK)
        self._a_hold: tuple[np.ndarray, np.ndarray] | None = None
        # Sensor, per channel.
        self._s: list[dict[str, Any]] = []
        for c in (0, 1):

            def ch(*types: FaultType, c: int = c) -> np.ndarray:
                sel = pick(s, *types)
                return sel[s.channel[sel] == c]

            gain, sbias, drift = (ch(t) for t in (_T.SENSOR_GAIN, _T.SENSOR_BIAS, _T.SENSOR_DRIFT))
            drop = ch(_T.SENSOR_DROPOUT)
            certain = drop[self._prob[drop] >= 1.0]
            self._s.append(
                {
                    "gain": _dense(
                        shape, 1.0, s.row[gain], s.joint[gain], 1 + s.size[gain], np.multiply
                    )
                    if gain.size
                    else None,
                    "bias": _dense(shape, 0.0, s.row[sbias], s.joint[sbias], s.size[sbias], np.add)
                    if sbias.size
                    else None,
                    # offset = sum size (t - t0) = rate t - sum size t0
                    "rate": _dense(shape, 0.0, s.row[drift], s.joint[drift], s.size[drift], np.add)
                    if drift.size
                    else None,
                    "rate_t0": _dense(
                        shape,
                        0.0,
                        s.row[drift],
                        s.joint[drift],
                        s.size[drift] * self._t0[drift],
                        np.add,
                    )
                    if drift.size
                    else None,
                    "noise": ch(_T.SENSOR_NOISE),
                    "freeze": ch(_T.SENSOR_FREEZE),
                    "hold": None,
                    "lost": _dense(
                        shape, 0.0, s.row[certain], s.joint[certain], np.ones(certain.size), np.add
                    )
                    > 0
                    if certain.size
                    else None,
                    "maybe_lost": drop[self._prob[drop] < 1.0],
                }
            )
        # External.
        step = pick(x, _T.EXTERNAL_STEP)
        self._x_step = (
            _dense(shape, 0.0, x.row[step], x.joint[step], x.size[step], np.add)
            if step.size
            else None
        )
        self._x_sine = pick(x, _T.EXTERNAL_SINE)
        self._x_imp = pick(x, _T.EXTERNAL_IMPULSE)
        self._x_coll = pick(x, _T.COLLISION).tolist()
        self._f_on = pick(fr, _T.FRICTION)
        pay = pick(self._pay, _T.PAYLOAD)
        self._payload = np.zeros(self.batch)
        np.add.at(self._payload, self._pay.row[pay], self._pay.size[pay])

    # -- what the loop calls each step ---------------------------------------------------------

    @property
    def has_actuator(self) -> bool:
        """Whether some row has an actuator fault."""
        return self._act.n > 0

    @property
    def has_sensor(self) -> bool:
        """Whether some row has a sensor fault."""
        return self._sen.n > 0

    @property
    def has_external(self) -> bool:
        """Whether some row has an external torque or collision."""
        return self._ext.n > 0

    @property
    def has_friction(self) -> bool:
        """Whether some row has a friction fault."""
        return self._fri.n > 0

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
        if self._a_gain is not None:
            out *= self._a_gain  # tau = (1 - size) tau_cmd
        if self._a_bias is not None:
            out += self._a_bias  # tau += size
        if self._a_limit is not None:
            np.clip(out, -self._a_limit, self._a_limit, out=out)  # |tau| <= size
        if self._a_stuck.size:
            if self._a_hold is None:
                self._a_hold = self._hold(self._a_stuck, 0, self._act, out)
            np.copyto(out, self._a_hold[1], where=self._a_hold[0])  # tau = tau(k0)
        return out

    def _hold(
        self, sel: np.ndarray, base: int, items: _Items, y: np.ndarray
    ) -> tuple[np.ndarray, np.ndarray]:
        """Latch the items not latched yet at their value in ``y``; (mask, values) to hold."""
        slot = base + sel
        rows, cols = items.row[sel], items.joint[sel]
        old = self._latched[slot]
        y[rows[old], cols[old]] = self._latch[slot[old]]
        self._latch[slot[~old]] = y[rows[~old], cols[~old]]
        self._latched[slot] = True
        mask = np.zeros(y.shape, dtype=bool)
        values = np.zeros(y.shape)
        mask[rows, cols] = True
        values[rows, cols] = self._latch[slot]
        return mask, values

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
        for c, y in enumerate(out):
            p = self._s[c]
            if p["gain"] is not None:
                y *= p["gain"]  # y = (1 + size) y
            if p["bias"] is not None:
                y += p["bias"]  # y += size
            if p["rate"] is not None:
                y += p["rate"] * (k * self.dt) - p["rate_t0"]  # y += size (t - t0)
            sel = p["noise"]
            if sel.size:  # y += size n_k, n_k ~ N(0, 1)
                np.add.at(
                    y,
                    (self._sen.row[sel], self._sen.joint[sel]),
                    self._sen.size[sel] * self._noise.values(self._slot[sel], k),
                )
            if p["freeze"].size:
                if p["hold"] is None:
                    p["hold"] = self._hold(p["freeze"], self._act.n, self._sen, y)
                np.copyto(y, p["hold"][1], where=p["hold"][0])  # y = y(k0)
            if p["lost"] is not None:
                y[p["lost"]] = np.nan
            sel = p["maybe_lost"]
            if sel.size:  # lost with probability p: u_k < p, u_k ~ U[0, 1)
                hit = sel[self._uniform.values(self._slot[sel], k) < self._prob[sel]]
                y[self._sen.row[hit], self._sen.joint[hit]] = np.nan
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
        x = self._ext
        if self._x_step is not None:
            out += self._x_step
        sel = self._x_sine
        if sel.size:  # A sin(2 pi f (t - t0) + phase)
            arg = self._x_omega[sel] * (k * self.dt - self._x_t0[sel]) + self._x_phase[sel]
            np.add.at(out, (x.row[sel], x.joint[sel]), x.size[sel] * np.sin(arg))
        sel = self._x_imp
        if sel.size:  # s sin(pi (k - k0 + 1/2) / N)
            arg = np.pi * (k - self._x_k0[sel] + 0.5) / self._x_n[sel]
            np.add.at(out, (x.row[sel], x.joint[sel]), x.size[sel] * np.sin(arg))
        for i in self._x_coll:
            out[x.row[i]] += self._collision(q[x.row[i]], i)
        return out

    def _collision(self, q: np.ndarray, item: int) -> np.ndarray:
        """Joint torque ``J_p(q)^T F`` of one collision item at one state ``q`` (nv,).

        With the frame's Jacobian ``J = [J_v; J_w]`` (LOCAL_WORLD_ALIGNED) and the
        point at ``r = R p`` from the frame origin (world axes), the point moves
        with ``J_v - [r]x J_w``, so ``tau = J_v^T F + J_w^T (r x F)``.
        """
        model, data, fid = self.robot.model, self._data, self._x_frame[item]
        jac = pin.computeFrameJacobian(model, data, q, fid, pin.LOCAL_WORLD_ALIGNED)
        r = pin.updateFramePlacement(model, data, fid).rotation @ self._x_point[item]
        force = self._x_force[item]
        return jac[:3].T @ force + jac[3:].T @ np.cross(r, force)

    def friction(self, v: np.ndarray, k: int, out: np.ndarray | None = None) -> np.ndarray:
        """Added friction torque at step ``k`` for the true velocities ``v`` (B, nv), N·m.

        ``tau_f = -(viscous v + coulomb tanh(v / epsilon))`` on the faulty joints, 0 elsewhere.
        """
        self._at(k)
        if out is None:
            out = np.zeros((self.batch, self.nv))
        else:
            out[...] = 0.0
        sel, fr = self._f_on, self._fri
        if sel.size:
            vj = v[fr.row[sel], fr.joint[sel]]
            tau = friction_torque(vj, self._f_visc[sel], self._f_coul[sel], self._f_eps[sel])
            np.add.at(out, (fr.row[sel], fr.joint[sel]), tau)
        return out

    def payload_kg(self, k: int) -> np.ndarray:
        """Mass each row's true model carries at its end-effector at step ``k``, kg: ``(B,)``."""
        self._at(k)
        return self._payload.copy()

    def plant_changes(self) -> PlantChanges:
        """When and how the true models of the batch change (payload masses, friction rows)."""
        p = self._pay
        steps = sorted(
            {int(x) for x in np.concatenate([self._k0[p.e], self._k1[p.e]])} - {self.n_steps}
        )
        masses: set[float] = set()
        for k in sorted(set(steps) | {0}):
            on = self.active(k)[p.e]
            m = np.zeros(self.batch)
            np.add.at(m, p.row[on], p.size[on])
            masses.update(float(x) for x in m)
        return PlantChanges(
            payload_steps=tuple(steps),
            payload_masses=tuple(sorted(masses)) if steps else (),
            friction_rows=tuple(sorted({int(r) for r in self._fri.row})),
        )

    # -- ground truth --------------------------------------------------------------------------

    def labels(self, k: int) -> np.ndarray:
        """Ground-truth label codes at step ``k``: ``(B, nv)`` of :data:`LABEL_DTYPE`.

        0 is healthy, else the :attr:`FaultType.code` of the fault active on the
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
