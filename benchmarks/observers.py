"""Observer step cost: microseconds per step at batch 1 and 256 (prints JSON).

Each case is one ``update`` (or one bank update) on a realistic stream: the
measured states of a held arm with sensor noise, so the model evaluation,
filters and Kalman algebra all run. ``per_row`` divides the batch-256 time by 256.
Usage: ``python benchmarks/observers.py [robot ...]`` (default ``arm2dof``).
"""

from __future__ import annotations

import json
import math
import platform
import sys
import timeit
from collections.abc import Callable

import numpy as np

from fdi.observers import (
    DynamicsTerms,
    InverseDynamicsResidual,
    KalmanObserver,
    MomentumForm,
    MomentumObserver,
    MomentumObserverConfig,
    ObserverBank,
    SensorNoise,
)
from fdi.robot import Robot

DT = 1e-3
SENSORS = SensorNoise(position_std=2e-5, velocity_std=1e-3, resolution=2 * math.pi / 131072)
STREAM = 64  # distinct measurement samples cycled through


def _stream(robot: Robot, batch: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    rng = np.random.default_rng(0)
    nv = robot.nv
    q0 = rng.uniform(-0.5, 0.5, (batch, nv))
    t = np.arange(STREAM)[:, None, None] * DT
    q = q0 + 0.01 * np.sin(2 * np.pi * t) + rng.standard_normal((STREAM, batch, nv)) * 2e-5
    v = 0.02 * np.pi * np.cos(2 * np.pi * t) + rng.standard_normal((STREAM, batch, nv)) * 1e-3
    tau = np.stack([robot.gravity(np.ascontiguousarray(qk)) for qk in q])
    return np.ascontiguousarray(q), np.ascontiguousarray(v), tau


def per_step_us(
    reset: Callable[[int], None],
    update: Callable[[np.ndarray, np.ndarray, np.ndarray], object],
    robot: Robot,
    batch: int,
    *,
    number: int,
    repeat: int = 5,
) -> float:
    q, v, tau = _stream(robot, batch)
    reset(batch)
    k = [0]

    def step() -> None:
        i = k[0] % STREAM
        update(q[i], v[i], tau[i])
        k[0] += 1

    for _ in range(STREAM):
        step()
    best = min(timeit.repeat(step, number=number, repeat=repeat))
    return best / number * 1e6


def _cases(robot: Robot) -> dict[str, tuple[Callable[[int], None], Callable[..., object]]]:
    light = DynamicsTerms(robot, DT)
    mass = DynamicsTerms(robot, DT, mass_every=1)
    obs = {
        "inverse_dynamics": InverseDynamicsResidual(robot, DT),
        "momentum_step": MomentumObserver(robot, DT),
        "momentum_coriolis": MomentumObserver(
            robot, DT, MomentumObserverConfig(form=MomentumForm.CORIOLIS)
        ),
        "kalman": KalmanObserver(robot, DT, SENSORS),
    }
    bank = ObserverBank(
        {
            "inverse_dynamics": InverseDynamicsResidual(robot, DT),
            "momentum": MomentumObserver(robot, DT),
            "kalman": KalmanObserver(robot, DT, SENSORS),
        }
    )
    cases: dict[str, tuple[Callable[[int], None], Callable[..., object]]] = {
        "terms_light": (light.reset, light.update),
        "terms_mass_every_step": (mass.reset, mass.update),
    }
    for name, o in obs.items():
        cases[name] = (o.reset, o.update)
    cases["bank_id+momentum+kalman"] = (bank.reset, bank.update)
    return cases


def main(names: list[str]) -> None:
    result: dict[str, object] = {
        "unit": "microseconds per step (per_row: batch-256 time / 256)",
        "python": sys.version.split()[0],
        "numpy": np.__version__,
        "machine": platform.machine(),
    }
    for name in names:
        robot = Robot.load(name)
        rows: dict[str, dict[str, float]] = {}
        for case, (reset, update) in _cases(robot).items():
            b1 = per_step_us(reset, update, robot, 1, number=1000)
            b256 = per_step_us(reset, update, robot, 256, number=50)
            rows[case] = {
                "batch_1": round(b1, 2),
                "batch_256": round(b256, 1),
                "per_row": round(b256 / 256, 3),
            }
        result[name] = {"nv": robot.nv, **rows}
    json.dump(result, sys.stdout, indent=2)
    sys.stdout.write("\n")


if __name__ == "__main__":
    main(sys.argv[1:] or ["arm2dof"])
