"""Residual normalisation that scales with the motion: the model's error grows with it.

An identified model's torque error is not white noise of one level: it grows
with the joint's speed and acceleration (inertia and friction errors), so a
threshold fitted on one motion is too tight on a faster or jerkier one. With
``[diagnosis.normalisation] kind = "motion"`` the detectors watch the momentum
residual divided by its expected spread along the current motion, relative to
the spread at rest::

    s_j(t) = sqrt(1 + (c_v,j |v_f,j|)² + (c_a,j |a_f,j|)²)          r_j <- r_j / s_j(t)

with ``v_f`` the measured velocity and ``a_f`` its difference quotient, each
filtered as the momentum observer filters its input (``x_f,k = x_f,k-1 + K dt
(x_k - x_f,k-1)``, ``a`` after ``v``), so that they describe the same interval
as the residual. The residual keeps its unit (N·m) and its value at rest; the
thresholds are calibrated on the normalised residual as on the raw one.

The coefficients ``c_v`` (s/rad) and ``c_a`` (s²/rad) are fitted on fault-free
runs across a set of trajectories (:func:`fit_normalisation`): the expected
squared residual is ``σ0² s²``, linear in ``(1, v_f², a_f²)``, so a non-negative
least-squares fit of ``r²`` on those columns gives ``σ0²``, ``σ0² c_v²`` and
``σ0² c_a²``.

Given neither ``velocity`` nor ``acceleration``, a ``"motion"`` normalisation is
fitted by :func:`fdi.fit` on fault-free runs of the scenario's training motions
(``[diagnosis.training]``, :mod:`fdi.sim.training`; :attr:`NormalisationSpec.to_fit`).
"""

from __future__ import annotations

import enum
import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from fdi._fields import validated
from fdi.errors import ConfigError

__all__ = [
    "MotionScale",
    "NormalisationKind",
    "NormalisationSpec",
    "fit_normalisation",
    "motion_scale_series",
]


class NormalisationKind(enum.Enum):
    """``diagnosis.normalisation.kind``: the residual as it is, or divided by ``s(t)``."""

    NONE = "none"
    MOTION = "motion"


@validated
@dataclass(frozen=True)
class NormalisationSpec:
    """``[diagnosis.normalisation]``: how the residual is normalised before the detectors.

    Attributes:
        kind: ``"none"`` (the residual as it is) or ``"motion"`` (see the module docstring);
            a :class:`NormalisationKind` or its value.
        velocity: ``c_v`` per joint, s/rad (one value: every joint), >= 0.
        acceleration: ``c_a`` per joint, s²/rad (one value: every joint), >= 0.
            With ``"motion"`` and neither list given, both are fitted by :func:`fdi.fit`
            on the training motions (:attr:`to_fit`).
    """

    kind: NormalisationKind = NormalisationKind.NONE
    velocity: tuple[float, ...] = ()
    acceleration: tuple[float, ...] = ()

    def __post_init__(self) -> None:
        try:
            object.__setattr__(self, "kind", NormalisationKind(self.kind))
        except ValueError as e:
            valid = ", ".join(k.value for k in NormalisationKind)
            raise ConfigError(
                f"unknown normalisation {self.kind!r}; valid: {valid}", key="kind"
            ) from e
        for name in ("velocity", "acceleration"):
            raw = getattr(self, name)
            values = (raw,) if isinstance(raw, int | float) else tuple(raw)
            for i, c in enumerate(values):
                if isinstance(c, bool) or not isinstance(c, int | float):
                    raise ConfigError(f"must be a number, got {c!r}", key=f"{name}[{i}]")
                if not (math.isfinite(c) and c >= 0):
                    raise ConfigError(f"must be a finite number >= 0, got {c}", key=f"{name}[{i}]")
            object.__setattr__(self, name, tuple(float(c) for c in values))

    @property
    def active(self) -> bool:
        """Whether the residual is normalised at all."""
        return self.kind is not NormalisationKind.NONE

    @property
    def to_fit(self) -> bool:
        """A ``"motion"`` normalisation without coefficients: :func:`fdi.fit` fits them."""
        return self.kind is NormalisationKind.MOTION and not (self.velocity or self.acceleration)

    def coefficients(self, nv: int) -> tuple[np.ndarray, np.ndarray]:
        """``(c_v, c_a)`` per joint, ``(nv,)`` each.

        Raises:
            ConfigError: If a list has neither one value nor one per joint.
        """
        out = []
        for name in ("velocity", "acceleration"):
            values = getattr(self, name)
            if len(values) not in (0, 1, nv):
                raise ConfigError(
                    f"needs one value or one per joint ({nv}), got {len(values)}", key=name
                )
            out.append(np.broadcast_to(np.array(values or (0.0,)), (nv,)).astype(float))
        return out[0], out[1]


class MotionScale:
    """The running scale ``s(t)`` ``(B, nv)`` of a batch (see the module docstring).

    Args:
        spec: A ``"motion"`` normalisation.
        nv: Joints.
        dt: Control period, s.
        kdt: The momentum observer's ``K dt``.
        batch: Rows.
    """

    def __init__(self, spec: NormalisationSpec, nv: int, *, dt: float, kdt: float, batch: int):
        if spec.to_fit:
            raise ConfigError(
                "a motion normalisation without coefficients runs only once fitted: "
                "fdi.fit(scenario) fits them on the training motions, or give velocity "
                "and acceleration",
                key="diagnosis.normalisation.velocity",
            )
        c_v, c_a = spec.coefficients(nv)
        self._cv2 = np.broadcast_to(c_v**2, (batch, nv)).copy()
        self._ca2 = np.broadcast_to(c_a**2, (batch, nv)).copy()
        self._inv_dt, self._kdt = 1.0 / dt, kdt
        self._v_f = np.zeros((batch, nv))
        self._a_f = np.zeros((batch, nv))
        self._v_prev = np.zeros((batch, nv))
        self.scale = np.ones((batch, nv))
        self._started = False

    def update(self, v_h: np.ndarray) -> np.ndarray:
        """Advance on this step's held velocity ``(B, nv)``; return ``s`` ``(B, nv)``."""
        if not self._started:
            np.copyto(self._v_prev, v_h)
            self._started = True
        a = (v_h - self._v_prev) * self._inv_dt
        np.copyto(self._v_prev, v_h)
        # x_f,k = x_f,k-1 + K dt (x_k - x_f,k-1)
        self._v_f += self._kdt * (v_h - self._v_f)
        self._a_f += self._kdt * (a - self._a_f)
        # s = sqrt(1 + c_v² v_f² + c_a² a_f²)
        np.sqrt(1.0 + self._cv2 * self._v_f**2 + self._ca2 * self._a_f**2, out=self.scale)
        return self.scale


def motion_scale_series(
    spec: NormalisationSpec, velocities: np.ndarray, *, dt: float, kdt: float
) -> np.ndarray:
    """``s(t)`` of :class:`MotionScale` over whole series ``(n, B, nv)`` of measured velocity.

    Stepped as the diagnosis steps it on ``v_h``, the last finite velocity (0 before
    the first), so that ``r / s`` of a run recorded without the normalisation is the
    residual the loop records with it.
    """
    v = np.asarray(velocities, dtype=float)
    if v.ndim != 3:
        raise ConfigError(f"needs velocities (n, B, nv), got shape {v.shape}", key="velocities")
    n, batch, nv = v.shape
    scale = MotionScale(spec, nv, dt=dt, kdt=kdt, batch=batch)
    held = np.zeros((batch, nv))
    out = np.empty_like(v)
    for k in range(n):
        np.copyto(held, v[k], where=np.isfinite(v[k]))
        out[k] = scale.update(held)
    return out


def fit_normalisation(
    residuals: Sequence[np.ndarray],
    velocities: Sequence[np.ndarray],
    *,
    dt: float,
    kdt: float,
    skip: int = 0,
) -> NormalisationSpec:
    """Fit ``c_v`` and ``c_a`` per joint on fault-free series of several trajectories.

    Args:
        residuals: Per trajectory (or run), the momentum residual ``(n, nv)``, N·m.
        velocities: The measured velocities of the same runs ``(n, nv)``, rad/s.
        dt: Control period, s.
        kdt: The momentum observer's ``K dt``.
        skip: Leading samples of each run left out (the observers' warm-up).

    Returns:
        A ``"motion"`` normalisation with the fitted coefficients.

    Raises:
        ConfigError: If the lists differ in length or shape, or hold no samples.
    """
    from scipy.optimize import nnls
    from scipy.signal import lfilter

    if not residuals:
        raise ConfigError(
            "needs at least one fault-free run (residual and velocity series), got none",
            key="residuals",
        )
    if len(residuals) != len(velocities):
        raise ConfigError(
            f"needs one velocity series per residual, got {len(residuals)} and {len(velocities)}",
            key="velocities",
        )
    cols: list[list[np.ndarray]] = []
    r2: list[np.ndarray] = []
    for r, v in zip(residuals, velocities, strict=True):
        r, v = np.asarray(r, dtype=float), np.asarray(v, dtype=float)
        if r.shape != v.shape or r.ndim != 2 or r.shape[0] <= skip + 1:
            raise ConfigError(
                f"residual {r.shape} and velocity {v.shape} must be (n, nv) alike, n > skip + 1",
                key="residuals",
            )
        # the filters of MotionScale.update, from 0: x_f,k = (1 - K dt) x_f,k-1 + K dt x_k
        vf = lfilter([kdt], [1.0, kdt - 1.0], v, axis=0)
        a = np.diff(v, axis=0, prepend=v[:1]) / dt
        af = lfilter([kdt], [1.0, kdt - 1.0], a, axis=0)
        keep = slice(skip, None)
        cols.append([vf[keep] ** 2, af[keep] ** 2])
        r2.append(r[keep] ** 2)
    nv = r2[0].shape[1]
    c_v, c_a = np.zeros(nv), np.zeros(nv)
    for j in range(nv):
        y = np.concatenate([x[:, j] for x in r2])
        ok = np.isfinite(y)
        x = np.column_stack(
            [np.ones(y.size)] + [np.concatenate([c[i][:, j] for c in cols]) for i in range(2)]
        )
        coef, _ = nnls(x[ok], y[ok])
        s0 = coef[0]
        if s0 > 0:
            c_v[j], c_a[j] = math.sqrt(coef[1] / s0), math.sqrt(coef[2] / s0)
    return NormalisationSpec(NormalisationKind.MOTION, tuple(c_v.tolist()), tuple(c_a.tolist()))
