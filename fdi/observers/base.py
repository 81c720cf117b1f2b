"""The observer interface, a bank that shares one model evaluation, and offline runs.

Every observer is batched and stateful, and is driven once per control step::

    obs.reset(batch)
    for k in range(n):
        r = obs.update(q_meas[k], v_meas[k], tau_cmd[k])    # arrays (batch, nv) -> (batch, nv)

The residual ``r`` estimates the joint torque the nominal model does not explain
(N m), with the sign of a torque added to the commanded one: a fault-free arm
gives ``r ~ 0``, an external joint torque ``tau_ext`` gives ``r -> tau_ext``. The
returned array is the observer's own buffer, overwritten by the next update.

Several observers on the same measurements share one :class:`DynamicsTerms`
through an :class:`ObserverBank`, so the model is evaluated once per step.
"""

from __future__ import annotations

import abc
import math
from collections.abc import Iterable, Mapping

import numpy as np

from fdi.observers.terms import DynamicsTerms
from fdi.robot import Robot

__all__ = ["Observer", "ObserverBank", "run_offline"]


class Observer(abc.ABC):
    """A batched residual generator on the nominal model.

    Subclasses implement :meth:`_reset` and :meth:`step`.

    Attributes:
        robot: The nominal model.
        dt: Control period, s.
        mass_every: How often (steps) :meth:`step` needs ``terms.mass`` fresh (0: never).
    """

    def __init__(self, robot: Robot, dt: float) -> None:
        if not (math.isfinite(dt) and dt > 0.0):
            raise ValueError(f"dt must be a finite period > 0 s, got {dt}")
        self.robot = robot
        self.dt = float(dt)
        self.mass_every = 0
        self._terms: DynamicsTerms | None = None
        self._residual = np.zeros((1, robot.nv))

    @property
    def batch(self) -> int:
        """Number of rows since the last :meth:`reset`."""
        return int(self._residual.shape[0])

    @property
    def residual(self) -> np.ndarray:
        """The last residual, (B, nv), N m."""
        return self._residual

    def reset(self, batch: int) -> None:
        """Start ``batch`` fresh rows (every row's state back to its initial value)."""
        if self._terms is None:
            self._terms = DynamicsTerms(self.robot, self.dt, mass_every=self.mass_every)
        self._terms.reset(batch)
        self._residual = np.zeros((batch, self.robot.nv))
        self._reset(batch)

    def update(self, q_meas: np.ndarray, v_meas: np.ndarray, tau_cmd: np.ndarray) -> np.ndarray:
        """Advance one step with measured ``q``, ``v`` and commanded ``tau``, each (B, nv).

        Returns:
            The residual (B, nv), N m (the observer's buffer; copy it to keep it).
        """
        if self._terms is None:
            raise RuntimeError(f"{type(self).__name__}: call reset(batch) before update")
        self._terms.measure(q_meas, v_meas)
        residual = self.step(self._terms)
        self._terms.command(tau_cmd)
        self.command(self._terms)
        return residual

    @abc.abstractmethod
    def _reset(self, batch: int) -> None:
        """Initialise the observer's own state for ``batch`` rows."""

    @abc.abstractmethod
    def step(self, terms: DynamicsTerms) -> np.ndarray:
        """Advance one step from terms measured for it; return the residual.

        ``terms.tau`` still holds the command of the previous step here: the command of
        this step reaches :meth:`command` once the controller has given it.
        """

    def command(self, terms: DynamicsTerms) -> None:  # noqa: B027 (a hook, empty by default)
        """Take this step's command (``terms.tau``), after :meth:`step`; nothing by default."""


class ObserverBank:
    """Several observers of one robot fed by a single :class:`DynamicsTerms` per step.

    Args:
        observers: Name -> observer; all on the same robot (same object) and ``dt``.

    Raises:
        ValueError: The observers disagree on the robot or the period.
    """

    def __init__(self, observers: Mapping[str, Observer]) -> None:
        if not observers:
            raise ValueError("an observer bank needs at least one observer")
        self.observers = dict(observers)
        first = next(iter(self.observers.values()))
        for name, obs in self.observers.items():
            if obs.robot is not first.robot or obs.dt != first.dt:
                raise ValueError(
                    f"observer {name!r} runs on robot {obs.robot.name!r} at dt = {obs.dt} s, "
                    f"the bank on robot {first.robot.name!r} at dt = {first.dt} s; "
                    "every observer of a bank must share the robot object and the period"
                )
        # M(q) at every step any observer needs it: the gcd of their intervals
        mass_every = math.gcd(*(obs.mass_every for obs in self.observers.values()))
        self.terms = DynamicsTerms(first.robot, first.dt, mass_every=mass_every)

    def reset(self, batch: int) -> None:
        """Reset the terms and every observer for ``batch`` rows."""
        self.terms.reset(batch)
        for obs in self.observers.values():
            obs.reset(batch)

    def update(
        self, q_meas: np.ndarray, v_meas: np.ndarray, tau_cmd: np.ndarray
    ) -> dict[str, np.ndarray]:
        """Advance every observer one step; return name -> residual (B, nv).

        The same as :meth:`measure` then :meth:`command`.
        """
        residuals = self.measure(q_meas, v_meas)
        self.command(tau_cmd)
        return residuals

    def measure(self, q_meas: np.ndarray, v_meas: np.ndarray) -> dict[str, np.ndarray]:
        """Step every observer on step ``k``'s measurements; return name -> residual (B, nv)."""
        self.terms.measure(q_meas, v_meas)
        return {name: obs.step(self.terms) for name, obs in self.observers.items()}

    def command(self, tau_cmd: np.ndarray) -> None:
        """Take step ``k``'s command (B, nv), after :meth:`measure`."""
        self.terms.command(tau_cmd)
        for obs in self.observers.values():
            obs.command(self.terms)


def run_offline(
    observer: Observer,
    q_meas: np.ndarray,
    v_meas: np.ndarray,
    tau_cmd: np.ndarray,
    *,
    record: Iterable[str] = (),
) -> dict[str, np.ndarray]:
    """Run an observer over logged series, from a reset.

    Args:
        observer: The observer (it is reset).
        q_meas: Measured positions, ``(n, nv)`` for one run or ``(n, B, nv)``.
        v_meas: Measured velocities, same shape.
        tau_cmd: Commanded torques, same shape.
        record: Names of further array attributes to record each step, e.g.
            ``("d_std", "nis")`` for a :class:`fdi.observers.KalmanObserver`.

    Returns:
        ``"residual"`` and each recorded name -> series with the leading ``n``
        (and no batch axis for an ``(n, nv)`` input).
    """
    q, v, tau = (np.asarray(x, dtype=np.float64) for x in (q_meas, v_meas, tau_cmd))
    single = q.ndim == 2
    if single:
        q, v, tau = q[:, None], v[:, None], tau[:, None]
    if q.ndim != 3 or v.shape != q.shape or tau.shape != q.shape:
        raise ValueError(
            "q_meas, v_meas and tau_cmd must share a shape (n, nv) or (n, B, nv), got "
            f"{np.shape(q_meas)}, {np.shape(v_meas)}, {np.shape(tau_cmd)}"
        )
    names = ("residual", *record)
    observer.reset(q.shape[1])
    out: dict[str, list[np.ndarray]] = {name: [] for name in names}
    for k in range(q.shape[0]):
        observer.update(
            np.ascontiguousarray(q[k]), np.ascontiguousarray(v[k]), np.ascontiguousarray(tau[k])
        )
        for name in names:
            out[name].append(np.array(getattr(observer, name)))
    series = {name: np.stack(vals) for name, vals in out.items()}
    if single:
        series = {name: s[:, 0] for name, s in series.items()}
    return series
