"""The dataset report's tables, reduced from runs a batch at a time, and its summary.

:class:`Accumulator` keeps, per batch of runs, only their score rows
(:func:`~fdi.analysis.evaluation.score_runs`), their isolation counts
(:func:`~fdi.analysis.confusion.confusion`) and the sums of the fault-free
residuals (``Σx``, ``Σx²``, ``n`` per joint after the warm-up, as
:func:`~fdi.analysis.evaluation.residual_sigma` pools them). :meth:`Accumulator.tables`
gives the evaluation functions' DataFrames over every run, the detection tables at
the calibrated threshold (factor 1), their joints in the runs' joint order with
``"none"`` last (:mod:`fdi.analysis.joint_order`):

=================  ===========================================================
``detection``      :func:`~fdi.analysis.evaluation.detection_probability`
``delays``         :func:`~fdi.analysis.evaluation.delays`
``delay_cdf``      :func:`~fdi.analysis.evaluation.delay_cdf` by detector and class
``false_alarms``   :func:`~fdi.analysis.evaluation.false_alarm_rate` (every factor)
``roc``            :func:`~fdi.analysis.evaluation.roc`
``auroc``          :func:`~fdi.analysis.evaluation.auroc`
``mdf``            :func:`~fdi.analysis.evaluation.minimum_detectable_fault` of the
                   sized faults, in σ of the fault-free residual
                   (:func:`fdi.faults.sizing.sigma_unit`), plus the size's ``unit``
``confusion_*``    :func:`~fdi.analysis.confusion.confusion` by class and by joint
=================  ===========================================================
"""

from __future__ import annotations

import itertools
import json
import math
from collections.abc import Sequence
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from fdi._output import replacing, write_text
from fdi.analysis import evaluation as ev
from fdi.analysis.confusion import sort_confusion
from fdi.analysis.joint_order import joint_names_of
from fdi.analysis.scoring import DEADLINE_S
from fdi.records import Run

if TYPE_CHECKING:
    import pandas as pd

__all__ = ["CSV_TABLES", "Accumulator", "size_unit", "summary", "write_csv", "write_summary"]

#: Tables written as ``<name>.csv``, in this order.
CSV_TABLES = (
    "detection",
    "delays",
    "false_alarms",
    "roc",
    "auroc",
    "mdf",
    "confusion_class",
    "confusion_joint",
)
#: Outputs whose fault-free σ sizes faults: σ_r (N·m) and σ_c (rad/s).
_SIGMA_OUTPUTS = ("residual", "consistency")
_CONFUSION = ["true", "isolated", "count", "non_isolable"]
#: Columns of the score rows (:func:`~fdi.analysis.evaluation.score_runs`), for no runs.
_FAULT_ROWS = list(ev.FAULT_COLUMNS)


class Accumulator:
    """Score rows, isolation counts and fault-free residual sums of the runs added so far.

    Args:
        factors: Threshold factors to score at (1.0 among them).
        deadline: Detection deadline after onset, s.
    """

    def __init__(self, factors: Sequence[float], deadline: float = DEADLINE_S) -> None:
        self.factors = [float(f) for f in factors]
        self.deadline = float(deadline)
        self.n_runs = 0
        self.first: Run | None = None
        self.joint_names: tuple[str, ...] = ()
        self._faults: list[pd.DataFrame] = []
        self._runs: list[pd.DataFrame] = []
        self._confusion: dict[str, list[pd.DataFrame]] = {"class": [], "joint": []}
        self._sums: dict[str, list[np.ndarray]] = {o: [] for o in _SIGMA_OUTPUTS}
        self._count: dict[str, int] = dict.fromkeys(_SIGMA_OUTPUTS, 0)

    def add(self, runs: list[Run]) -> None:
        """Reduce a batch of runs to rows and sums (the runs may then be dropped)."""
        if not runs:
            return
        self.first = self.first or runs[0]
        self.joint_names = tuple(dict.fromkeys((*self.joint_names, *joint_names_of(runs))))
        self.n_runs += len(runs)
        scores = ev.score_runs(runs, factors=self.factors, deadline=self.deadline)
        self._faults.append(scores.faults)
        self._runs.append(scores.runs)
        for axis, parts in self._confusion.items():
            parts.append(ev.confusion(runs, axis))
        for run, output in itertools.product(runs, _SIGMA_OUTPUTS):
            x = ev.fault_free_samples(run, output)
            if x is not None:
                self._sums[output] = ev.add_moments(self._sums[output], x)
                self._count[output] += x.shape[0]

    def scores(self) -> ev.Scores:
        """The score rows of every run added."""
        import pandas as pd

        if not self._runs:  # no labelled run was added
            return ev.Scores(faults=pd.DataFrame(columns=_FAULT_ROWS), runs=_run_rows())
        return ev.Scores(
            faults=pd.concat(self._faults, ignore_index=True),
            runs=pd.concat(self._runs, ignore_index=True),
            joint_names=self.joint_names,
        )

    def sigma(self, output: str) -> dict[str, float]:
        """σ per joint (URDF name) of ``output`` over the fault-free runs, as ``residual_sigma``."""
        sums = self._sums.get(output) or []
        names = self.first.joint_names if self.first is not None else ()
        if sums and len(names) != sums[0].size:
            names = tuple(f"joint{j}" for j in range(1, sums[0].size + 1))
        return ev.pooled_sigma(sums, self._count.get(output, 0), names)

    def confusion(self, axis: str) -> pd.DataFrame:
        """Isolation counts over every run added, as :func:`~fdi.analysis.confusion.confusion`."""
        import pandas as pd

        parts = [p for p in self._confusion[axis] if len(p)]
        if not parts:
            return pd.DataFrame(columns=_CONFUSION)
        df = pd.concat(parts, ignore_index=True)
        df = df.groupby(["true", "isolated", "non_isolable"], sort=False, as_index=False)["count"]
        return sort_confusion(df.sum()[_CONFUSION], axis, self.joint_names)

    def tables(self) -> dict[str, pd.DataFrame]:
        """The report's tables over every run added (see the module docstring)."""
        scores = self.scores()
        at1 = scores.faults[np.isclose(scores.faults["factor"], 1.0)]
        runs1 = scores.runs[np.isclose(scores.runs["factor"], 1.0)]
        has_faults = len(at1) > 0
        has_free = bool((~runs1["faulty"]).any())
        out: dict[str, pd.DataFrame] = {}
        if has_faults:
            names = self.joint_names
            out["detection"] = ev.detection_probability(at1, joint_names=names)
            out["delays"] = ev.delays(at1)
            out["delay_cdf"] = ev.delay_cdf(at1, by=("detector", "fault_class"))
            out["roc"] = ev.roc(scores)
            sized = out["detection"][np.isfinite(out["detection"]["size"].astype(float))]
            mdf = ev.minimum_detectable_fault(
                sized, sigma=self._sigma_units(sized), joint_names=names
            )
            if len(mdf):
                mdf["unit"] = [size_unit(t) for t in mdf["type"]]
            out["mdf"] = mdf
        else:
            out["detection"] = _empty(["detector", "type", "joint", "size", "n", "detected"])
            out["delays"] = _empty(["detector", "type", "n", "median", "p90", "mean", "max"])
            out["delay_cdf"] = _empty(["detector", "fault_class", "delay", "cdf"])
            out["roc"] = _empty(["detector", "fault_class", "factor", "probability"])
            out["mdf"] = _empty(["detector", "type", "joint", "size_50", "size_95", "unit"])
        out["false_alarms"] = ev.false_alarm_rate(scores.runs) if has_free else _empty(
            ["detector", "factor", "n_runs", "hours", "false_alarms", "rate_per_hour"]
        )  # fmt: skip
        if has_faults and has_free:
            out["auroc"] = ev.auroc(scores.runs)
        else:
            out["auroc"] = _empty(["detector", "category", "n_faulty", "n_free", "auroc"])
        out["confusion_class"] = self.confusion("class")
        out["confusion_joint"] = self.confusion("joint")
        return out

    def _sigma_units(self, detection: pd.DataFrame) -> dict[tuple[str, str], float]:
        """One σ in each (type, joint)'s size unit (:func:`fdi.faults.sizing.sigma_unit`)."""
        from fdi.errors import ConfigError
        from fdi.faults.sizing import sigma_unit

        sr, sc = self.sigma("residual"), self.sigma("consistency")
        if not sr or not sc or self.first is None:
            return {}
        robot, dt = _robot(self.first)
        out = {}
        names = list(robot.joint_names)
        for kind, joint in detection[["type", "joint"]].drop_duplicates().itertuples(index=False):
            # the joint (from 1) a row names; 1 for a fault of no single joint
            number = names.index(str(joint)) + 1 if str(joint) in names else 1
            try:
                one = sigma_unit(
                    kind,
                    robot,
                    number,
                    sigma_residual=list(sr.values()),
                    sigma_consistency=list(sc.values()),
                    dt=dt,
                )
            except ConfigError:  # e.g. a loss of effectiveness needs the peak command
                one = None
            if one:
                out[(str(kind), str(joint))] = float(one)
        return out


def size_unit(fault_type: str) -> str:
    """The unit of a fault type's ``size`` (``"1"`` when dimensionless, ``""`` if none)."""
    from fdi.faults import fault_kind

    try:
        kind = fault_kind(fault_type)
    except ValueError:
        return ""
    units = [k.unit for k in kind.keys if k.name == "size"]
    if not units:
        return ""
    return units[0] or "1"


def summary(acc: Accumulator, tables: dict[str, pd.DataFrame], *, source: str) -> dict[str, Any]:
    """The headline figures (``summary.json``): counts, and per detector at factor 1."""
    scores = acc.scores()
    runs1 = scores.runs[np.isclose(scores.runs["factor"], 1.0)]
    one = runs1.drop_duplicates("run")
    free = one[~one["faulty"]]
    detectors = list(dict.fromkeys(runs1["detector"]))
    diag = (acc.first.metadata.get("diagnosis") or {}) if acc.first is not None else {}
    primary = diag.get("primary") if diag.get("primary") in detectors else None
    at1 = scores.faults[np.isclose(scores.faults["factor"], 1.0)]
    not_computed = []
    if acc.n_runs and not len(at1):
        not_computed.append(
            "detection probability, delays, ROC, AUROC, minimum detectable faults and "
            "confusion matrices: the runs inject no fault"
        )
    if acc.n_runs and not len(free):
        not_computed.append(
            "false alarms per hour, the ROC's false-alarm axis, AUROC and sizes in σ: the "
            "runs include no fault-free run"
        )
    per: dict[str, dict[str, Any]] = {d: {} for d in detectors}
    if len(at1):
        p = ev.detection_probability(at1, by=("detector",)).set_index("detector")
        for det in detectors:
            if det in p.index:
                r = p.loc[det]
                per[det].update(
                    faults=int(r["n"]), in_time=int(r["in_time"]), detected=int(r["detected"]),
                    detection_probability=r["probability"], detection_lower=r["lower"],
                    detection_upper=r["upper"], detection_any=r["probability_any"],
                )  # fmt: skip
            hit = at1[(at1["detector"] == det) & at1["detected"]]["delay"]
            per[det]["median_delay_s"] = float(hit.median()) if len(hit) else None
            per[det]["p90_delay_s"] = float(np.quantile(hit, 0.9)) if len(hit) else None
    fa = tables["false_alarms"]
    if len(fa):
        for r in fa[np.isclose(fa["factor"], 1.0)].itertuples(index=False):
            per[str(r.detector)].update(
                false_alarms=int(r.false_alarms), false_alarms_per_hour=r.rate_per_hour,
                false_alarms_lower=r.lower, false_alarms_upper=r.upper,
                mtbfa_hours=r.mtbfa_hours,
            )  # fmt: skip
    for det in detectors:  # blind time: in alarm from a fault's onset to its re-base
        blind = runs1.loc[runs1["detector"] == det, "blind_s"].astype(float)
        if blind.notna().any():
            per[det]["blind_s"] = float(blind.sum())
            per[det]["blind_runs"] = int((blind > 0).sum())
    au = tables["auroc"]
    for r in au[au["category"] == "mean"].itertuples(index=False):
        per[str(r.detector)]["auroc_mean"] = r.auroc
    mdf = tables["mdf"]
    # the MDF of what the runs decide (primary + validity check), else of the primary
    shown = ev.DECISION if ev.DECISION in detectors else primary
    head = mdf[mdf["detector"] == shown] if shown is not None and len(mdf) else mdf.iloc[:0]
    out = {
        "source": source,
        "runs": acc.n_runs,
        "faulty_runs": int(one["faulty"].sum()),
        "fault_free_runs": len(free),
        "fault_free_hours": float(free["hours"].sum()),
        "faults": int(len(at1) // max(1, len(detectors))),
        "detectors": detectors,
        "primary_detector": primary,
        "decision": ev.DECISION if ev.DECISION in detectors else None,
        "deadline_s": acc.deadline,
        "factors": acc.factors,
        "per_detector": per,
        "mdf": head.to_dict(orient="records"),
        "sigma": {
            "residual_nm": acc.sigma("residual"),
            "consistency_rad_s": acc.sigma("consistency"),
        },
        "auroc_definition": "per-run score max_k,c s/h after the warm-up; one AUROC per "
        "fault category against the fault-free runs, then their mean (voraus-AD)",
        "not_computed": not_computed,
    }
    return _clean(out)


def write_csv(tables: dict[str, pd.DataFrame], out: Path) -> list[Path]:
    """Write :data:`CSV_TABLES` as ``out/<name>.csv``."""
    paths = []
    for name in CSV_TABLES:
        path = out / f"{name}.csv"
        with replacing(path) as tmp:
            tables[name].to_csv(tmp, index=False)
        paths.append(path)
    return paths


def write_summary(summary_: dict[str, Any], out: Path) -> Path:
    """Write ``out/summary.json`` (strict JSON: NaN and infinities as ``null``)."""
    path = out / "summary.json"
    return write_text(path, json.dumps(summary_, indent=2, allow_nan=False) + "\n")


# -- helpers -------------------------------------------------------------------------------
def _run_rows() -> pd.DataFrame:
    import pandas as pd

    df = pd.DataFrame(columns=list(ev.RUN_COLUMNS))
    return df.astype({"faulty": bool, "factor": float, "hours": float})


def _empty(columns: list[str]) -> pd.DataFrame:
    import pandas as pd

    return pd.DataFrame(columns=columns)


def _robot(run: Run) -> tuple[Any, float]:
    from fdi.robot_of_run import load_robot
    from fdi.scenario import Scenario

    scenario = Scenario.from_dict(run.metadata["scenario"], source=f"run {run.name!r}")
    opts = scenario.robot_options
    return load_robot(scenario.robot, opts.tool_frame, opts.locked), float(scenario.dt)


def _clean(value: Any) -> Any:
    """JSON-compatible: numpy scalars as Python numbers, NaN and infinities as ``None``."""
    if isinstance(value, dict):
        return {str(k): _clean(v) for k, v in value.items()}
    if isinstance(value, list | tuple):
        return [_clean(v) for v in value]
    if isinstance(value, np.generic):
        value = value.item()
    if isinstance(value, float) and not math.isfinite(value):
        return None
    return value
