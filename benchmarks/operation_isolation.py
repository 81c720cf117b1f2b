"""Class isolation scores of the operation benchmark (``benchmarks/operation.py``).

Pure functions of the benchmark's fault frame (:func:`operation.fault_frame`: one row
per faulty run, with ``detected_at_all``, ``class_ok`` and the isolation's
``isolated_class``, ``confidence``, ``margin`` and ``low_confidence``). Every share is of
the *detected* faults (detected at any time while the fault is active), the classes the
residuals cannot tell apart (:data:`fdi.analysis.confusion.NON_ISOLABLE_CLASSES`) counted
as one group, with its Wilson 95 % interval (:func:`fdi.analysis.intervals.wilson_interval`).

A low-confidence isolation (:attr:`fdi.isolate.Isolation.low_confidence`: the margin of
its best class over the rivals below ``IsolatorConfig.min_margin``) keeps its best class,
which ``grouped`` scores; it is counted apart (``low_confidence``, and how many of those
were right), and ``confident_grouped`` is the grouped share among the decisions that were
not low confidence.

**At twice the MDF** (:func:`twice_mdf_mask`), the rule the isolation target is stated
in: per fault type and joint (a tool collision: per type), ``s95`` is the 95 % MDF of the
same runs' detection curve within the deadline (:func:`fdi.analysis.intervals.size_at`,
the toolkit's one MDF definition); a run counts when its size is at or above ``2 · s95``.
An MDF below the grid (``≤``, ``s95`` the smallest size) counts the sizes at or above
twice the smallest; a type and joint whose curve never reaches 95 % (``—``) and the
unsized payload count at no size.
"""

from __future__ import annotations

import math
from collections import defaultdict
from collections.abc import Iterable
from typing import Any

import numpy as np
import pandas as pd

from fdi.analysis.intervals import size_at, wilson_interval

#: Multiple of the 95 % MDF from which a size counts in the target's isolation score.
TWICE = 2.0
#: The MDF's level (detected within the deadline).
LEVEL = 0.95
#: Fault types without a size grid (never counted at twice the MDF).
UNSIZED = ("payload",)
#: Relative tolerance of ``size >= 2 · s95`` (a grid size equal to twice the MDF counts).
_RTOL = 1e-9


def share(k: int, n: int) -> dict[str, Any]:
    """``k`` of ``n`` with the share and its Wilson 95 % interval (``None`` when ``n = 0``)."""
    if n == 0:
        return {"k": int(k), "n": 0, "share": None, "share_95": [None, None]}
    lo, hi = wilson_interval(k, n)
    return {"k": int(k), "n": int(n), "share": _r(k / n), "share_95": [_r(lo), _r(hi)]}


def mdf_95(faults: pd.DataFrame) -> pd.Series:
    """Each row's 95 % MDF in the campaign's units (NaN: never reached, or unsized).

    Per ``type`` and ``joint``, over the rows' ``detected`` (within the deadline) at
    each ``size``: :func:`~fdi.analysis.intervals.size_at` at 95 %.
    """
    out = pd.Series(np.nan, index=faults.index, dtype=float)
    sized = faults.loc[~faults["type"].isin(UNSIZED)]
    for _, grp in sized.groupby(["type", "joint"], sort=False):
        curve = grp.groupby("size")["detected"].mean().sort_index()
        x, _ = size_at(curve.index.to_numpy(dtype=float), curve.to_numpy(dtype=float), LEVEL)
        if x is not None:
            out.loc[grp.index] = x
    return out


def twice_mdf_mask(faults: pd.DataFrame, factor: float = TWICE) -> pd.Series:
    """Whether each run's size is at or above ``factor`` times its type's and joint's MDF."""
    s95 = mdf_95(faults)
    return (faults["size"] >= factor * s95 * (1.0 - _RTOL)) & s95.notna()


def first_size_mask(faults: pd.DataFrame, factor: float = TWICE) -> pd.Series:
    """The runs of :func:`twice_mdf_mask` at its smallest size per type and joint.

    The grid size nearest above ``factor`` times the MDF: the hardest of the sizes the
    rule keeps (every larger fault stands out more).
    """
    keep = twice_mdf_mask(faults, factor)
    first = faults.loc[keep].groupby(["type", "joint"], sort=False)["size"].transform("min")
    out = pd.Series(False, index=faults.index)
    out.loc[first.index] = faults.loc[first.index, "size"] == first
    return out


def scores(faults: pd.DataFrame) -> dict[str, Any]:
    """The isolation shares of the detected faults among ``faults``.

    ``runs``: the faulty runs; ``detected``: those detected at all; ``grouped``: isolated
    in their group (best class, low confidence or not); ``low_confidence``: decisions
    reported low confidence, ``low_confidence_right`` of them in their group;
    ``confident_grouped``: the grouped share of the others; ``joint``: the isolated joint
    is the fault's (faults on one joint); ``isolated_as``: true class → isolated class
    (``none``: detected, but the isolator named no class, nothing in its window standing
    out: wrong in ``grouped``; :func:`not_isolated`) → count.
    """
    found = faults.loc[faults["detected_at_all"].astype(bool)]
    ok = found["class_ok"].astype(bool)
    low = found["low_confidence"].astype(bool)
    jointed = found.loc[found["joint_ok"].notna()]
    table: dict[str, dict[str, int]] = defaultdict(lambda: defaultdict(int))
    for true, iso in zip(found["fault_class"], found["isolated_class"], strict=True):
        table[str(true)][str(iso) if isinstance(iso, str) else "none"] += 1
    return {
        "runs": len(faults),
        "detected": len(found),
        "grouped": share(int(ok.sum()), len(found)),
        "low_confidence": int(low.sum()),
        "low_confidence_right": int((ok & low).sum()),
        "confident_grouped": share(int((ok & ~low).sum()), int((~low).sum())),
        "joint": share(int(jointed["joint_ok"].astype(bool).sum()), len(jointed)),
        "isolated_as": {t: dict(sorted(v.items())) for t, v in sorted(table.items())},
    }


def not_isolated(entry: dict[str, Any]) -> int:
    """How many detected faults of a :func:`scores` entry were named no class."""
    return sum(row.get("none", 0) for row in entry["isolated_as"].values())


def isolation_table(faults: pd.DataFrame) -> dict[str, Any]:
    """A family's isolation: over every detected size, and at twice the MDF per type.

    The top-level ``n_detected`` and ``class_accuracy`` are those over every detected
    size (as reports have always held them); ``class_accuracy_95`` its Wilson interval;
    ``all_sizes`` the :func:`scores` of every run; ``at_twice_mdf_95`` those of the runs
    :func:`twice_mdf_mask` keeps, with ``by_type`` per fault type; ``at_first_size``
    those at the smallest of those sizes per type and joint (:func:`first_size_mask`),
    with ``by_type``; ``misses`` each
    detected run isolated outside its group or low confidence (:func:`misses`).
    """
    every = scores(faults)
    at = faults.loc[twice_mdf_mask(faults)] if len(faults) else faults
    first = faults.loc[first_size_mask(faults)] if len(faults) else faults
    grouped = every["grouped"]
    return {
        "n_detected": every["detected"],
        "class_accuracy": grouped["share"],
        "class_accuracy_95": grouped["share_95"],
        "all_sizes": every,
        "at_twice_mdf_95": {
            "rule": f"size >= {TWICE:g} x the type's and joint's {round(LEVEL * 100)} % MDF",
            **scores(at),
            "by_type": {t: scores(g) for t, g in at.groupby("type", sort=True)},
        },
        "at_first_size": {
            "rule": "the smallest grid size of the rule above, per type and joint",
            **scores(first),
            "by_type": {t: scores(g) for t, g in first.groupby("type", sort=True)},
        },
        "misses": misses(faults),
    }


def misses(faults: pd.DataFrame) -> list[dict[str, Any]]:
    """Each detected run isolated outside its group, or reported low confidence.

    Per run: ``run``, ``type``, ``joint``, ``size`` (campaign units), ``mdf_95`` of its
    type and joint and ``x_mdf`` (size / MDF; ``None`` when it has none), the true and
    isolated class and joint, ``confidence``, ``margin``, ``low_confidence``, ``delay``
    (s) and ``class_ok``.
    """
    if faults.empty:
        return []
    s95 = mdf_95(faults)
    out = []
    pick = faults["detected_at_all"] & (
        ~faults["class_ok"].fillna(False).astype(bool) | faults["low_confidence"].astype(bool)
    )
    for i, r in faults.loc[pick].iterrows():
        m = float(s95.loc[i])
        out.append(
            {
                "run": r["run"],
                "type": r["type"],
                "joint": None if r["joint"] in (0, None) else _name(r["joint"]),
                "size": _r(r["size"]),
                "mdf_95": None if math.isnan(m) else _r(m),
                "x_mdf": None if math.isnan(m) else _r(r["size"] / m, 3),
                "fault_class": r["fault_class"],
                "isolated_class": _text(r["isolated_class"]),
                "isolated_joint": _text(r["isolated_joint"]),
                "confidence": _r(r["confidence"], 3),
                "margin": _r(r["margin"], 3),
                "low_confidence": bool(r["low_confidence"]),
                "delay": _r(r["delay"]),
                "class_ok": bool(r["class_ok"]),
            }
        )
    return out


def pooled(families: Iterable[dict[str, Any]]) -> dict[str, Any]:
    """The families' isolation counts summed: over every size and at twice the MDF.

    ``families``: the ``isolation`` entries of the families' reports; entries without
    the counts (reports of an older benchmark) are left out. Per part: ``grouped`` and
    ``confident_grouped`` re-pooled with their Wilson intervals, ``low_confidence``
    (and right) summed; at twice the MDF also ``by_type``.
    """
    have = [f for f in families if "all_sizes" in f]
    out: dict[str, Any] = {"families": len(have)}
    if not have:
        return out
    out["all_sizes"] = _summed([f["all_sizes"] for f in have])
    for part in ("at_twice_mdf_95", "at_first_size"):
        parts = [f[part] for f in have if part in f]
        if len(parts) < len(have):
            continue  # a family of an older report without it
        out[part] = _summed(parts)
        types = sorted({t for p in parts for t in p["by_type"]})
        out[part]["by_type"] = {
            t: _summed([p["by_type"][t] for p in parts if t in p["by_type"]]) for t in types
        }
    return out


def _summed(parts: list[dict[str, Any]]) -> dict[str, Any]:
    def k(key: str) -> tuple[int, int]:
        return sum(p[key]["k"] for p in parts), sum(p[key]["n"] for p in parts)

    table: dict[str, dict[str, int]] = defaultdict(lambda: defaultdict(int))
    for p in parts:
        for true, row in p["isolated_as"].items():
            for iso, n in row.items():
                table[true][iso] += n

    return {
        "runs": sum(p["runs"] for p in parts),
        "detected": sum(p["detected"] for p in parts),
        "grouped": share(*k("grouped")),
        "low_confidence": sum(p["low_confidence"] for p in parts),
        "low_confidence_right": sum(p["low_confidence_right"] for p in parts),
        "confident_grouped": share(*k("confident_grouped")),
        "joint": share(*k("joint")),
        "isolated_as": {t: dict(sorted(v.items())) for t, v in sorted(table.items())},
    }


def cell(entry: dict[str, Any] | None) -> str:
    """A grouped share as shown: ``0.95 [0.84, 0.99] (38 of 40; 2 low; 1 not isolated)``.

    ``—`` without detected runs.
    """
    if not entry or not entry["grouped"]["n"]:
        return "—"
    g = entry["grouped"]
    lo, hi = g["share_95"]
    low = f"; {entry['low_confidence']} low" if entry["low_confidence"] else ""
    none = not_isolated(entry)
    low += f"; {none} not isolated" if none else ""
    return f"{g['share']:.2f} [{lo:.2f}, {hi:.2f}] ({g['k']} of {g['n']}{low})"


def _name(x: Any) -> str | int:
    """A joint as the report holds it: its URDF name, or a 1-based index (hand-made rows)."""
    return x if isinstance(x, str) else int(x)


def _text(x: Any) -> str | None:
    """A name of the frame, ``None`` for a missing one (pandas holds ``None`` as NaN)."""
    return x if isinstance(x, str) else None


def _r(x: Any, nd: int = 4) -> float | None:
    if x is None:
        return None
    x = float(x)
    return None if not math.isfinite(x) else float(f"{x:.{nd}g}")


def isolation_markdown(rep: dict[str, Any]) -> list[str]:
    """The isolation section of a report: per family and pooled, and the misses at 2× MDF.

    Empty for a report without the counts (an older benchmark's). The pooled row is
    :func:`pooled` of the families shown.
    """
    fams = {n: f["isolation"] for n, f in rep["families"].items() if "all_sizes" in f["isolation"]}
    if not fams:
        return []
    pool = pooled(fams.values())  # re-pooled: the report's own may predate a key
    out = [
        "Class isolation of the detected faults, actuator/external and external/model change "
        "as one group [Wilson 95 %] (k of n; low: reported low confidence, its best class "
        "scored; not isolated: no class named, counted wrong): over every detected size, and "
        "at the sizes at or above twice the type's and joint's 95 % MDF of the family (the "
        "payload has no size grid and counts in the first only); confident: the decisions not "
        "low confidence:",
        "",
        "| family | every detected size | at ≥ 2× MDF₉₅ | at ≥ 2× MDF₉₅, confident | "
        "joint at ≥ 2× MDF₉₅ | at the first size ≥ 2× MDF₉₅ |",
        "|---|---|---|---|---|---|",
    ]
    rows = [*fams.items(), ("**pooled**", pool)]
    for name, iso in rows:
        at = iso["at_twice_mdf_95"]
        out.append(
            f"| {name} | {cell(iso['all_sizes'])} | {cell(at)} | "
            f"{_plain(at['confident_grouped'])} | {_plain(at['joint'])} | "
            f"{cell(iso.get('at_first_size'))} |"
        )
    by_type = pool["at_twice_mdf_95"].get("by_type") or {}
    if by_type:
        out += [
            "",
            "Pooled at ≥ 2× MDF₉₅, per fault type:",
            "",
            "| fault type | runs | detected | class isolation [95 %] | joint [95 %] | "
            "at the first size ≥ 2× MDF₉₅ |",
            "|---|---|---|---|---|---|",
        ]
        firsts = (pool.get("at_first_size") or {}).get("by_type") or {}
        for t, e in by_type.items():
            out.append(
                f"| {t} | {e['runs']} | {e['detected']} | {cell(e)} | {_plain(e['joint'])} | "
                f"{cell(firsts.get(t))} |"
            )
    wrong = [
        (n, m)
        for n, iso in fams.items()
        for m in iso.get("misses", ())
        if m["x_mdf"] is not None and m["x_mdf"] >= TWICE * (1.0 - _RTOL)
    ]
    out += ["", _misses_line(wrong), ""]
    return out


def _misses_line(wrong: list[tuple[str, dict[str, Any]]]) -> str:
    if not wrong:
        return "At ≥ 2× MDF₉₅ no detected fault was isolated outside its group or low confidence."
    parts = []
    for fam, m in wrong:
        where = f" {m['joint']}" if m["joint"] else ""
        how = "low confidence, " if m["low_confidence"] else ""
        verdict = "" if m["class_ok"] else "wrong: "
        parts.append(
            f"{fam} {m['type']}{where} at {m['x_mdf']:.3g}× MDF → {verdict}{how}"
            f"{m['isolated_class'] or 'not isolated'}"
            + ("" if m["margin"] is None else f" (margin {m['margin']:.2f})")
        )
    return "At ≥ 2× MDF₉₅, isolated outside its group or low confidence: " + "; ".join(parts) + "."


def _plain(s: dict[str, Any]) -> str:
    """``k of n [lo, hi]`` without the low-confidence count; ``—`` when ``n = 0``."""
    if not s["n"]:
        return "—"
    lo, hi = s["share_95"]
    return f"{s['share']:.2f} [{lo:.2f}, {hi:.2f}] ({s['k']} of {s['n']})"
