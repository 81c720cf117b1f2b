"""What a campaign invocation did: counts, timings, and its summary table."""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

__all__ = ["CampaignResult", "diagnosis_table"]


@dataclass
class CampaignResult:
    """What a campaign invocation did.

    Attributes:
        root: The dataset folder.
        planned: Runs in the (limited) plan.
        skipped: Runs already complete in the folder, not run again.
        ok: Runs made now that finished.
        diverged: Runs made now that diverged (logged, status ``diverged``).
        failed: Runs made now that raised (recorded, status ``failed``).
        run_steps: Control steps simulated now.
        wall_s: Time of the invocation, s.
        parent_peak_rss_bytes: Peak resident memory of this process.
        worker_peak_rss_bytes: Largest peak resident memory a worker reported.
        counts: Runs in the whole dataset per ``(label, status)``.
        manifest: The manifest file.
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
    diagnosis: dict[str, tuple[float, float, float]] = field(default_factory=dict)
    manifest: Path | None = None

    @property
    def exit_code(self) -> int:
        """0 when no run failed, else 1 (diverged runs are data, not failures)."""
        return 1 if self.failed else 0

    def summary(self) -> str:
        """A table of runs per label and status, and the totals."""
        labels = sorted({k[0] for k in self.counts})
        statuses = [s for s in ("ok", "diverged", "failed") if any(k[1] == s for k in self.counts)]
        width = max([len("label"), *map(len, labels)])
        lines = [f"{'label':<{width}}  " + "  ".join(f"{s:>8}" for s in statuses) + "     total"]
        diag = bool(self.diagnosis)
        if diag:
            lines[0] += "  detected  delay_s  class_ok"
        for label in labels:
            cells = [self.counts.get((label, s), 0) for s in statuses]
            line = (
                f"{label:<{width}}  " + "  ".join(f"{c:>8}" for c in cells) + f"  {sum(cells):>8}"
            )
            if diag and label in self.diagnosis:
                det, delay, ok = self.diagnosis[label]
                line += f"  {_pct(det):>8}  {_num(delay):>7}  {_pct(ok):>8}"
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
    return "-" if x != x else f"{100 * x:.0f} %"


def _num(x: float) -> str:
    return "-" if x != x else f"{x:.3f}"


def diagnosis_table(df: Any) -> dict[str, tuple[float, float, float]]:
    """Per faulty label: share detected, mean detection delay (s), share of correct classes."""
    cols = ("metric_diagnosis_detected", "metric_diagnosis_delay", "metric_diagnosis_class_correct")
    if not all(c in df.columns for c in cols):
        return {}
    out = {}
    faulty = df[(df["kind"] == "fault") & (df["status"] != "failed")]
    for label, g in faulty.groupby("label"):
        det = g[cols[0]].astype("float64")
        delay = g[cols[1]].astype("float64")
        ok = g[cols[2]].astype("float64")
        out[str(label)] = (float(det.mean()), float(delay.mean()), float(ok.mean()))
    return out
