"""Fuzzy self-tuning PID: the PID law with gains scheduled by a Mamdani rule base.

Per joint and step (the seed's eqs. 17–19, corrected), from the error
``e = q_ref - q_meas`` and its rate ``ec = v_ref - v_meas``:

    E  = clip(k_e e, universe),   EC = clip(k_ec ec, universe),   k = edge / range
    (dKp, dKi, dKd) = s ⊙ K0 ⊙ F(E, EC)          F: Mamdani inference, s: output scales
    K  = clip(K0 + dK, K_min, K_max),   K_min = min ⊙ K0,   K_max = max ⊙ K0

for each of ``K = Kp, Ki, Kd``, then ``Kp <- β Kp``, ``Ki <- β Ki`` where a gain
scale ``β`` is set (:meth:`fdi.control.pid.PID.set_gain_scale`, the hook of
fault-tolerant control), then the PID law of :class:`fdi.control.pid.PID`
(same anti-windup, saturation and compensation options, the one law of
:func:`fdi.control.law.pid_law`) with these gains: this class only supplies them.

The error rate is ``v_ref - v_meas``: the planner's analytic reference
velocity minus the measured velocity. It needs no numerical differentiation
(a finite difference of ``e`` at 1 kHz would amplify position noise and
quantisation by 1000 per radian) and is the same signal the derivative term
uses.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike, NDArray

from fdi.control.base import NominalModel
from fdi.control.gains import PIDGains
from fdi.control.inference import InferenceMethod, MamdaniInference
from fdi.control.pid import PID, PIDConfig
from fdi.control.rulebase import RuleBase
from fdi.control.surface import DEFAULT_CELLS_PER_SPACING

__all__ = ["FuzzyPID"]


def _per_joint(value: ArrayLike | None, default: float, nv: int, name: str) -> NDArray[np.float64]:
    a = np.array(default if value is None else value, dtype=float, copy=True).reshape(-1)
    if a.size == 1:
        a = np.full(nv, a[0])
    if a.shape != (nv,) or np.any(~(a > 0)) or not np.all(np.isfinite(a)):
        raise ValueError(f"{name} must be one value > 0 or {nv} values > 0, got {a.tolist()}")
    return a


class FuzzyPID(PID):
    """PID whose gains a fuzzy rule base adapts at every step.

    Args:
        robot: The nominal model.
        gains: Base gains ``K0`` per joint.
        dt: Control period, s.
        rule_base: The rule base (see :func:`fdi.control.rulebase.load_rule_base`).
        method: ``surface`` (the default, for the loop) or ``exact``.
        config: PID law settings.
        effort_max: Output limit per joint, N·m; defaults to ``robot.effort_max``.
        e_range: Error at the universe edge, rad (one value or one per joint);
            defaults to the rule base's ``e.range``.
        ec_range: Error rate at the universe edge, rad/s; defaults to ``ec.range``.
        cells_per_spacing: Surface grid resolution (``surface`` only).
    """

    def __init__(
        self,
        *,
        robot: NominalModel,
        gains: PIDGains,
        dt: float,
        rule_base: RuleBase,
        method: InferenceMethod = InferenceMethod.SURFACE,
        config: PIDConfig | None = None,
        effort_max: ArrayLike | None = None,
        e_range: ArrayLike | None = None,
        ec_range: ArrayLike | None = None,
        cells_per_spacing: int = DEFAULT_CELLS_PER_SPACING,
    ) -> None:
        self.rule_base = rule_base
        self.inference = MamdaniInference(
            rule_base, method=method, cells_per_spacing=cells_per_spacing
        )
        nv = int(robot.nv)
        self.e_range = _per_joint(e_range, rule_base.e.range, nv, "e_range")
        self.ec_range = _per_joint(ec_range, rule_base.ec.range, nv, "ec_range")
        rules = rule_base.gain_rules()
        self._out_scale = np.array([r.scale for r in rules])
        self._rel_min = np.array([r.min for r in rules])
        self._rel_max = np.array([r.max for r in rules])
        super().__init__(robot=robot, gains=gains, dt=dt, config=config, effort_max=effort_max)

    @property
    def gain_bounds(self) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        """Lower and upper gain bounds, each ``(nv, 3)`` (columns ``Kp, Ki, Kd``)."""
        k0 = self.base_gains.as_array()
        return k0 * self._rel_min, k0 * self._rel_max

    def reset(self, batch: int) -> None:
        """Zero the integral terms and size the state for ``batch`` scenarios."""
        super().reset(batch)
        m = self.batch * self.nv
        k0 = self._k0.reshape(3, m)
        self._k0_flat = k0
        self._k_flat = self._k.reshape(3, m)
        self._dk = self._out_scale[:, None] * k0  # dK per unit of output: s K0
        self._k_lo = self._rel_min[:, None] * k0
        self._k_hi = self._rel_max[:, None] * k0
        # The clamp can only act if K0 + s K0 out leaves [min K0, max K0] for some
        # out in the output universe (the centroid never leaves it).
        u_lo, u_hi = self.rule_base.output.universe
        ext = np.stack([1 + self._out_scale * u_lo, 1 + self._out_scale * u_hi])
        margin = 1e-6  # against float32 rounding of the surface
        self._clamp = bool(
            np.any(ext.min(axis=0) < self._rel_min + margin)
            or np.any(ext.max(axis=0) > self._rel_max - margin)
        )
        # Scaled inputs E = k e, EC = k ec, folded with the surface's grid scaling.
        k_in = np.stack(
            [
                self.rule_base.e.universe[1] / self.e_range,
                self.rule_base.ec.universe[1] / self.ec_range,
            ]
        )
        self._k_in = np.ascontiguousarray(np.broadcast_to(k_in[:, None, :], self._eec.shape))
        surface = self.inference._surface
        self._surface = surface
        if surface is None:
            self._small = False  # the exact inference runs on numpy arrays only
            return
        self._h_scale = self._k_in * surface.half_scale[:, None, None]
        self._h_offset = np.ascontiguousarray(
            np.broadcast_to(surface.half_offset[:, None, None], self._eec.shape)
        )
        self._h = np.empty(self._eec.shape)
        self._h2 = self._h.reshape(2, -1)
        self._work = surface.workspace(m)
        if self._small:
            self._point = surface.point_reader()
            self._h_offset_xy = [float(x) for x in surface.half_offset]
            # Per element: the two input scales, s K0 and K0 of Kp, Ki, Kd.
            self._fuzzy_consts = list(
                zip(
                    *(row.ravel().tolist() for row in self._h_scale),
                    *(row.tolist() for row in self._dk),
                    *(row.tolist() for row in k0),
                    strict=True,
                )
            )
            self._m = m
            self._bounds = list(
                zip(*(row.tolist() for row in (*self._k_lo, *self._k_hi)), strict=True)
            )
            self._gains_list = k0.ravel().tolist()  # this step's gains, rows Kp, Ki, Kd

    _adaptive = True

    def _schedule(self, eec: NDArray[np.float64]) -> bool:
        surface = self._surface
        if surface is not None:
            # Half grid coordinates of (E, EC), then the surface lookup: (3, B nv).
            h = _mul(eec, self._h_scale, self._h)
            _add(h, self._h_offset, h)
            d = surface.lookup(self._h2, self._work)
        else:
            z = eec * self._k_in
            d = np.moveaxis(self.inference.exact(z[0], z[1]), -1, 0).reshape(3, -1)
        # K = clip(K0 + s K0 out, K_min, K_max)
        k = _mul(d, self._dk, self._k_flat)
        _add(k, self._k0_flat, k)
        if self._clamp:
            _max(k, self._k_lo, out=k)
            _min(k, self._k_hi, out=k)
        return True

    def _gains_small(self, i: int, e: float, ec: float) -> tuple[float, float, float, float | None]:
        """Element ``i``'s scheduled ``(Kp, Ki, Kd, dt)`` from ``(e, ec)``, as :meth:`_schedule`."""
        hs_e, hs_ec, s_p, s_i, s_d, k0_p, k0_i, k0_d = self._fuzzy_consts[i]
        ho_e, ho_ec = self._h_offset_xy
        # h = (E, EC) in half grid units, then the surface: out = (dKp, dKi, dKd)
        op, oi, od = self._point(e * hs_e + ho_e, ec * hs_ec + ho_ec)
        # K = K0 + s K0 out
        kp = op * s_p + k0_p
        ki = oi * s_i + k0_i
        kd = od * s_d + k0_d
        if self._clamp:
            # K = clip(K, K_min, K_max)
            lo_p, lo_i, lo_d, hi_p, hi_i, hi_d = self._bounds[i]
            kp = lo_p if kp < lo_p else kp
            kp = hi_p if kp > hi_p else kp
            ki = lo_i if ki < lo_i else ki
            ki = hi_i if ki > hi_i else ki
            kd = lo_d if kd < lo_d else kd
            kd = hi_d if kd > hi_d else kd
        scale = self._scale
        if scale is not None:
            # Kp <- β Kp ; Ki <- β Ki
            beta = scale.item(i)
            kp = kp * beta
            ki = ki * beta
        gains, m = self._gains_list, self._m
        gains[i] = kp
        gains[m + i] = ki
        gains[2 * m + i] = kd
        return kp, ki, kd, self.dt

    def _gains_small_done(self) -> None:
        """Record the step's gains (rows ``Kp, Ki, Kd``)."""
        self._pack_gains.into(self._k, self._gains_list)


_add, _mul, _min, _max = np.add, np.multiply, np.minimum, np.maximum
