"""Class isolation on motions the fitting never saw, at set fault sizes (prints JSON).

Runs the faulty runs of a robot's operation campaign
(``datasets/campaigns/<robot>-operation.toml``, fitted as ``benchmarks/operation.py``
fits it: model, Kalman intensity and thresholds on the campaign's ``fit`` scenario)
at one or more sizes per fault type instead of the campaign's size grid, and scores
each detected fault's first isolation (``run.metrics["diagnosis"]``):

- ``class``: the isolated class is the true one;
- ``grouped``: the true one or one the residuals cannot tell from it
  (:data:`fdi.analysis.confusion.NON_ISOLABLE_CLASSES`: actuator/external, external/model
  change), counted as one;
- ``joint``: the isolated joint is the fault's (faults on one joint only);
- ``low_confidence``: the isolation was reported as low confidence
  (:attr:`fdi.isolate.Isolation.low_confidence`; a low-confidence isolation keeps its
  best class, which the shares above score);
- ``confident_grouped``: the grouped share among the isolations not reported low
  confidence, and how many those are.

Per family and fault type and size, and pooled per type and size, with Wilson 95 %
intervals. ``--sizes mdf2`` (default) is twice the largest 95 % MDF over the arm2dof
families of ``docs/operation.md`` (commit 8075c37, robust options): actuator bias and
external step 1.23 % of effort (2 × 0.614), sensor bias 0.912 mrad (2 × 0.456), loss
of effectiveness 25.4 % (2 × 12.7), a tip collision 2.3 N (2 × 1.15); ``--sizes
target`` the issue's target sizes (3 % of effort, 1 mrad, 15 %, 15 N); ``both`` both.

``--onsets N`` onsets in the campaign's 2–8 s (3 by default), ``--repeats R`` runs per
grid point, ``--families`` only the named ones; the payload family keeps its 20 runs
(``--payload-runs``).
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import platform
import sys
import tempfile
import time
from collections import defaultdict
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from operation import CHUNK, DISPLAY, _commit, _r, fitted, operation_spec

import fdi
from fdi._config import read_toml
from fdi.analysis.confusion import NON_ISOLABLE_CLASSES, same_group
from fdi.analysis.intervals import wilson_interval
from fdi.campaign import make_plan
from fdi.campaign.grid import NominalSpec

#: Sizes per fault type in the campaign's units (fraction of effort, rad, fraction, N).
SIZES = {
    "mdf2": {
        "actuator_bias": 0.0123,
        "external_step": 0.0123,
        "sensor_bias": 0.000912,
        "loss_of_effectiveness": 0.254,
        "collision": 2.3,
    },
    "target": {
        "actuator_bias": 0.03,
        "external_step": 0.03,
        "sensor_bias": 0.001,
        "loss_of_effectiveness": 0.15,
        "collision": 15.0,
    },
}


def isolation_spec(
    robot: str,
    sizes: dict[str, list[float]],
    onsets: int,
    repeats: int,
    only: Sequence[str] | None,
    diagnosis: dict[str, Any] | None,
    payload_runs: int,
) -> Any:
    """The operation campaign with no fault-free runs and the faults at ``sizes`` only."""
    spec = operation_spec(robot, 1.0, None, False, only, diagnosis)
    grid = spec.faults
    if grid is None:
        raise SystemExit(f"{spec.source}: has no fault grid")
    by_type = {
        t: {"unit": "natural" if t not in ("actuator_bias", "external_step") else "fraction",
            "sizes": list(v)}
        for t, v in sizes.items()
    }  # fmt: skip
    first = next(iter(sizes.values()))
    grid = dataclasses.replace(
        grid,
        types=tuple(sizes),
        sizes=tuple(first),
        by_type=by_type,
        onsets=onsets,
        repeats=repeats,
    )
    families = {}
    for name, fam in (spec.families or {}).items():
        faults = fam.faults
        if faults is not None:  # the payload family: its own faults
            faults = dataclasses.replace(faults, repeats=payload_runs)
        families[name] = dataclasses.replace(fam, nominal=NominalSpec(runs=0), faults=faults)
    return dataclasses.replace(spec, nominal=NominalSpec(runs=0), faults=grid, families=families)


def rows_of(fits: Any) -> list[dict[str, Any]]:
    """One row per faulty run: family, type, joint, size and its first isolation's scores."""
    runs = list(fits.plan.runs)
    out = []
    for k in range(0, len(runs), CHUNK):
        part = runs[k : k + CHUNK]
        sims = fdi.simulate(
            [r.scenario for r in part],
            batch_size=CHUNK,
            fitted=[fits.fitted[r.run_id] for r in part],
        )
        for planned, run in zip(part, sims, strict=True):
            f = planned.facts["fault"]
            (e,) = run.metrics["diagnosis"]
            iso = next((x for x in run.events if x.kind == "isolation"), None)
            out.append(
                dict(
                    family=planned.facts.get("family"),
                    type=f["type"],
                    fault_class=f["class"],
                    joint=e["joint"],
                    size=float(f["size_level"] if f["size_level"] is not None else f["size"]),
                    detected=bool(e["detected"]),
                    isolated_class=e["isolated_class"],
                    isolated_joint=e["isolated_joint"],
                    confidence=e["confidence"],
                    low_confidence=bool(e.get("low_confidence") or False),
                    margin=e.get("margin"),
                    joint_correct=e["joint_correct"],
                    explanation=None if iso is None else iso.message,
                )
            )
    return out


def _share(k: int, n: int) -> dict[str, Any]:
    lo, hi = wilson_interval(k, n) if n else (None, None)
    return {"k": k, "n": n, "share": _r(k / n) if n else None, "share_95": [_r(lo), _r(hi)]}


def score(rows: Sequence[dict[str, Any]]) -> dict[str, Any]:
    """The isolation shares of the detected faults among ``rows``."""
    found = [r for r in rows if r["detected"]]
    cls = sum(r["isolated_class"] == r["fault_class"] for r in found)
    grp = [same_group(r["fault_class"], r["isolated_class"]) for r in found]
    jointed = [r for r in found if r["joint"] != "none"]
    joint = sum(bool(r["joint_correct"]) for r in jointed)
    low = [r["low_confidence"] for r in found]
    sure = [g for g, lc in zip(grp, low, strict=True) if not lc]
    confusion: dict[str, int] = defaultdict(int)
    for r in found:
        confusion[str(r["isolated_class"])] += 1
    return {
        "runs": len(rows),
        "detected": len(found),
        "class": _share(cls, len(found)),
        "grouped": _share(sum(grp), len(found)),
        "joint": _share(joint, len(jointed)),
        "low_confidence": _share(sum(low), len(found)),
        "confident_grouped": _share(sum(sure), len(sure)),
        "isolated_as": dict(sorted(confusion.items())),
        "median_confidence": _r(_median([r["confidence"] for r in found if r["confidence"]])),
    }


def _median(x: list[float]) -> float | None:
    if not x:
        return None
    s = sorted(x)
    n = len(s)
    return s[n // 2] if n % 2 else 0.5 * (s[n // 2 - 1] + s[n // 2])


def report(rows: Sequence[dict[str, Any]]) -> dict[str, Any]:
    """Scores per family × type × size, and per type × size pooled over the families."""
    by: dict[tuple[str, str, float], list[dict[str, Any]]] = defaultdict(list)
    pooled: dict[tuple[str, float], list[dict[str, Any]]] = defaultdict(list)
    for r in rows:
        by[(r["family"], r["type"], r["size"])].append(r)
        pooled[(r["type"], r["size"])].append(r)

    def label(kind: str, size: float) -> str:
        unit, factor = DISPLAY[kind]
        return f"{kind} {_r(factor * size)} {unit}"

    fams: dict[str, dict[str, Any]] = defaultdict(dict)
    for (fam, kind, size), grp in by.items():
        fams[fam][label(kind, size)] = score(grp)
    wrong = [
        {
            k: r[k]
            for k in ("family", "type", "joint", "size", "isolated_class", "margin", "explanation")
        }
        for r in rows
        if r["detected"] and not same_group(r["fault_class"], r["isolated_class"])
    ]
    return {
        "pooled": {label(k, s): score(g) for (k, s), g in sorted(pooled.items())},
        "all": score(rows),
        "families": dict(fams),
        "wrong": wrong,
        "rows": [{k: v for k, v in r.items() if k != "explanation"} for r in rows],
    }


def run(args: argparse.Namespace) -> dict[str, Any]:
    """Fit, simulate and score; the JSON report."""
    t0 = time.perf_counter()
    commit = _commit()
    names = ("mdf2", "target") if args.sizes == "both" else (args.sizes,)
    sizes = {t: [SIZES[n][t] for n in names] for t in SIZES[names[0]]}
    extra = read_toml(args.diagnosis).get("diagnosis") or {} if args.diagnosis else None
    spec = isolation_spec(
        args.robot, sizes, args.onsets, args.repeats, args.families, extra, args.payload_runs
    )
    with tempfile.TemporaryDirectory() as tmp:
        fits = fitted(make_plan(spec), Path(tmp))
        rows = rows_of(fits)
    return {
        "benchmark": "isolation",
        "commit": commit,
        "command": " ".join(["python", *sys.argv]),
        "python": platform.python_version(),
        "robot": args.robot,
        "campaign": spec.name,
        "sizes": args.sizes,
        "onsets": args.onsets,
        "repeats": args.repeats,
        "non_isolable": [sorted(p) for p in NON_ISOLABLE_CLASSES],
        **report(rows),
        "wall_s": round(time.perf_counter() - t0, 1),
    }


def main(argv: Sequence[str] | None = None) -> None:
    """Run the benchmark and print the JSON."""
    doc = __doc__ or ""
    parser = argparse.ArgumentParser(description=doc.splitlines()[0])
    parser.add_argument("--robot", default="arm2dof", choices=["arm2dof", "ur5"])
    parser.add_argument("--sizes", default="mdf2", choices=["mdf2", "target", "both"])
    parser.add_argument("--onsets", type=int, default=3)
    parser.add_argument("--repeats", type=int, default=1)
    parser.add_argument("--payload-runs", type=int, default=20)
    parser.add_argument("--families", nargs="+", default=None)
    parser.add_argument("--diagnosis", type=Path, default=None)
    parser.add_argument("--out", type=Path, default=None, help="also write the JSON here")
    args = parser.parse_args(argv)
    rep = run(args)
    text = json.dumps(rep, indent=1)
    print(text)
    if args.out is not None:
        args.out.write_text(text + "\n", encoding="utf-8")


if __name__ == "__main__":
    main()
