"""A conformance check of a registered observer, in the spirit of Gymnasium's ``check_env``.

:func:`check_observer` builds the observer from its table entry and drives it
with a seeded batch of measured signals (a smooth motion with noise, a torque,
and one lost sample), then checks that

- stepping it inside an :class:`~fdi.observers.base.ObserverBank` (as the
  diagnosis does) equals running it alone over the series
  (:func:`~fdi.observers.base.run_offline`), and a :meth:`reset` re-run equals
  the first, bit for bit;
- each row gives the same result alone as inside the batch (batch-invariant, to
  ``batch_rtol`` of each output's largest value: a reduction over joints such as
  ``einsum`` may sum in another order for another batch size; the Kalman NIS on
  six joints differs by about 1e-16 relative);
- the same seed gives the same result (deterministic);
- every declared output is there after each step with its declared shape,
  ``(B, nv)`` per joint or ``(B,)`` per step, as float64.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np

from fdi.errors import ConformanceError
from fdi.observers.base import Observer, ObserverBank, run_offline
from fdi.observers.kalman import KalmanSpec
from fdi.observers.registry import OBSERVERS, ObserverContext, ObserverEntry
from fdi.observers.sensor_model import SensorNoise
from fdi.robot import Robot

__all__ = ["check_observer", "sample_signals"]


@dataclass(frozen=True)
class _Diagnosis:
    """The diagnosis settings the shipped observers read (their defaults)."""

    momentum_gain: float = 100.0
    kalman: KalmanSpec = field(default_factory=KalmanSpec)


def sample_signals(
    nv: int, *, n: int = 300, batch: int = 3, dt: float = 1e-3, seed: int = 0
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Seeded measured ``q``, ``v`` and commanded ``tau``, each ``(n, batch, nv)``.

    A smooth motion per row and joint with sensor noise, a random torque, and one
    lost sample (NaN in ``q`` and ``v`` of row 0 at ``n/3``).
    """
    rng = np.random.default_rng(seed)
    t = np.arange(n)[:, None, None] * dt
    phase = rng.uniform(0, 2 * np.pi, (1, batch, nv))
    q = 0.3 * np.sin(2.0 * t + phase) + 1e-4 * rng.standard_normal((n, batch, nv))
    v = 0.6 * np.cos(2.0 * t + phase) + 1e-3 * rng.standard_normal((n, batch, nv))
    tau = rng.normal(0.0, 1.0, (n, batch, nv))
    q[n // 3, 0] = np.nan
    v[n // 3, 0] = np.nan
    return q, v, tau


def _fail(name: str, rule: str) -> ConformanceError:
    return ConformanceError(f"observer {name!r}: {rule}")


def check_observer(
    name: str | ObserverEntry,
    robot: Robot,
    *,
    noise: SensorNoise | None = None,
    diagnosis: Any = None,
    seed: int = 0,
    dt: float = 1e-3,
    batch_rtol: float = 1e-12,
) -> None:
    """Check a registered observer against the rules of the family (module docstring).

    Args:
        name: The observer's name or its table entry.
        robot: The nominal model it runs on.
        noise: The sensors' noise model (default: 1e-4 rad and 1e-3 rad/s).
        diagnosis: The diagnosis settings its entry builds it from (default: the
            shipped observers' defaults, ``momentum_gain`` and ``kalman``).
        seed: Seed of the signals.
        dt: Control period, s.
        batch_rtol: Largest difference between a row alone and inside the batch,
            relative to the output's largest magnitude (0: bit for bit).

    Raises:
        ConformanceError: Naming the observer and the rule it breaks.
    """
    entry = OBSERVERS.get(name) if isinstance(name, str) else name
    ctx = ObserverContext(
        robot,
        dt,
        noise if noise is not None else SensorNoise(position_std=1e-4, velocity_std=1e-3),
        diagnosis if diagnosis is not None else _Diagnosis(),
    )
    q, v, tau = sample_signals(robot.nv, dt=dt, seed=seed)
    n, batch, nv = q.shape
    outputs = entry.outputs
    attrs = [entry.attribute(o.name) for o in outputs]
    extra = [a for a in attrs if a != "residual"]  # run_offline records the residual anyway

    def shape(decl: Any, rows: int) -> tuple[int, ...]:
        return (rows, nv) if decl.dims == ("nv",) else (rows,)

    # stepped in a bank, as in the diagnosis, checking every output after every step
    obs = entry.build(ctx)
    if not isinstance(obs, Observer):
        raise _fail(entry.name, f"its entry built a {type(obs).__name__}, not an Observer")
    bank = ObserverBank({entry.name: obs})
    bank.reset(batch)
    stepped = {o.name: np.empty((n, *shape(o, batch))) for o in outputs}
    for k in range(n):
        bank.update(q[k], v[k], tau[k])
        for o, attr in zip(outputs, attrs, strict=True):
            value = np.asarray(getattr(obs, attr, None))
            if value.shape != shape(o, batch) or value.dtype != np.float64:
                raise _fail(
                    entry.name,
                    f"output {o.name!r} (attribute {attr!r}) is {value.dtype} {value.shape}, "
                    f"declared {shape(o, batch)} float64",
                )
            stepped[o.name][k] = value

    def offline(qq: np.ndarray, vv: np.ndarray, tt: np.ndarray) -> dict[str, np.ndarray]:
        got = run_offline(entry.build(ctx), qq, vv, tt, record=extra)
        return {o.name: got[a] for o, a in zip(outputs, attrs, strict=True)}

    alone = offline(q, v, tau)
    for o in outputs:
        if not np.array_equal(alone[o.name], stepped[o.name], equal_nan=True):
            raise _fail(entry.name, f"output {o.name!r}: stepping in a bank differs from running")
    rerun = run_offline(obs, q, v, tau, record=extra)  # the same object after a reset
    for o, a in zip(outputs, attrs, strict=True):
        if not np.array_equal(rerun[a], stepped[o.name], equal_nan=True):
            raise _fail(entry.name, f"output {o.name!r}: a re-run after reset differs")
    for b in range(batch):
        row = offline(q[:, b : b + 1], v[:, b : b + 1], tau[:, b : b + 1])
        for o in outputs:
            got, want = row[o.name][:, 0], stepped[o.name][:, b]
            scale = float(np.nanmax(np.abs(want), initial=0.0))
            if not np.allclose(got, want, rtol=0.0, atol=batch_rtol * scale, equal_nan=True):
                raise _fail(entry.name, f"output {o.name!r}: row {b} alone differs from the batch")
    again = offline(*sample_signals(robot.nv, dt=dt, seed=seed))
    for o in outputs:
        if not np.array_equal(again[o.name], stepped[o.name], equal_nan=True):
            raise _fail(entry.name, f"output {o.name!r}: the same seed gave a different result")
