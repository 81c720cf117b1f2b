"""The dataset report as one self-contained HTML file.

The figures are embedded as base64 PNG (``<img src="data:image/png;base64,...">``)
and the style is inline: the file needs no network, no script and no other file
to read in a browser (the CSV and SVG files beside it are linked by relative
name).
"""

from __future__ import annotations

import base64
import html
import math
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

if TYPE_CHECKING:
    import pandas as pd

from fdi._output import write_text

__all__ = ["render", "write_html"]

_CSS = """
body { font-family: system-ui, sans-serif; max-width: 1200px; margin: 1.5em auto;
       padding: 0 1em; color: #222; line-height: 1.4; }
h1 { font-size: 1.5em; } h2 { font-size: 1.2em; margin-top: 1.8em;
     border-bottom: 1px solid #ccc; }
table { border-collapse: collapse; font-size: 0.85em; margin: 0.6em 0; }
th, td { border: 1px solid #ccc; padding: 2px 7px; text-align: right; }
th { background: #f2f2f2; } td.l, th.l { text-align: left; }
img { max-width: 100%; height: auto; border: 1px solid #eee; }
.note { background: #fff6d6; border-left: 4px solid #e0b000; padding: 0.4em 0.8em; }
.small { font-size: 0.85em; color: #555; }
"""

#: Section per figure: its title, what it shows, and the table listed under it.
_SECTIONS = {
    "false_alarms": ("False alarms", "false alarms per hour of the fault-free runs at the "
                     "calibrated thresholds, exact Poisson 95 % interval", "false_alarms"),
    "detection": ("Detection probability", "faults detected within the detection deadline "
                  "against their size, Wilson 95 % interval (crosses: detected at all while "
                  "active)", "detection"),
    "delay_cdf": ("Detection delay", "share of the faults detected within a delay (a curve "
                  "ending below 1: some faults were missed)", "delays"),
    "roc": ("ROC", "detection probability against false alarms per hour over the threshold "
            "factors", "auroc"),
    "mdf": ("Minimum detectable fault", "size from which detection within the deadline stays "
            "at or above 50 % and 95 %, interpolated in log size (≤: already reached at the "
            "smallest size tested; —: never reached)", "mdf"),
    "confusion": ("Isolation", "true against isolated class and joint", "confusion_class"),
}  # fmt: skip


#: The report's marker file: written last, after its tables and figures, and removed
#: first when the report is written again, so that it never describes another generation.
INDEX = "index.html"


def write_html(
    summary: dict[str, Any],
    tables: dict[str, pd.DataFrame],
    figures: dict[str, tuple[Path, Path]],
    out: Path,
) -> Path:
    """Write ``out/index.html`` (whole or not at all: the report's marker, written last)."""
    return write_text(out / INDEX, render(summary, tables, figures))


def render(
    summary: dict[str, Any], tables: dict[str, pd.DataFrame], figures: dict[str, tuple[Path, Path]]
) -> str:
    """The report's HTML text."""
    parts = [
        "<!DOCTYPE html>",
        '<html lang="en"><head><meta charset="utf-8">',
        f"<title>Report: {_e(summary['source'])}</title>",
        f"<style>{_CSS}</style></head><body>",
        f"<h1>Diagnosis report: {_e(summary['source'])}</h1>",
        f"<p>{_counts(summary)}</p>",
    ]
    camp = summary.get("campaign")
    if camp and not camp["complete"]:
        parts.append(
            f'<p class="note">Incomplete campaign: {camp["reported_runs"]} of '
            f"{camp['planned_runs']} planned runs have a log; the figures are of these only.</p>"
        )
    if summary.get("left_out"):
        parts.append(
            f'<p class="note">Left out: {len(summary["left_out"])} run log(s) in runs/ that '
            f"are not this campaign's: {_e(', '.join(summary['left_out']))}.</p>"
        )
    for text in summary["not_computed"]:
        parts.append(f'<p class="note">Not computed: {_e(text)}.</p>')
    if summary["per_detector"]:  # some run has fault labels
        parts += ["<h2>Headline, per detector (calibrated thresholds)</h2>", _headline(summary)]
        parts.append(
            f'<p class="small">AUROC: {_e(summary["auroc_definition"])}. Detections and false '
            "alarms are scored as in <code>fdi.analysis.scoring</code>: an alarm while a fault "
            "is active detects it, one in its settling margin is late, any other is false. "
            "<code>decision</code> scores what the runs decide: the primary detector and the "
            "validity check. Blind time: time in alarm after a fault's isolation (a permanent "
            "fault: after its onset), when nothing else could be detected.</p>"
        )
    if summary.get("unlabelled"):
        parts.append(_unlabelled(summary, tables, figures))
    for name, (title, what, table) in _SECTIONS.items():
        if name not in figures and not len(tables.get(table, [])):
            continue
        parts.append(f"<h2>{_e(title)}</h2><p>{_e(what)}.</p>")
        if name in figures:
            png, svg = figures[name]
            data = base64.b64encode(png.read_bytes()).decode("ascii")
            parts.append(f'<img alt="{_e(title)}" src="data:image/png;base64,{data}">')
            parts.append(
                f'<p class="small">Also as <a href="{_e(svg.name)}">{_e(svg.name)}</a>; '
                f'table <a href="{table}.csv">{table}.csv</a>.</p>'
            )
        if len(tables.get(table, [])):
            parts.append(_table(tables[table]))
        if name == "confusion" and len(tables["confusion_joint"]):
            parts.append(_table(tables["confusion_joint"]))
    parts.append("</body></html>")
    return "\n".join(parts) + "\n"


def _unlabelled(
    s: dict[str, Any], tables: dict[str, pd.DataFrame], figures: dict[str, tuple[Path, Path]]
) -> str:
    """The section of the runs without fault labels: listed, their alarms, their figures."""
    parts = [
        "<h2>Runs without fault labels</h2>",
        "<p>These runs (e.g. a diagnosed recording) carry no ground truth: which of their "
        "alarms are faults and which are false is unknown, so they are not scored ("
        + _e(", ".join(s["not_scored_without_labels"]))
        + ' need the labels). Their alarms are counted below (<a href="alarms.csv">'
        "alarms.csv</a>; joint <code>none</code>: all joints or no single joint).</p>",
    ]
    rows = []
    for r in s["unlabelled"]:
        until = r.get("nominal_until_s")
        if until is not None:
            nominal = (
                f"[0, {until:g} s) declared fault-free and calibrated on: alarms there are "
                "in-sample (calibration data), so no held-out false-alarm rate is claimed"
            )
        else:
            nominal = f"thresholds from {r.get('nominal') or 'n/a'}"
        rows.append(
            [_e(r["run"]), _e(r["log"]), f"{r['duration_s']:.4g}", str(r["detections"]),
             str(r["isolations"]), f"{r['watched_from_s']:.4g}", _e(nominal)]
        )  # fmt: skip
    head = ["run", "log", "duration (s)", "detections", "isolations", "watched from (s)",
            "fault-free part"]  # fmt: skip
    parts += [_rows(head, rows), _table(tables["alarms"].drop(columns=["log"]))]
    for name, (png, svg) in figures.items():
        if not name.startswith("diagnosis_"):
            continue
        data = base64.b64encode(png.read_bytes()).decode("ascii")
        parts.append(f'<img alt="diagnosis figure" src="data:image/png;base64,{data}">')
        parts.append(
            '<p class="small">Residuals against the thresholds, the Kalman estimate, the NIS '
            f'and the events (no fault windows: none are known). Also as <a href="{_e(svg.name)}">'
            f"{_e(svg.name)}</a>.</p>"
        )
    if len(s["unlabelled"]) > sum(n.startswith("diagnosis_") for n in figures):
        parts.append('<p class="small">Figures of the first runs only.</p>')
    return "\n".join(parts)


def _counts(s: dict[str, Any]) -> str:
    unl = s.get("unlabelled_runs", 0)
    return _e(
        f"{s['runs']} runs: {s['faulty_runs']} with faults ({s['faults']} faults), "
        f"{s['fault_free_runs']} fault-free ({s['fault_free_hours']:.3g} h)"
        + (f", {unl} without fault labels (not scored)" if unl else "")
        + "; detectors "
        f"{', '.join(s['detectors'])}"
        + (f" (primary {s['primary_detector']})" if s["primary_detector"] else "")
        + f"; threshold factors {', '.join(f'{f:g}' for f in s['factors'])}."
    )


def _headline(s: dict[str, Any]) -> str:
    deadline = s.get("deadline_s")
    within = "P(detect)" if deadline is None else f"P(detect ≤ {1e3 * deadline:.0f} ms)"
    head = ["detector", "faults", f"{within} [95 %]", "detected at all", "median delay (ms)",
            "p90 delay (ms)", "false alarms", "false alarms/h [95 %]", "blind time (s)",
            "mean AUROC"]  # fmt: skip
    rows = []
    for det, d in s["per_detector"].items():
        rows.append(
            [
                det,
                _n(d.get("faults")),
                _ci(d.get("detection_probability"), d.get("detection_lower"),
                    d.get("detection_upper"), "{:.2f}"),
                _f(d.get("detection_any"), "{:.2f}"),
                _ms(d.get("median_delay_s")),
                _ms(d.get("p90_delay_s")),
                _n(d.get("false_alarms")),
                _ci(d.get("false_alarms_per_hour"), d.get("false_alarms_lower"),
                    d.get("false_alarms_upper"), "{:.3g}"),
                _f(d.get("blind_s"), "{:.3g}"),
                _f(d.get("auroc_mean"), "{:.3f}"),
            ]
        )  # fmt: skip
    return _rows(head, rows)


def _table(df: pd.DataFrame, limit: int = 200) -> str:
    shown = df.head(limit)
    rows = [[_cell(v) for v in r] for r in shown.itertuples(index=False)]
    more = f'<p class="small">First {limit} of {len(df)} rows.</p>' if len(df) > limit else ""
    return _rows([str(c) for c in df.columns], rows) + more


def _rows(head: list[str], rows: list[list[str]]) -> str:
    th = "".join(f"<th{' class=l' if i == 0 else ''}>{_e(h)}</th>" for i, h in enumerate(head))
    body = "".join(
        "<tr>" + "".join(f'<td{" class=l" if i == 0 else ""}>{c}</td>' for i, c in enumerate(r))
        + "</tr>"
        for r in rows
    )  # fmt: skip
    return f"<table><tr>{th}</tr>{body}</table>"


def _cell(v: Any) -> str:
    if isinstance(v, bool | np.bool_):
        return "yes" if v else ""
    if isinstance(v, float | np.floating):
        return _f(float(v), "{:.4g}")
    return _e(str(v))


def _f(v: Any, fmt: str) -> str:
    if v is None or (isinstance(v, float) and not math.isfinite(v)):
        return "n/a" if v is None or math.isnan(v) else _e(str(v))
    return fmt.format(v)


def _n(v: Any) -> str:
    return "n/a" if v is None else str(v)


def _ms(v: Any) -> str:
    return "n/a" if v is None else f"{1e3 * v:.1f}"


def _ci(v: Any, lo: Any, hi: Any, fmt: str) -> str:
    if v is None:
        return "n/a"
    return f"{fmt.format(v)} [{_f(lo, fmt)}, {_f(hi, fmt)}]"


def _e(text: Any) -> str:
    return html.escape(str(text), quote=True)
