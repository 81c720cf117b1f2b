"""The shipped fault families: actuator, sensor, external, friction and payload.

Each family holds the items of its faults (one per fault, or per fault and
channel for sensor faults) and, for the current segment of constant active
set, the parameters it applies at every step: :meth:`enter` computes them from
the active mask, :meth:`apply` uses them (see :mod:`fdi.faults.family`). The
equations are those of :mod:`fdi.faults.schedule`; the kinds each family takes
are named in :mod:`fdi.faults.table`.
"""

from __future__ import annotations

from typing import ClassVar

import numpy as np
import pinocchio as pin

from fdi.faults.family import Adder, Draws, FamilyContext, Items, Latch, Stage, dense
from fdi.faults.plant import friction_torque

__all__ = ["ActuatorFaults", "ExternalFaults", "FrictionFaults", "PayloadFaults", "SensorFaults"]


class ActuatorFaults:
    """Loss of effectiveness, bias, saturation and stuck actuators."""

    STAGE: ClassVar[Stage] = Stage.ACTUATOR

    def __init__(self, items: Items, ctx: FamilyContext):
        self.items, self.shape = items, ctx.shape
        self.reset()

    def reset(self) -> None:
        self.latch = Latch(self.items.n)

    def enter(self, on: np.ndarray) -> None:
        it, shape = self.items, self.shape
        if it.n:
            it.set_active(on)
        loe, bias, sat = (
            it.active(t) for t in ("loss_of_effectiveness", "actuator_bias", "actuator_saturation")
        )
        self.gain = dense(shape, 1.0, it, loe, 1.0 - it.size[loe], np.multiply)
        self.bias = dense(shape, 0.0, it, bias, it.size[bias], np.add)
        self.limit = dense(shape, np.inf, it, sat, it.size[sat], np.minimum)
        self.stuck = it.active("actuator_stuck")
        self.hold: tuple[np.ndarray, np.ndarray] | None = None

    def apply(self, tau: np.ndarray, k: int) -> None:
        if self.gain is not None:
            tau *= self.gain  # tau = (1 - size) tau_cmd
        if self.bias is not None:
            tau += self.bias  # tau += size
        if self.limit is not None:
            np.clip(tau, -self.limit, self.limit, out=tau)  # |tau| <= size
        if self.stuck.size:
            if self.hold is None:
                self.hold = self.latch.hold(self.items, self.stuck, tau)
            np.copyto(tau, self.hold[1], where=self.hold[0])  # tau = tau(k0)


class _Channel:
    """Segment parameters of one sensor channel."""

    gain: np.ndarray | None
    offset: np.ndarray | None
    rate: np.ndarray | None
    noise: Adder | None
    freeze: np.ndarray
    hold: tuple[np.ndarray, np.ndarray] | None
    lost: np.ndarray | None
    maybe_lost: np.ndarray


class SensorFaults:
    """Gain, bias, drift, noise, freeze and dropout of measured positions and velocities.

    Random faults draw from their own seeded streams (:class:`fdi.faults.family.Draws`).
    """

    STAGE: ClassVar[Stage] = Stage.SENSOR

    def __init__(self, items: Items, ctx: FamilyContext):
        self.items, self.shape, self.dt = items, ctx.shape, ctx.dt
        seeds = ctx.seeds
        specs = items.specs
        entropy = np.array(
            [
                s.seed if s.seed is not None else seeds[r]
                for s, r in zip(specs, items.row, strict=True)
            ],
            dtype=object,
        )
        index = np.array([f.index for f in items.faults], dtype=np.int64)
        self.prob = np.array([s.dropout_probability for s in specs])
        self.t0 = np.array([s.t for s in specs])
        noisy = np.array([s.type == "sensor_noise" for s in specs], dtype=bool)
        lossy = np.array([s.type == "sensor_dropout" for s in specs], dtype=bool)
        lossy &= self.prob < 1.0
        # Each random item draws from its own stream; slot = its row in the draws of its kind.
        self.slot = np.full(items.n, -1, dtype=np.intp)
        self.slot[noisy] = np.arange(int(noisy.sum()))
        self.slot[lossy] = np.arange(int(lossy.sum()))
        ch, k0 = items.channel, items.k0
        self.normal = Draws(entropy[noisy], index[noisy], ch[noisy], k0[noisy], normal=True)
        self.uniform = Draws(entropy[lossy], index[lossy], ch[lossy], k0[lossy], normal=False)
        self.used = [bool(np.any(ch == 0)), bool(np.any(ch == 1))]
        self.reset()

    def reset(self) -> None:
        self.latch = Latch(self.items.n)

    def enter(self, on: np.ndarray) -> None:
        it, shape, nv = self.items, self.shape, self.shape[1]
        if it.n:
            it.set_active(on)
        self.channels: list[_Channel | None] = []
        for c in (0, 1):
            if not self.used[c]:
                self.channels.append(None)
                continue
            p = _Channel()
            gain, bias, drift = (
                it.active(t, c) for t in ("sensor_gain", "sensor_bias", "sensor_drift")
            )
            p.gain = dense(shape, 1.0, it, gain, 1.0 + it.size[gain], np.multiply)
            # offset = sum bias - sum size t0 ; drift adds rate t, rate = sum size
            both = np.concatenate([bias, drift])
            values = np.concatenate([it.size[bias], -it.size[drift] * self.t0[drift]])
            p.offset = dense(shape, 0.0, it, both, values, np.add)
            p.rate = dense(shape, 0.0, it, drift, it.size[drift], np.add)
            noise = it.active("sensor_noise", c)
            p.noise = Adder(it, noise, nv) if noise.size else None
            p.freeze = it.active("sensor_freeze", c)
            p.hold = None
            drop = it.active("sensor_dropout", c)
            certain = drop[self.prob[drop] >= 1.0]
            p.lost = dense(shape, 0.0, it, certain, np.ones(certain.size), np.add)
            if p.lost is not None:
                p.lost = p.lost > 0
            p.maybe_lost = drop[self.prob[drop] < 1.0]
            self.channels.append(p)

    def apply(self, y: np.ndarray, c: int, k: int) -> None:
        p, it = self.channels[c], self.items
        if p is None:
            return
        if p.gain is not None:
            y *= p.gain  # y = (1 + size) y
        if p.offset is not None:
            y += p.offset  # y += size (bias) ; y += size (t - t0) (drift, with the next line)
        if p.rate is not None:
            y += p.rate * (k * self.dt)
        if p.noise is not None:  # y += size n_k, n_k ~ N(0, 1)
            sel = p.noise.sel
            p.noise.add(y, it.size[sel] * self.normal.values(self.slot[sel], k))
        if p.freeze.size:
            if p.hold is None:
                p.hold = self.latch.hold(it, p.freeze, y)
            np.copyto(y, p.hold[1], where=p.hold[0])  # y = y(k0)
        if p.lost is not None:
            y[p.lost] = np.nan
        sel = p.maybe_lost
        if sel.size:  # lost with probability p: u_k < p, u_k ~ U[0, 1)
            hit = sel[self.uniform.values(self.slot[sel], k) < self.prob[sel]]
            y[it.row[hit], it.joint[hit]] = np.nan


class ExternalFaults:
    """Joint torque steps, sines and impulses, and collision forces through J^T.

    Collision points become frames of a copy of the robot's model, so that a
    point's Jacobian is one Pinocchio call on its own workspace.
    """

    STAGE: ClassVar[Stage] = Stage.EXTERNAL

    def __init__(self, items: Items, ctx: FamilyContext):
        self.items, self.shape, self.dt = items, ctx.shape, ctx.dt
        robot = ctx.robot
        specs = items.specs
        self.t0 = np.array([s.t for s in specs])
        self.omega = np.array([2.0 * np.pi * (s.frequency or 0.0) for s in specs])
        self.phase = np.array([s.phase or 0.0 for s in specs])
        self.n_window = np.array([max(f.n_window, 1) for f in items.faults], dtype=np.float64)
        self.model = pin.Model(robot.model)
        points: dict[tuple[int, tuple[float, ...]], int] = {}
        self.frame, self.force = [], []
        for f, s in zip(items.faults, specs, strict=True):
            fid, force = -1, np.zeros(3)
            if f.frame_id is not None and s.direction is not None:
                point = tuple(s.point or (0.0, 0.0, 0.0))
                if (f.frame_id, point) not in points:
                    link = self.model.frames[f.frame_id]
                    placement = link.placement * pin.SE3(np.eye(3), np.array(point))
                    frame = pin.Frame(
                        f"collision_point_{len(points)}",
                        link.parentJoint,
                        f.frame_id,
                        placement,
                        pin.FrameType.OP_FRAME,
                    )
                    points[f.frame_id, point] = int(self.model.addFrame(frame, False))
                fid = points[f.frame_id, point]
                force = s.size * np.array(s.direction) / np.linalg.norm(s.direction)
            self.frame.append(fid)
            self.force.append(force)
        self.data = self.model.createData()

    def reset(self) -> None:
        pass

    def enter(self, on: np.ndarray) -> None:
        it, nv = self.items, self.shape[1]
        if it.n:
            it.set_active(on)
        step = it.active("external_step")
        self.step = dense(self.shape, 0.0, it, step, it.size[step], np.add)
        sine, imp = it.active("external_sine"), it.active("external_impulse")
        self.sine = Adder(it, sine, nv) if sine.size else None
        self.impulse = Adder(it, imp, nv) if imp.size else None
        coll = it.active("collision")
        self.collisions = [(int(it.row[i]), self.frame[i]) for i in coll.tolist()]
        if coll.size:
            self.coll_force = np.array([self.force[i] for i in coll.tolist()])  # (m, 3)
            self.coll_adder = Adder(it, coll, nv)
            self.coll_rows = it.row[coll]
            self.jac = np.empty((coll.size, 6, nv))

    def apply(self, out: np.ndarray, q: np.ndarray, k: int) -> None:
        it = self.items
        if self.step is not None:
            out += self.step
        if self.sine is not None:  # A sin(2 pi f (t - t0) + phase)
            sel = self.sine.sel
            arg = self.omega[sel] * (k * self.dt - self.t0[sel]) + self.phase[sel]
            self.sine.add(out, it.size[sel] * np.sin(arg))
        if self.impulse is not None:  # s sin(pi (k - k0 + 1/2) / N)
            sel = self.impulse.sel
            arg = np.pi * (k - it.k0[sel] + 0.5) / self.n_window[sel]
            self.impulse.add(out, it.size[sel] * np.sin(arg))
        if self.collisions:
            world, jac = pin.LOCAL_WORLD_ALIGNED, self.jac
            for i, (row, fid) in enumerate(self.collisions):
                jac[i] = pin.computeFrameJacobian(self.model, self.data, q[row], fid, world)
            # tau_ext = J_p(q)^T F, J_p the linear rows of the point frame's Jacobian
            tau = np.einsum("mi,mij->mj", self.coll_force, jac[:, :3])
            if self.coll_adder.unique_rows:
                out[self.coll_rows] += tau
            else:
                np.add.at(out, self.coll_rows, tau)


class FrictionFaults:
    """Added viscous and smoothed Coulomb friction on the true joint velocities."""

    STAGE: ClassVar[Stage] = Stage.FRICTION

    def __init__(self, items: Items, ctx: FamilyContext):
        self.items, self.shape = items, ctx.shape
        self.viscous = np.array([s.viscous or 0.0 for s in items.specs])
        self.coulomb = np.array([s.coulomb or 0.0 for s in items.specs])
        self.epsilon = np.array([s.friction_epsilon for s in items.specs])

    def reset(self) -> None:
        pass

    def enter(self, on: np.ndarray) -> None:
        if self.items.n:
            self.items.set_active(on)
        sel = self.items.active("friction")
        self.adder = Adder(self.items, sel, self.shape[1]) if sel.size else None

    def apply(self, out: np.ndarray, v: np.ndarray, k: int) -> None:
        if self.adder is None:
            return
        sel = self.adder.sel
        # tau_f = -(viscous v + coulomb tanh(v / epsilon))
        tau = friction_torque(
            v[self.adder.index], self.viscous[sel], self.coulomb[sel], self.epsilon[sel]
        )
        self.adder.add(out, tau)


class PayloadFaults:
    """Point masses at the end-effector frame of the true model (see :mod:`fdi.faults.plant`)."""

    STAGE: ClassVar[Stage] = Stage.PLANT

    def __init__(self, items: Items, ctx: FamilyContext):
        self.items = items
        self.payload_kg = np.zeros(ctx.shape[0])

    def reset(self) -> None:
        pass

    def enter(self, on: np.ndarray) -> None:
        it = self.items
        self.payload_kg = np.zeros(self.payload_kg.shape[0])
        if it.n:
            it.set_active(on)
            sel = it.active("payload")
            np.add.at(self.payload_kg, it.row[sel], it.size[sel])
