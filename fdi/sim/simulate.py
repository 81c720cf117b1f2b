"""``fdi.simulate``: plan, run in lockstep batches, and log scenarios."""

from __future__ import annotations

import contextlib
import dataclasses
from collections import deque
from collections.abc import Callable, Sequence
from concurrent.futures import Future, ThreadPoolExecutor
from pathlib import Path
from typing import overload

from fdi._output import check_folder, check_name
from fdi.detect.protocol import Detector
from fdi.detect.registry import DETECTORS
from fdi.errors import ConfigError, ConfigTypeError
from fdi.io import write_run
from fdi.records import Run
from fdi.scenario import Scenario
from fdi.sim.assemble import make_run
from fdi.sim.execute import group_rows, run_group
from fdi.sim.fit import Fitter
from fdi.sim.fitted import Fitted
from fdi.sim.prepare import RobotCache, prepare
from fdi.sim.scene import scene_batches

__all__ = ["LOG_THREADS", "log_names", "simulate"]

#: Threads writing logs while the runs after theirs are assembled; at most this many
#: assembled runs wait for their logs.
LOG_THREADS = 2


@overload
def simulate(
    scenarios: Scenario | str,
    log_dir: str | Path | None = None,
    *,
    batch_size: int = 256,
    on_run: Callable[[Run], None] | None = None,
    cache: bool = True,
    fitted: Fitted | Sequence[Fitted] | None = None,
    detectors: Sequence[Detector] = (),
) -> Run: ...


@overload
def simulate(
    scenarios: list[Scenario] | list[Scenario | str] | tuple[Scenario | str, ...],
    log_dir: str | Path | None = None,
    *,
    batch_size: int = 256,
    on_run: Callable[[Run], None] | None = None,
    cache: bool = True,
    fitted: Fitted | Sequence[Fitted] | None = None,
    detectors: Sequence[Detector] = (),
) -> list[Run]: ...


def simulate(
    scenarios: Scenario | str | Sequence[Scenario | str],
    log_dir: str | Path | None = None,
    *,
    batch_size: int = 256,
    on_run: Callable[[Run], None] | None = None,
    cache: bool = True,
    fitted: Fitted | Sequence[Fitted] | None = None,
    detectors: Sequence[Detector] = (),
) -> Run | list[Run]:
    """Simulate one scenario or many, in lockstep batches, optionally logging each run.

    Scenarios that share the robot, time grid, controller and integrator (and,
    when diagnosed, the sensors and diagnosis settings) run together in one
    vectorised batch of at most ``batch_size`` rows; a single scenario is a batch
    of one. Every reference is planned, every fault checked and every detector
    calibration found (or fitted on fault-free copies of the scenario) before any
    simulation starts, so bad input fails early.

    What a diagnosis needs before it runs (the observers' model, the Kalman intensity
    and the detector calibration) is the scenario's fit (:func:`fdi.fit`): given as
    ``fitted``, or else fitted here (or taken from the fit cache), once per fit
    fingerprint of the call. The scenarios passed in are never changed; each run
    records its fit's fingerprint and provenance (``run.metadata["fit"]``).

    Args:
        scenarios: A :class:`~fdi.scenario.Scenario`, a shipped scenario name or
            path, or a sequence of them.
        log_dir: Folder for one log per run (created if needed), named by
            :func:`log_names`: ``<scenario name>.mcap``, or for scenarios that share a
            name ``<name>-seed<seed>.mcap`` (``<name>-<index>.mcap`` when their seeds
            are the same too), so that no log overwrites another; ``None`` writes no logs.
        batch_size: Largest number of scenarios simulated in lockstep.
        on_run: Called with each finished run (after its log is written).
        cache: Take fits from, and save new ones to, the fit cache
            (:class:`fdi.sim.fit.FitCache`); ``False`` refits. Unused with ``fitted``.
        fitted: The scenarios' fit (:func:`fdi.fit`, :func:`fdi.load_fitted`): one
            for every scenario, or one per scenario in order; each must be the fit of
            its scenario (same fingerprint: any seed, name and faults).
        detectors: Detectors of your own (instances of :class:`fdi.Detector`) run
            after each scenario's ``diagnosis.detectors``, as if listed there with
            their parameters; fitted in the calibration by their ``fit``. A class
            not registered is registered for the call only.

    Returns:
        A :class:`~fdi.records.Run` for a single scenario, else a list in input order.

    Raises:
        FdiError: On an invalid scenario, an unloadable robot, an unreachable
            path, (unless ``relax_limits``) a reference outside the joint limits, or
            a ``fitted`` of another scenario (naming the first setting that differs).
    """
    items: list[Scenario | str]
    if isinstance(scenarios, Scenario | str):
        single, items = True, [scenarios]
    else:
        single, items = False, list(scenarios)
    loaded = [s if isinstance(s, Scenario) else Scenario.load(s) for s in items]
    with contextlib.ExitStack() as registered:
        for cls in _classes(detectors):
            registered.enter_context(DETECTORS.registered(cls))
        if detectors:
            loaded = [_with_detectors(s, detectors) for s in loaded]
        runs = _simulate(loaded, log_dir, batch_size, on_run, cache, fitted)
    return runs[0] if single else runs


def _classes(detectors: Sequence[Detector]) -> list[type[Detector]]:
    """The classes of ``detectors`` to register for a call (the others are registered already).

    Raises:
        ConfigError: For an item that is not a :class:`fdi.Detector` (a ``TypeError`` too).
        PluginError: For a class whose name another registered detector has.
    """
    if isinstance(detectors, Detector) or not isinstance(detectors, Sequence):
        raise ConfigTypeError(
            f"must be a sequence of fdi.Detector instances, got {detectors!r}", key="detectors"
        )
    out: list[type[Detector]] = []
    for i, d in enumerate(detectors):
        if not isinstance(d, Detector):
            raise ConfigTypeError(
                f"expected an instance of an fdi.Detector subclass, got {d!r}",
                key=f"detectors[{i}]",
            )
        cls = type(d)
        if cls in out:
            continue
        if cls.kind() in DETECTORS and DETECTORS.get(cls.kind()).config is cls:
            continue
        out.append(cls)
    return out


def _with_detectors(scenario: Scenario, detectors: Sequence[Detector]) -> Scenario:
    """``scenario`` with ``detectors`` after its own."""
    diag = scenario.diagnosis
    listed = (*diag.detectors, *detectors)
    return scenario.replace(diagnosis=dataclasses.replace(diag, detectors=listed))


def _simulate(
    loaded: list[Scenario],
    log_dir: str | Path | None,
    batch_size: int,
    on_run: Callable[[Run], None] | None,
    cache: bool,
    fitted: Fitted | Sequence[Fitted] | None,
) -> list[Run]:
    """:func:`simulate` of loaded scenarios, every run in input order."""
    if batch_size < 1:
        raise ValueError(f"batch_size must be >= 1, got {batch_size}")
    out_dir = Path(log_dir) if log_dir is not None else None
    files = log_names(loaded)

    # Check, plan and calibrate everything first: errors surface before any run starts.
    if out_dir is not None:
        for s in loaded:
            check_name(s.name, what="scenario name")  # it names the log file
        check_folder(out_dir, create=False)  # a read-only or full disk, before the work
    robots = RobotCache()
    fits = _given(loaded, fitted) if fitted is not None else Fitter(robots, cache=cache)
    prepared = prepare(loaded, robots, fits=fits)
    if out_dir is not None:
        check_folder(out_dir)

    runs: list[Run | None] = [None] * len(loaded)

    def finish(i: int, run: Run, written: Future[Path] | None) -> None:
        if written is not None:
            run.path = written.result()  # a failed write raises here
        runs[i] = run
        if on_run is not None:
            on_run(run)

    # Logs are written (encoded, compressed, flushed to the disk) in LOG_THREADS threads
    # while the next runs are cut out of their batch: zstd, the CRCs and fsync release
    # the GIL. A run is finished, in input order, once its log is complete.
    pending: deque[tuple[int, Run, Future[Path] | None]] = deque()
    waiting = LOG_THREADS if out_dir is not None else 0  # without logs, hand each on at once
    with ThreadPoolExecutor(LOG_THREADS, thread_name_prefix="fdi-log") as writer:
        for members in group_rows(prepared):
            for start in range(0, len(members), batch_size):
                rows = members[start : start + batch_size]
                batch = [prepared[i] for i in rows]
                result = run_group(batch, robots)
                first = batch[0].scenario
                nominal = robots(first.robot, options=first.robot_options)
                for j, i in enumerate(rows):
                    run = make_run(prepared[i], nominal, result, j)
                    written = None
                    if out_dir is not None:
                        extra = scene_batches(run, nominal)  # Pinocchio: this thread only
                        written = writer.submit(write_run, run, out_dir / files[i], extra=extra)
                    pending.append((i, run, written))
                    while len(pending) > waiting:
                        finish(*pending.popleft())
        while pending:
            finish(*pending.popleft())
    return [r for r in runs if r is not None]


def _given(
    scenarios: Sequence[Scenario], fitted: Fitted | Sequence[Fitted]
) -> Callable[[Scenario], Fitted]:
    """The given fit of each scenario, each checked against its scenario up front."""
    if isinstance(fitted, Fitted):
        given = [fitted] * len(scenarios)
    else:
        given = list(fitted)
        if len(given) != len(scenarios) or not all(isinstance(f, Fitted) for f in given):
            raise ConfigError(
                f"must be one Fitted (fdi.fit) or one per scenario ({len(scenarios)}), "
                f"got {len(given)} item(s)",
                key="fitted",
            )
    for s, f in zip(scenarios, given, strict=True):
        f.check(s)
    by_id = {id(s): f for s, f in zip(scenarios, given, strict=True)}

    def fit_of(scenario: Scenario) -> Fitted:
        return by_id[id(scenario)]

    return fit_of


def log_names(scenarios: Sequence[Scenario]) -> list[str]:
    """One distinct log file name per scenario, in order.

    A scenario whose name no other scenario shares logs to ``<name>.mcap``.
    Scenarios that share a name log to ``<name>-seed<seed>.mcap`` when their seeds
    differ, else to ``<name>-<k>.mcap`` with ``k`` their position among those
    sharing the name, from 1. A made-up name that is another scenario's name, or
    already made up, gets a further ``-<k>`` suffix. So three seeds of ``paper``
    log to ``paper-seed0.mcap``, ``paper-seed1.mcap`` and ``paper-seed2.mcap``.
    """
    shared: dict[str, list[int]] = {}
    for i, s in enumerate(scenarios):
        shared.setdefault(s.name, []).append(i)
    stems = [s.name for s in scenarios]
    used = set(shared)  # a made-up name never takes a scenario's own name
    for name, members in shared.items():
        if len(members) == 1:
            continue
        seeds = [scenarios[i].seed for i in members]
        by_seed = len(set(seeds)) == len(seeds)
        for k, i in enumerate(members, start=1):
            stem = f"{name}-seed{scenarios[i].seed}" if by_seed else f"{name}-{k}"
            unique, extra = stem, 1
            while unique in used:
                extra += 1
                unique = f"{stem}-{extra}"
            used.add(unique)
            stems[i] = unique
    return [f"{stem}.mcap" for stem in stems]
