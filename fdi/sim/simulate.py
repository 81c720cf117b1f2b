"""``fdi.simulate``: plan, run in lockstep batches, and log scenarios."""

from __future__ import annotations

import functools
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any, overload

import numpy as np

import fdi
from fdi._config import to_dict
from fdi.analysis.metrics import tracking_metrics
from fdi.io import git_revision, write_run
from fdi.kinematics import Planar2R
from fdi.robot import Robot
from fdi.scenario import Injection, Scenario
from fdi.sim.disturbances import disturbance_events
from fdi.sim.loop import run_batch
from fdi.sim.plan import PlannedReference, plan_reference
from fdi.sim.run import Event, Run

__all__ = ["simulate"]


@overload
def simulate(
    scenarios: Scenario | str,
    log_dir: str | Path | None = None,
    *,
    batch_size: int = 256,
    on_run: Callable[[Run], None] | None = None,
) -> Run: ...


@overload
def simulate(
    scenarios: list[Scenario] | list[Scenario | str] | tuple[Scenario | str, ...],
    log_dir: str | Path | None = None,
    *,
    batch_size: int = 256,
    on_run: Callable[[Run], None] | None = None,
) -> list[Run]: ...


def simulate(
    scenarios: Scenario | str | Sequence[Scenario | str],
    log_dir: str | Path | None = None,
    *,
    batch_size: int = 256,
    on_run: Callable[[Run], None] | None = None,
) -> Run | list[Run]:
    """Simulate one scenario or many, in lockstep batches, optionally logging each run.

    Scenarios that share the robot, time grid, controller and integrator run
    together in one vectorised batch of at most ``batch_size`` rows; a single
    scenario is a batch of one. Every reference is planned and checked before
    any simulation starts, so bad input fails early.

    Args:
        scenarios: A :class:`~fdi.scenario.Scenario`, a shipped scenario name or
            path, or a sequence of them.
        log_dir: Folder for one ``<scenario name>.mcap`` per run (created if
            needed); ``None`` writes no logs.
        batch_size: Largest number of scenarios simulated in lockstep.
        on_run: Called with each finished run (after its log is written).

    Returns:
        A :class:`~fdi.sim.run.Run` for a single scenario, else a list in input order.

    Raises:
        FdiError: On an invalid scenario, an unloadable robot, an unreachable
            path, or (unless ``relax_limits``) a reference outside the joint limits.
    """
    items: list[Scenario | str]
    if isinstance(scenarios, Scenario | str):
        single, items = True, [scenarios]
    else:
        single, items = False, list(scenarios)
    loaded = [s if isinstance(s, Scenario) else Scenario.load(s) for s in items]
    if batch_size < 1:
        raise ValueError(f"batch_size must be >= 1, got {batch_size}")
    out_dir = Path(log_dir) if log_dir is not None else None
    if out_dir is not None:
        out_dir.mkdir(parents=True, exist_ok=True)

    robots: dict[tuple[str, float], Robot] = {}

    def robot(name: str, payload: float = 0.0) -> Robot:
        key = (name, payload)
        if key not in robots:
            robots[key] = Robot.load(name, payload_kg=payload)
        return robots[key]

    # Plan everything first: errors surface before any run starts. Scenarios that
    # differ only in what the plan does not depend on (seed, sensors, controller,
    # actuator and sensor disturbances) share one plan.
    cache: dict[tuple[Any, ...], PlannedReference] = {}
    plans = []
    for s in loaded:
        key = (
            s.robot,
            s.trajectory,
            tuple(d for d in s.disturbances if d.point is Injection.REFERENCE),
            s.dt,
            s.n_steps,
            s.relax_limits,
        )
        if key not in cache:
            cache[key] = plan_reference(s, robot(s.robot))
        plans.append(cache[key])
    for s in loaded:
        robot(s.robot, s.plant.payload_kg)

    groups: dict[tuple[Any, ...], list[int]] = {}
    for i, s in enumerate(loaded):
        group = (s.robot, s.dt, s.n_steps, s.controller, s.plant.integrator)
        groups.setdefault(group, []).append(i)

    runs: list[Run | None] = [None] * len(loaded)
    for members in groups.values():
        for start in range(0, len(members), batch_size):
            rows = members[start : start + batch_size]
            batch = [loaded[i] for i in rows]
            nominal = robot(batch[0].robot)
            plants = [robot(s.robot, s.plant.payload_kg) for s in batch]
            q_ref = np.stack([plans[i].q for i in rows], axis=1)
            v_ref = np.stack([plans[i].qd for i in rows], axis=1)
            a_ref = np.stack([plans[i].qdd for i in rows], axis=1)
            result = run_batch(batch, nominal, plants, q_ref, v_ref, a_ref)
            for j, i in enumerate(rows):
                run = _make_run(
                    loaded[i], plans[i], nominal, result.series, j, int(result.diverged_at[j])
                )
                if out_dir is not None:
                    run.path = write_run(run, out_dir / f"{run.name}.mcap")
                runs[i] = run
                if on_run is not None:
                    on_run(run)
    done = [r for r in runs if r is not None]
    return done[0] if single else done


@functools.lru_cache(maxsize=16)
def _planar(robot: Robot) -> Planar2R | None:
    return Planar2R.of(robot)


def _ee_positions(robot: Robot, q: np.ndarray) -> np.ndarray:
    """End-effector positions ``(n, 3)`` of joint positions ``(n, nv)``.

    A planar 2R uses its closed-form kinematics over the whole series at once;
    other arms take one Pinocchio forward-kinematics call per sample.
    """
    if q.shape[0] == 0:
        return np.zeros((0, 3))
    planar = _planar(robot)
    if planar is not None:
        return np.asarray(planar.fk(q))
    return robot.end_effector_position(q)


def _make_run(
    scenario: Scenario,
    plan: PlannedReference,
    nominal: Robot,
    series: dict[str, np.ndarray],
    row: int,
    diverged_at: int,
) -> Run:
    """Cut one row out of a batch's series and attach events, metadata and metrics."""
    n = scenario.n_steps if diverged_at < 0 else diverged_at
    arrays: dict[str, Any] = {name: np.ascontiguousarray(a[:n, row]) for name, a in series.items()}
    t = np.arange(n) * scenario.dt
    events: list[Event] = list(plan.events) + disturbance_events(
        scenario.disturbances, scenario.duration
    )
    status = "ok"
    if diverged_at >= 0:
        status = "diverged"
        events.append(
            Event(
                float(t[-1]) if n else 0.0,
                "diverged",
                0,
                0.0,
                "state left the divergence bounds; the run was stopped",
            )
        )
    events.sort(key=lambda e: e.time)
    run = Run(
        name=scenario.name,
        t=t,
        q_ref=np.ascontiguousarray(plan.q[:n]),
        v_ref=np.ascontiguousarray(plan.qd[:n]),
        a_ref=np.ascontiguousarray(plan.qdd[:n]),
        ee_pos=_ee_positions(nominal, arrays["q"]),
        ee_ref=np.ascontiguousarray(plan.x_nominal[:n]),
        events=events,
        status=status,
        metadata={
            "scenario": scenario.to_dict(),
            "seed": scenario.seed,
            "package_version": fdi.__version__,
            "git_revision": git_revision(),
            "robot": nominal.name,
            "joint_names": list(nominal.joint_names),
            "dt": scenario.dt,
            "limits_relaxed": scenario.relax_limits,
            "limit_violations": [{**to_dict(v), "message": v.describe()} for v in plan.violations],
            "integrator": scenario.plant.integrator.value,
        },
        **arrays,
    )
    if status == "diverged":
        run.metadata["diverged_at_s"] = float(t[-1]) if n else 0.0
    run.metrics = tracking_metrics(run) if n > 1 else {}
    run.metrics["status"] = status
    return run
