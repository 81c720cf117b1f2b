"""What ``fdi calibrate`` reports: each detector's threshold, predicted and held-out rates.

For every detector of a fitted :class:`~fdi.detect.calibration_set.CalibrationSet`:
the method that set its threshold, the threshold (the range over the channels
when they differ), the false-alarm rate the fit predicts per run-hour, and the
alarms counted on held-out fault-free runs (:func:`fdi.sim.fit.holdout_rates`)
with their exact 95 % Poisson interval (:func:`fdi.detect.rates.poisson_interval`).
Warnings say where the data cannot support the target: a tail fit that
extrapolates (and the fault-free time that would set the threshold from the
data), held-out time too short to check the target within a factor of 2 (and
the time that would), and a held-out count whose interval excludes the target.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Mapping
from typing import Any

from fdi.detect.calibration_set import CalibrationSet
from fdi.detect.rates import RateEstimate, hours_to_bound

__all__ = ["format_report", "report", "with_holdout"]

_SECONDS_PER_HOUR = 3600.0


def with_holdout(cal: CalibrationSet, rates: Mapping[str, RateEstimate]) -> CalibrationSet:
    """``cal`` with each detector's held-out count and hours recorded in its ``[data]``."""
    detectors = dict(cal.detectors)
    for name, r in rates.items():
        c = detectors[name]
        data = dataclasses.replace(c.data, holdout_alarms=r.alarms, holdout_hours=r.hours)
        detectors[name] = dataclasses.replace(c, data=data)
    return dataclasses.replace(cal, detectors=detectors)


def report(
    cal: CalibrationSet,
    rates: Mapping[str, RateEstimate],
    *,
    run_seconds: float,
) -> dict[str, Any]:
    """The report as plain values: ``target``, ``detectors`` (one row each) and ``warnings``.

    Args:
        cal: The fitted set.
        rates: Detector name -> its held-out count (empty: not checked).
        run_seconds: Length of one fault-free run after the observer warm-up, s
            (to say how many runs a needed time is).
    """
    rows: dict[str, Any] = {}
    warnings: list[str] = []
    target = math.nan
    for name, c in cal.detectors.items():
        target = c.target.false_alarms_per_hour
        levels = _levels(c)
        row: dict[str, Any] = {
            "method": c.method.value,
            "threshold": levels[0] if len(set(levels)) == 1 else levels,
            "predicted_per_hour": c.false_alarms_per_hour,
            "fit_hours": c.data.hours,
        }
        if c.data.extrapolation is not None:
            row["extrapolation_decades"] = max(c.data.extrapolation)
        if c.method.value == "tail" and c.data.hours_needed is not None:
            need = c.data.hours_needed
            warnings.append(
                f"{name}: {c.data.hours:.3g} h of fault-free data hold "
                f"{target * c.data.hours:.2g} alarms at the target of {target:g}/h; its "
                f"thresholds extrapolate a tail fit up to {max(c.data.extrapolation or (0.0,)):.1f}"
                f" decades below the data. Setting them from the data alone needs {need:.3g} h "
                f"(diagnosis.calibration_runs = {_runs(need, run_seconds)})"
            )
        r = rates.get(name)
        if r is not None:
            lo, hi = r.interval
            row["holdout"] = {
                "alarms": r.alarms,
                "hours": r.hours,
                "per_hour": r.rate,
                "interval_95": [lo, hi],
            }
            if lo > target or hi < target:
                side = "above" if lo > target else "below"
                warnings.append(
                    f"{name}: held-out rate {r.rate:.3g}/h is {side} the target of {target:g}/h "
                    f"(95 % interval [{lo:.3g}, {hi:.3g}])"
                )
        rows[name] = row
    if rates and math.isfinite(target):
        hours = next(iter(rates.values())).hours
        need = hours_to_bound(target)
        if hours < need:
            warnings.append(
                f"held-out: {hours:.3g} h of fault-free runs cannot check {target:g}/h within a "
                f"factor of 2; that needs {need:.3g} h "
                f"(diagnosis.holdout_runs = {_runs(need, run_seconds)})"
            )
    return {"target_per_hour": target, "detectors": rows, "warnings": warnings}


def format_report(table: Mapping[str, Any]) -> str:
    """The report as a text table, then its warnings (one line each)."""
    head = (
        f"{'detector':<10} {'method':<9} {'threshold':>15} {'predicted/h':>11} "
        f"{'held-out':>8} {'hours':>7} {'rate/h':>9} {'95 % interval/h':>19}"
    )
    lines = [f"target: {table['target_per_hour']:g} false alarms per hour", head]
    for name, row in table["detectors"].items():
        h = row["threshold"]
        shown = f"{h:.4g}" if not isinstance(h, list) else f"{min(h):.4g}-{max(h):.4g}"
        line = f"{name:<10} {row['method']:<9} {shown:>15} {row['predicted_per_hour']:>11.3g}"
        hold = row.get("holdout")
        if hold is not None:
            lo, hi = hold["interval_95"]
            line += (
                f" {hold['alarms']:>8d} {hold['hours']:>7.3g} {hold['per_hour']:>9.3g}"
                f" {f'[{lo:.3g}, {hi:.3g}]':>19}"
            )
        lines.append(line)
    lines += [f"warning: {w}" for w in table["warnings"]]
    return "\n".join(lines)


def _levels(c: Any) -> list[float]:
    """The threshold of each channel of a calibration (the χ² test's may come from ``p``)."""
    det = c.make_detector()
    det.reset(1, c.nv)
    return [float(x) for x in det.threshold]


def _runs(hours: float, run_seconds: float) -> int:
    return max(1, math.ceil(hours * _SECONDS_PER_HOUR / run_seconds))
