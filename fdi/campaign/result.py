"""What a campaign invocation did: counts, timings, and its summary table."""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from fdi.records import RUN_STATUSES

__all__ = ["CampaignResult", "LabelDiagnosis", "diagnosis_table"]

_HOUR = 3600.0


@dataclass(frozen=True)
class LabelDiagnosis:
    """The diagnosis figures of one label's runs (not failed) in the summary.

    Attributes:
        runs: Runs scored.
        detected: Share of the faults detected at all while active (NaN for
            fault-free runs).
        delay_s: Mean detection delay of the detected faults, s (NaN: none detected).
        n_detected: Faults detected.
        n_isolated: Detected faults the isolator named a class for.
        class_ok: Share of the detected faults isolated to the right class (a
            detected fault left unisolated counts as wrong; NaN when none was detected).
        false_alarms: False alarms of the primary detector in the runs (outside
            every fault window and its settling margin).
        fault_free_s: Fault-free operation of the runs, s.
        in_time: Share of the faults detected within the deadline
            (:data:`fdi.analysis.scoring.DEADLINE_S`; NaN for fault-free runs, or
            runs that do not record it).
    """

    runs: int
    detected: float
    delay_s: float
    n_detected: int
    n_isolated: int
    class_ok: float
    false_alarms: int
    fault_free_s: float
    in_time: float = math.nan

    @property
    def class_text(self) -> str:
        """``n/a`` (nothing detected to isolate), ``not isolated``, or the share right."""
        if self.n_detected == 0:
            return "n/a"
        if self.n_isolated == 0:
            return "not isolated"
        return _pct(self.class_ok)

    @property
    def false_alarm_text(self) -> str:
        """Count and rate per hour of fault-free operation, e.g. ``1 (2.5/h)``."""
        if self.fault_free_s <= 0:
            return f"{self.false_alarms}"
        return f"{self.false_alarms} ({self.false_alarms / self.fault_free_s * _HOUR:.3g}/h)"


@dataclass
class CampaignResult:
    """What a campaign invocation did.

    Attributes:
        root: The dataset folder.
        planned: Runs in the (limited) plan.
        skipped: Runs already complete in the folder, not run again.
        ok: Runs made now that finished (status ``ok``, ``saturated`` or ``chattering``).
        diverged: Runs made now that diverged (logged, status ``diverged``).
        failed: Runs made now that raised (recorded, status ``failed``).
        run_steps: Control steps simulated now.
        wall_s: Time of the invocation, s.
        parent_peak_rss_bytes: Peak resident memory of this process.
        worker_peak_rss_bytes: Largest peak resident memory a worker reported.
        counts: Runs in the whole dataset per ``(label, status)``.
        manifest: The manifest file.
        fits_made: Fits made on fault-free copies before the runs (:mod:`fdi.campaign.fits`).
        fits_cached: Fits read from the fit cache instead.
        fit_s: Time of the fits in this process before the runs, s (planning left out).
        runs_s: Time from the first batch handed out to the last result back, s.
        manifest_s: Time writing the manifest and the dataset card, s.
        worker_cpu_s: CPU time (user + system) the batches took in their workers, s.
    """

    root: Path
    planned: int = 0
    skipped: int = 0
    ok: int = 0
    diverged: int = 0
    failed: int = 0
    run_steps: int = 0
    wall_s: float = 0.0
    parent_peak_rss_bytes: int = 0
    worker_peak_rss_bytes: int = 0
    counts: dict[tuple[str, str], int] = field(default_factory=dict)
    diagnosis: dict[str, LabelDiagnosis] = field(default_factory=dict)
    manifest: Path | None = None
    fits_made: int = 0
    fits_cached: int = 0
    fit_s: float = 0.0
    runs_s: float = 0.0
    manifest_s: float = 0.0
    worker_cpu_s: float = 0.0

    @property
    def exit_code(self) -> int:
        """0 when no run failed, else 1 (diverged runs are data, not failures)."""
        return 1 if self.failed else 0

    def summary(self) -> str:
        """A table of runs per label and status, and the totals."""
        labels = sorted({k[0] for k in self.counts})
        statuses = [s for s in (*RUN_STATUSES, "failed") if any(k[1] == s for k in self.counts)]
        width = max([len("label"), *map(len, labels)])
        lines = [f"{'label':<{width}}  " + "  ".join(f"{s:>8}" for s in statuses) + "     total"]
        diag = bool(self.diagnosis)
        if diag:
            rows = self.diagnosis.values()
            cls_w = max(len("class_ok"), *(len(d.class_text) for d in rows))
            fa_w = max(len("false_alarms"), *(len(d.false_alarm_text) for d in rows))
            lines[0] += (
                f"   in time  detected  delay_s  {'class_ok':>{cls_w}}  {'false_alarms':>{fa_w}}"
            )
        for label in labels:
            cells = [self.counts.get((label, s), 0) for s in statuses]
            line = (
                f"{label:<{width}}  " + "  ".join(f"{c:>8}" for c in cells) + f"  {sum(cells):>8}"
            )
            if diag and label in self.diagnosis:
                d = self.diagnosis[label]
                line += (
                    f"  {_pct(d.in_time):>8}  {_pct(d.detected):>8}  {_num(d.delay_s):>7}"
                    f"  {d.class_text:>{cls_w}}"
                    f"  {d.false_alarm_text:>{fa_w}}"
                )
            lines.append(line)
        rate = self.run_steps / self.wall_s if self.wall_s > 0 else 0.0
        lines.append(
            f"this run: {self.ok + self.diverged + self.failed} runs made ({self.ok} ok, "
            f"{self.diverged} diverged, {self.failed} failed), {self.skipped} already complete, "
            f"{self.wall_s:.1f} s, {rate:,.0f} run-steps/s"
        )
        lines.append(f"dataset: {self.root} ({sum(self.counts.values())} runs)")
        return "\n".join(lines)


def _pct(x: float) -> str:
    return "n/a" if x != x else f"{100 * x:.0f} %"


def _num(x: float) -> str:
    return "n/a" if x != x else f"{x:.3f}"


def diagnosis_table(df: Any) -> dict[str, LabelDiagnosis]:
    """Per label, the diagnosis figures of its runs that did not fail (from the manifest).

    The faults' figures come from the first fault of each run (the manifest's
    ``metric_diagnosis_*`` columns); the false alarms from
    ``metric_false_alarms_count`` over ``metric_false_alarms_fault_free_s`` (the
    run's length when a manifest has no fault-free time).
    """
    if "metric_false_alarms_count" not in df.columns:
        return {}
    out = {}
    for label, g in df[df["status"] != "failed"].groupby("label"):
        col = functools.partial(_column, g)
        det, cls, in_time = (
            col(f"metric_diagnosis_{c}") for c in ("detected", "class_correct", "in_time")
        )
        faulty = bool(det.notna().any())
        found = det == 1.0  # all False for fault-free runs
        n_det = int(found.sum())
        if "metric_false_alarms_fault_free_s" in g.columns:
            free = col("metric_false_alarms_fault_free_s").fillna(0.0)
        else:
            free = col("duration_s")
        has_cls = "metric_diagnosis_class_correct" in g.columns
        out[str(label)] = LabelDiagnosis(
            runs=len(g),
            detected=float(det.mean()) if faulty else math.nan,
            delay_s=float(col("metric_diagnosis_delay")[found].mean()) if n_det else math.nan,
            n_detected=n_det,
            n_isolated=int(cls[found].notna().sum()),
            class_ok=float((cls[found] == 1.0).sum() / n_det) if n_det and has_cls else math.nan,
            false_alarms=int(g["metric_false_alarms_count"].fillna(0).astype("int64").sum()),
            fault_free_s=float(free.sum()),
            in_time=float(in_time.mean()) if faulty and in_time.notna().any() else math.nan,
        )
    return out


def _column(g: Any, name: str) -> Any:
    """Column ``name`` of the frame ``g`` as float64 (NaN where the manifest has none)."""
    import pandas as pd

    return g[name].astype("float64") if name in g.columns else pd.Series(math.nan, index=g.index)
