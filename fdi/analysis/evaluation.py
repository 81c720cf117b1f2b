"""Evaluation of detectors over a dataset as tidy pandas tables, one function each.

:func:`score_runs` replays every detector of the runs (:mod:`fdi.analysis.replay`)
at the calibrated threshold or a sweep of factors of it and scores each run with
:func:`fdi.analysis.scoring.diagnosis_metrics`, the one definition of a
detection (an alarm in the fault's window) and of a false alarm (an alarm
outside every window); it streams the runs (memory flat in their number) and
returns a :class:`Scores`: one row per detector × factor × run × fault
(``faults``) and per detector × factor × run (``runs``), the run's decision
(primary detector and validity check, as the run itself scores it) as the
detector :data:`DECISION` beside each detector. From it:

- :func:`detection_probability`: per detector × type × joint × size, within the
  detection deadline (:data:`~fdi.analysis.scoring.DEADLINE_S`, 0.2 s by
  default) with a Wilson 95 % interval, and detected at all beside it;
  :func:`delays` (median, p90) and :func:`delay_cdf`;
- :func:`false_alarm_rate`: false alarms per hour of the fault-free runs with
  the exact Poisson 95 % interval, and the mean time between false alarms;
- :func:`roc`: detection probability against false alarms per hour over the
  threshold sweep, per detector and fault class; :func:`auroc`: per-run score
  AUROC in the voraus-AD style (one per fault category against the fault-free
  runs, then their mean), the score being the run's largest statistic over
  threshold ``max_k,c s_k,c / h_c`` after the warm-up;
- :func:`minimum_detectable_fault`: the size at 50 % and 95 % detection within
  the deadline per type and joint (:func:`fdi.analysis.intervals.size_at`, the
  one MDF definition; and in σ when given);
- :func:`~fdi.analysis.confusion.confusion` (re-exported here): isolation
  confusion counts class × class or joint × joint, with the structurally
  non-isolable pairs marked.
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

import numpy as np
from numpy.typing import ArrayLike

from fdi.analysis import intervals
from fdi.analysis.alarm_state import in_alarm
from fdi.analysis.confusion import NON_ISOLABLE_CLASSES, confusion
from fdi.analysis.joint_order import sort_by_joint
from fdi.analysis.replay import BATCH_RUNS, replay, replay_input
from fdi.analysis.residual_series import _dt
from fdi.analysis.scoring import DEADLINE_S, REBASE_EVENT, diagnosis_metrics
from fdi.analysis.settling import normalised_residuals
from fdi.monitor.spec import VALIDITY
from fdi.records import Run
from fdi.robot_of_run import load_robot

if TYPE_CHECKING:
    import pandas as pd

    from fdi.detect.events import DetectionEvent

__all__ = [
    "DECISION",
    "FAULT_COLUMNS",
    "NON_ISOLABLE_CLASSES",
    "RUN_COLUMNS",
    "Scores",
    "auroc",
    "confusion",
    "delay_cdf",
    "delays",
    "detection_probability",
    "false_alarm_rate",
    "minimum_detectable_fault",
    "residual_sigma",
    "roc",
    "score_runs",
]

_HOUR = 3600.0
#: The ``detector`` of the rows that score the run's decision: its primary detector
#: and its validity check, as the run's own metrics score it.
DECISION = "decision"
#: Columns of :attr:`Scores.faults` and :attr:`Scores.runs`.
FAULT_COLUMNS = ("detector", "factor", "run", "type", "fault_class", "joint", "size",
                 "detected", "in_time", "delay", "n_detections", "blind_s")  # fmt: skip
RUN_COLUMNS = ("detector", "factor", "run", "faulty", "category", "hours", "false_alarms",
               "blind_s", "score")  # fmt: skip


@dataclass(frozen=True)
class Scores:
    """Scored runs.

    Attributes:
        faults: One row per detector × factor × run × fault: ``detector`` (a
            detector, or :data:`DECISION`), ``factor``, ``run``, ``type``,
            ``fault_class``, ``joint`` (URDF name, ``"none"`` for no single joint),
            ``size``, ``detected`` (at all,
            while active), ``in_time`` (within the deadline), ``delay`` (s, NaN when
            not detected), ``n_detections``, ``blind_s`` (time in alarm from its
            onset to the re-base after it, or its margin's end; NaN when the
            statistic was not logged; :mod:`fdi.analysis.scoring`).
        runs: One row per detector × factor × run: ``detector``, ``factor``,
            ``run``, ``faulty``, ``category`` (its first fault's type, or
            ``"fault-free"``), ``hours``, ``false_alarms``, ``blind_s`` (the run's
            blind time, s), ``score`` (the run's largest statistic over threshold;
            NaN when not logged).
        joint_names: The runs' joint names, each once, in joint-space order: the order
            of the tables' joints (:mod:`fdi.analysis.joint_order`).
    """

    faults: pd.DataFrame
    runs: pd.DataFrame
    joint_names: tuple[str, ...] = ()


def score_runs(
    runs: Iterable[Run],
    *,
    detectors: Sequence[str] | None = None,
    factors: ArrayLike | None = None,
    deadline: float = DEADLINE_S,
) -> Scores:
    """Replay and score each run's detectors, and its decision, at each threshold factor.

    Besides each detector, the row ``detector = "decision"`` scores what the run
    decides (:data:`DECISION`): its primary detector replayed at the factor and
    its validity check as logged, the events the run's own metrics score.

    Args:
        runs: Diagnosed runs (read logs; any iterable, consumed once).
        detectors: Detectors to score (default: each run's own, and the decision).
        factors: Threshold factors of the calibrated thresholds (default ``[1.0]``).
        deadline: Detection deadline after onset, s (``in_time``).
    """
    import pandas as pd

    values = np.atleast_1d(np.asarray([1.0] if factors is None else factors, dtype=float))
    fault_rows: list[dict[str, Any]] = []
    run_rows: list[dict[str, Any]] = []
    batch: list[Run] = []
    names: dict[str, None] = {}
    for run in runs:
        batch.append(run)
        names.update(dict.fromkeys(run.joint_names))
        if len(batch) == BATCH_RUNS:
            _score_batch(batch, detectors, values, deadline, fault_rows, run_rows)
            batch = []
    if batch:
        _score_batch(batch, detectors, values, deadline, fault_rows, run_rows)
    return Scores(
        faults=pd.DataFrame(fault_rows, columns=list(FAULT_COLUMNS)),
        runs=pd.DataFrame(run_rows, columns=list(RUN_COLUMNS)),
        joint_names=tuple(names),
    )


def detection_probability(
    faults: pd.DataFrame,
    by: Sequence[str] = ("detector", "type", "joint", "size"),
    confidence: float = 0.95,
    *,
    joint_names: Sequence[str] = (),
) -> pd.DataFrame:
    """Detection probability within the deadline per group, with its Wilson interval.

    Rows: the ``by`` keys, ``n`` (faults), ``in_time`` (detected within the deadline),
    ``probability = in_time / n`` with its Wilson interval (``lower``, ``upper``),
    and beside it ``detected`` (detected at all while active) and
    ``probability_any = detected / n``; sorted by ``by``, joints in the order of
    ``joint_names`` (:attr:`Scores.joint_names`) and ``"none"`` last
    (:func:`~fdi.analysis.joint_order.sort_by_joint`).
    """
    g = faults.groupby(list(by), dropna=False)
    out = g.agg(n=("detected", "size"), in_time=("in_time", "sum"), detected=("detected", "sum"))
    out = out.reset_index()
    out["in_time"] = out["in_time"].astype(int)
    out["detected"] = out["detected"].astype(int)
    out["probability"] = out["in_time"] / out["n"]
    out["lower"], out["upper"] = intervals.wilson_interval(out["in_time"], out["n"], confidence)
    out["probability_any"] = out["detected"] / out["n"]
    return sort_by_joint(out, by, joint_names)


def delays(
    faults: pd.DataFrame,
    by: Sequence[str] = ("detector", "type"),
    *,
    joint_names: Sequence[str] = (),
) -> pd.DataFrame:
    """Detection delay per group over the detected faults: count, median, p90, mean, max (s).

    Sorted by ``by``, joints in the order of ``joint_names``, ``"none"`` last.
    """
    hit = faults[faults["detected"]]
    g = hit.groupby(list(by), dropna=False)["delay"]
    out = g.agg(
        n="size",
        median="median",
        p90=lambda d: float(np.quantile(d, 0.9)),
        mean="mean",
        max="max",
    )
    return sort_by_joint(out.reset_index(), by, joint_names)


def delay_cdf(
    faults: pd.DataFrame,
    by: Sequence[str] = ("detector", "type"),
    *,
    joint_names: Sequence[str] = (),
) -> pd.DataFrame:
    """Empirical CDF of the detection delay per group: ``delay`` (s) and ``cdf``.

    ``cdf`` is the share of the group's faults (detected or not) detected within
    ``delay``; it ends below 1 when some are missed. Groups follow ``by``, joints in
    the order of ``joint_names``, ``"none"`` last.
    """
    import pandas as pd

    parts = []
    for key, grp in faults.groupby(list(by), dropna=False):
        d = np.sort(grp.loc[grp["detected"], "delay"].to_numpy(dtype=float))
        row = dict(zip(by, key if isinstance(key, tuple) else (key,), strict=True))
        frame = pd.DataFrame({"delay": d, "cdf": np.arange(1, d.size + 1) / len(grp)})
        parts.append(frame.assign(**row)[[*by, "delay", "cdf"]])
    if not parts:
        return pd.DataFrame(columns=[*by, "delay"])
    return sort_by_joint(pd.concat(parts, ignore_index=True), by, joint_names)


def false_alarm_rate(
    runs: pd.DataFrame, by: Sequence[str] = ("detector", "factor"), confidence: float = 0.95
) -> pd.DataFrame:
    """False alarms per hour of the fault-free runs, exact Poisson interval, and MTBFA (h)."""
    free = runs[~runs["faulty"]]
    out = free.groupby(list(by), dropna=False).agg(
        n_runs=("run", "size"), hours=("hours", "sum"), false_alarms=("false_alarms", "sum")
    )
    out = out.reset_index()
    out["rate_per_hour"] = out["false_alarms"] / out["hours"]
    out["lower"], out["upper"] = intervals.poisson_interval(
        out["false_alarms"], out["hours"], confidence
    )
    # mean time between false alarms: hours / count (inf without any)
    with np.errstate(divide="ignore"):
        out["mtbfa_hours"] = out["hours"] / out["false_alarms"].astype(float)
    return out


def roc(scores: Scores, by: Sequence[str] = ("detector", "fault_class")) -> pd.DataFrame:
    """ROC over the factor sweep: detection probability against false alarms per hour.

    One row per group × factor: ``probability`` (faults detected in their window) and
    ``false_alarms_per_hour`` (of the fault-free runs, shared by the classes).
    """
    p = detection_probability(scores.faults, by=[*by, "factor"])
    fa = false_alarm_rate(scores.runs, by=["detector", "factor"])
    fa = fa[["detector", "factor", "rate_per_hour"]]
    out = p.merge(fa.rename(columns={"rate_per_hour": "false_alarms_per_hour"}), how="left")
    return out.sort_values([*by, "factor"], ignore_index=True)


def auroc(runs: pd.DataFrame, factor: float = 1.0) -> pd.DataFrame:
    """Per-run score AUROC per detector: one per fault category against the fault-free runs.

    Rows ``detector``, ``category``, ``n_faulty``, ``n_free``, ``auroc``, and per
    detector a row ``category = "mean"``, the mean over its categories (voraus-AD).
    """
    import pandas as pd

    rows = []
    at = runs[np.isclose(runs["factor"], factor)]
    for det, grp in at.groupby("detector"):
        free = grp.loc[~grp["faulty"], "score"].to_numpy(dtype=float)
        values = []
        for cat, sub in grp[grp["faulty"]].groupby("category"):
            a = intervals.auroc(sub["score"].to_numpy(dtype=float), free)
            values.append(a)
            rows.append(
                dict(detector=det, category=cat, n_faulty=len(sub), n_free=free.size, auroc=a)
            )
        mean = float(np.mean(values)) if values else math.nan
        n_faulty = int(grp["faulty"].sum())
        rows.append(
            dict(detector=det, category="mean", n_faulty=n_faulty, n_free=free.size, auroc=mean)
        )
    return pd.DataFrame(rows, columns=["detector", "category", "n_faulty", "n_free", "auroc"])


def minimum_detectable_fault(
    detection: pd.DataFrame,
    levels: Sequence[float] = (0.5, 0.95),
    sigma: Mapping[tuple[str, str], float] | None = None,
    *,
    joint_names: Sequence[str] = (),
) -> pd.DataFrame:
    """The MDF at each detection level per detector × type × joint, on the size grid.

    The one MDF definition, :func:`fdi.analysis.intervals.size_at`, on the
    detection-within-deadline curve (``probability``): the size from which it stays
    at or above the level, interpolated in log size. Sizes that are not > 0 are
    left out (a log axis).

    Args:
        detection: :func:`detection_probability` by detector, type, joint and size.
        levels: Detection probabilities to reach.
        sigma: The fault-free residual's σ per (type, joint name), in the size's unit; adds
            ``size_50_sigma`` ... (the size over σ). For a torque fault, the
            momentum residual's σ of :func:`residual_sigma` is in N·m.
        joint_names: The joints' order (:attr:`Scores.joint_names`), ``"none"`` last.

    Returns:
        Rows ``detector``, ``type``, ``joint``, and per level ``size_50`` (NaN when
        never reached; the smallest size when already reached there),
        ``size_50_where`` (``interpolated``, ``below_grid`` or ``above_grid``) and
        ``size_50_text`` (as shown: ``"≤ 0.02"``, ``"—"``).
    """
    import pandas as pd

    rows = []
    positive = detection[detection["size"].astype(float) > 0]
    for (det, kind, joint), grp in positive.groupby(["detector", "type", "joint"]):
        row: dict[str, Any] = dict(detector=det, type=kind, joint=joint)
        sizes, p = grp["size"].to_numpy(float), grp["probability"].to_numpy(float)
        for level in levels:
            col = f"size_{round(level * 100)}"
            size, where = intervals.size_at(sizes, p, level)
            row[col] = math.nan if size is None else size
            row[f"{col}_where"] = where
            row[f"{col}_text"] = intervals.size_text(size, where)
            if sigma is not None and (kind, joint) in sigma:
                row[f"{col}_sigma"] = row[col] / float(sigma[(kind, joint)])
        rows.append(row)
    return sort_by_joint(pd.DataFrame(rows), ("detector", "type", "joint"), joint_names)


def residual_sigma(
    runs: Iterable[Run], output: str = "residual", *, warmup: int | None = None
) -> dict[str, float]:
    """σ per joint (by URDF name, in joint order) of a logged output over the fault-free runs.

    After the warm-up.

    The unit is the output's (N·m for the momentum residual, rad/s for the
    consistency one); a run is fault-free when its metrics score no fault.

    Args:
        runs: Runs (the faulty ones are skipped).
        output: The series, ``(n, nv)`` per run.
        warmup: Steps left out at the start (default: each run's recorded warm-up).
    """
    sums: list[np.ndarray] = []
    count = 0
    names: tuple[str, ...] = ()
    for run in runs:
        x = fault_free_samples(run, output, warmup)
        if x is not None:
            names = names or run.joint_names
            sums = add_moments(sums, x)
            count += x.shape[0]
    return pooled_sigma(sums, count, names)


def fault_free_samples(run: Run, output: str, warmup: int | None = None) -> np.ndarray | None:
    """``output (n, nv)`` of a fault-free run after the warm-up, rows with a NaN left out.

    ``None`` for a run whose metrics score a fault, or without the series; ``warmup``
    defaults to the run's recorded warm-up.
    """
    a = getattr(run, output, None)
    if run.metrics.get("diagnosis") or a is None:
        return None
    k0 = int(_diag(run).get("warmup_steps", 0)) if warmup is None else warmup
    x = np.asarray(a, dtype=np.float64)[k0:]
    return x[np.isfinite(x).all(axis=1)]


def add_moments(sums: list[np.ndarray], x: np.ndarray) -> list[np.ndarray]:
    """``[Σx, Σx²]`` per column with the rows of ``x`` added (``[]`` to start)."""
    s1, s2 = x.sum(axis=0), (x * x).sum(axis=0)
    return [s1, s2] if not sums else [sums[0] + s1, sums[1] + s2]


def pooled_sigma(sums: list[np.ndarray], n: int, names: Sequence[str]) -> dict[str, float]:
    """σ per column, by name, of ``n`` rows from their ``[Σx, Σx²]``.

    ``σ² = (Σx² - (Σx)²/n) / (n - 1)``, the unbiased variance.
    """
    if not sums or n < 2:
        return {}
    mean = sums[0] / n
    var = np.maximum(sums[1] / n - mean * mean, 0.0) * n / (n - 1)
    return {names[j]: float(math.sqrt(v)) for j, v in enumerate(var)}


# -- helpers -------------------------------------------------------------------------------
def _score_batch(
    batch: list[Run],
    detectors: Sequence[str] | None,
    factors: np.ndarray,
    deadline: float,
    fault_rows: list[dict[str, Any]],
    run_rows: list[dict[str, Any]],
) -> None:
    faults = [_faults(r) for r in batch]
    names = list(detectors) if detectors is not None else [*_detectors(batch), DECISION]
    replayed: dict[str, tuple[list[int], Any]] = {}

    def events_of(det: str) -> tuple[list[int], Any] | None:
        if det not in replayed:
            have = [b for b, r in enumerate(batch) if det in r.detectors or _replayable(r, det)]
            if not have:
                return None
            rep = replay([replay_input(batch[b], det) for b in have], det, factors=factors)
            replayed[det] = (have, rep)
        return replayed[det]

    for det in names:
        if det == DECISION:
            rows = _decision_events(batch, factors, events_of)
        else:
            got = events_of(det)
            if got is None:
                continue
            have, rep = got
            rows = {b: [list(rep.events[i][j]) for i in range(factors.size)]
                    for j, b in enumerate(have)}  # fmt: skip
        for b, per_factor in rows.items():
            run, (resolved, grace, duration, short) = batch[b], faults[b]
            watched = _watched(run, det)
            score = _score(run, watched)
            rebases = [float(e.time) for e in run.events if e.kind == REBASE_EVENT]
            settle_z = normalised_residuals(run.residual, run.consistency, _diag(run))
            for i, factor in enumerate(factors):
                m = diagnosis_metrics(
                    resolved, per_factor[i], t=run.t, dt=_dt(run), duration=duration,
                    grace=grace, short_window=short, detector=None, deadline=deadline,
                    rebases=rebases, in_alarm=in_alarm(run, watched, float(factor)),
                    settle_z=settle_z, joint_names=run.joint_names,
                )  # fmt: skip
                for e in m["diagnosis"]:
                    fault_rows.append(
                        dict(
                            detector=det, factor=float(factor), run=run.name, type=e["type"],
                            fault_class=e["fault_class"], joint=e["joint"],
                            size=e["size"], detected=bool(e["detected"]),
                            in_time=bool(e["in_time"]),
                            delay=math.nan if e["delay"] is None else e["delay"],
                            n_detections=e["n_detections"],
                            blind_s=math.nan if e["blind_s"] is None else e["blind_s"],
                        )
                    )  # fmt: skip
                category = m["diagnosis"][0]["type"] if m["diagnosis"] else "fault-free"
                run_rows.append(
                    dict(
                        detector=det, factor=float(factor), run=run.name,
                        faulty=bool(m["diagnosis"]), category=category,
                        hours=duration / _HOUR, false_alarms=m["false_alarms"]["count"],
                        blind_s=math.nan if m["blind_s"] is None else m["blind_s"],
                        score=score,
                    )
                )  # fmt: skip


def _decision_events(
    batch: list[Run], factors: np.ndarray, events_of: Any
) -> dict[int, list[list[Any]]]:
    """Per run index, per factor: the primary's replayed events and the validity check's."""
    out: dict[int, list[list[Any]]] = {}
    by_primary: dict[str, list[int]] = {}
    for b, run in enumerate(batch):
        primary = _diag(run).get("primary")
        if primary:
            by_primary.setdefault(str(primary), []).append(b)
    for primary, members in by_primary.items():
        got = events_of(primary)
        if got is None:
            continue
        have, rep = got
        for j, b in enumerate(have):
            if b not in members:
                continue
            check = _logged(batch[b], VALIDITY)
            out[b] = [sorted([*rep.events[i][j], *check], key=lambda d: float(d.time))
                      for i in range(factors.size)]  # fmt: skip
    return dict(sorted(out.items()))


def _logged(run: Run, det: str) -> list[DetectionEvent]:
    """The run's logged detection events of ``det``, as :class:`DetectionEvent`."""
    from fdi.analysis.replay import online_detections
    from fdi.detect.events import DetectionEvent

    return [
        DetectionEvent(
            float(e.time), run.joint_number(e.joint), float(e.value), math.nan, det, e.channel or ""
        )
        for e in online_detections(run, det)
    ]


def _diag(run: Run) -> dict[str, Any]:
    """The run's diagnosis settings as logged (empty without a diagnosis)."""
    return run.metadata.get("diagnosis") or {}


def _watched(run: Run, det: str) -> str:
    """The detector whose statistic scores ``det``: itself, or the decision's primary."""
    return str(_diag(run).get("primary") or "") if det == DECISION else det


def _detectors(batch: list[Run]) -> list[str]:
    return list(dict.fromkeys(d for r in batch for d in _diag(r).get("detectors") or {}))


def _replayable(run: Run, det: str) -> bool:
    return "calibration" in ((_diag(run).get("detectors") or {}).get(det) or {})


def _score(run: Run, det: str) -> float:
    """The run's largest statistic of ``det`` over threshold (NaN if not logged)."""
    if det not in run.detectors:
        return math.nan
    s, h = run.statistic(det), run.threshold(det)
    with np.errstate(invalid="ignore"):
        ratio = s / h
    return float(np.nanmax(ratio)) if np.isfinite(ratio).any() else math.nan


def _faults(run: Run) -> tuple[tuple[Any, ...], float, float, float]:
    """The run's resolved faults (and disturbances), its grace, duration and short window, s."""
    from fdi.faults.validate import validate_faults
    from fdi.scenario import Scenario
    from fdi.sim.prepare import disturbance_faults

    scenario = Scenario.from_dict(run.metadata["scenario"], source=f"run {run.name!r}")
    opts = scenario.robot_options
    robot = load_robot(scenario.robot, opts.tool_frame, opts.locked)
    d, dt = scenario.duration, scenario.dt
    resolved = validate_faults(
        scenario.faults, robot, duration=d, dt=dt, key="faults", source=run.name
    ) + validate_faults(
        disturbance_faults(scenario, robot.nv), robot, duration=d, dt=dt, key="disturbances"
    )
    duration = float(run.metrics.get("duration_s", run.n_steps * scenario.dt))
    diag = scenario.diagnosis
    return resolved, float(diag.grace), duration, float(diag.isolation_delay)
