"""``fdi.simulate``: plan, run in lockstep batches, and log scenarios."""

from __future__ import annotations

from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any, overload

from fdi.io import write_run
from fdi.records import Run
from fdi.scenario import Scenario
from fdi.sim.assemble import make_run
from fdi.sim.calibration import CalibrationCache, Calibrator
from fdi.sim.execute import group_key, run_group
from fdi.sim.prepare import RobotCache, prepare

__all__ = ["simulate"]


@overload
def simulate(
    scenarios: Scenario | str,
    log_dir: str | Path | None = None,
    *,
    batch_size: int = 256,
    on_run: Callable[[Run], None] | None = None,
    cache: bool = True,
) -> Run: ...


@overload
def simulate(
    scenarios: list[Scenario] | list[Scenario | str] | tuple[Scenario | str, ...],
    log_dir: str | Path | None = None,
    *,
    batch_size: int = 256,
    on_run: Callable[[Run], None] | None = None,
    cache: bool = True,
) -> list[Run]: ...


def simulate(
    scenarios: Scenario | str | Sequence[Scenario | str],
    log_dir: str | Path | None = None,
    *,
    batch_size: int = 256,
    on_run: Callable[[Run], None] | None = None,
    cache: bool = True,
) -> Run | list[Run]:
    """Simulate one scenario or many, in lockstep batches, optionally logging each run.

    Scenarios that share the robot, time grid, controller and integrator (and,
    when diagnosed, the sensors and diagnosis settings) run together in one
    vectorised batch of at most ``batch_size`` rows; a single scenario is a batch
    of one. Every reference is planned, every fault checked and every detector
    calibration found (or fitted on fault-free copies of the scenario) before any
    simulation starts, so bad input fails early.

    Args:
        scenarios: A :class:`~fdi.scenario.Scenario`, a shipped scenario name or
            path, or a sequence of them.
        log_dir: Folder for one ``<scenario name>.mcap`` per run (created if
            needed); ``None`` writes no logs.
        batch_size: Largest number of scenarios simulated in lockstep.
        on_run: Called with each finished run (after its log is written).
        cache: Take fitted detector calibrations from, and save new ones to, the
            calibration cache (:mod:`fdi.sim.calibration`); ``False`` refits.

    Returns:
        A :class:`~fdi.records.Run` for a single scenario, else a list in input order.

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

    # Check, plan and calibrate everything first: errors surface before any run starts.
    robots = RobotCache()
    calibrator = Calibrator(robots, CalibrationCache() if cache else None)
    prepared = prepare(loaded, robots, calibrations=calibrator)
    if out_dir is not None:
        out_dir.mkdir(parents=True, exist_ok=True)

    groups: dict[tuple[Any, ...], list[int]] = {}
    for i, p in enumerate(prepared):
        groups.setdefault(group_key(p), []).append(i)

    runs: list[Run | None] = [None] * len(loaded)
    for members in groups.values():
        for start in range(0, len(members), batch_size):
            rows = members[start : start + batch_size]
            batch = [prepared[i] for i in rows]
            result = run_group(batch, robots)
            nominal = robots(batch[0].scenario.robot)
            for j, i in enumerate(rows):
                run = make_run(prepared[i], nominal, result, j)
                if out_dir is not None:
                    run.path = write_run(run, out_dir / f"{run.name}.mcap")
                runs[i] = run
                if on_run is not None:
                    on_run(run)
    done = [r for r in runs if r is not None]
    return done[0] if single else done
