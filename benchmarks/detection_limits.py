"""What limits detection within the deadline on unseen motions, per fault (prints JSON).

Runs faults of the operation campaign (``datasets/campaigns/<robot>-operation.toml``,
fitted on its ``fit`` motion as :mod:`benchmarks.operation` fits it) on chosen motion
families, at the targets' sizes (``--sizes target``: actuator bias and external step
3 % of the joint's effort limit, sensor bias 1 mrad, loss of effectiveness 15 %, a
tip collision 15 N) or on the campaign's grid (``--sizes grid``), each at ``--onsets``
onsets in 2-8 s, and reports per family, type, joint and size:

- ``within`` / ``at_all``: faults detected within 200 ms / while active, of ``n``;
- ``delay_ms``: the delays of the detections (min, median, max);
- ``effect_sigma``: the fault's mean effect on the watched residual over
  ``[onset + 50 ms, onset + 200 ms]`` against the 100 ms before onset, in the
  calibration's fault-free σ of that channel (the detectors' ``noise.scale``): the
  momentum residual of the faulted joint (largest over joints for a collision) and,
  for a sensor bias, the one-sample spike of the consistency residual;
- ``scale_s``: the motion normalisation's mean ``s(t)`` over that window (the
  residual the detectors see is divided by it);
- ``peak_ratio``: the primary CUSUM's largest statistic over its threshold in the
  first 200 ms on that channel (>= 1: it alarmed);
- per family the fault-free residual's σ over the calibration σ (``sigma_ratio``),
  from ``--fault-free`` runs, and the CUSUM's closed-form floor: a mean shift of
  ``μ`` σ crosses ``h`` after ``h / (μ - k)`` samples, so within ``D`` samples it needs
  ``μ > k + h / D`` (``mu_min_sigma``, and in N·m at ``s = 1``).

``--diagnosis FILE`` merges a ``[diagnosis]`` table over the campaign's (e.g.
``benchmarks/configs/robust-arm2dof.toml``).
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import sys
import tempfile
from collections import defaultdict
from pathlib import Path
from typing import Any

import numpy as np

import fdi
from fdi._config import read_toml
from fdi.campaign import make_plan
from fdi.monitor.normalise import MotionScale, NormalisationKind

sys.path.insert(0, str(Path(__file__).resolve().parent))
import operation as op  # noqa: E402

#: The targets' sizes, in each type's campaign unit (fraction of effort, rad, fraction, N).
TARGETS = {
    "actuator_bias": 0.03,
    "external_step": 0.03,
    "sensor_bias": 1e-3,
    "loss_of_effectiveness": 0.15,
    "collision": 15.0,
}


def _grid(spec: Any, sizes: str, onsets: int) -> Any:
    grid = spec.faults
    if sizes == "target":
        by_type = {
            t: {"unit": "natural", "sizes": [v]} for t, v in TARGETS.items() if t != "actuator_bias"
        }
        by_type["external_step"] = {"unit": "fraction", "sizes": [TARGETS["external_step"]]}
        grid = dataclasses.replace(grid, sizes=(TARGETS["actuator_bias"],), by_type=by_type)
    return dataclasses.replace(grid, onsets=onsets)


def _window(t: np.ndarray, a: float, b: float) -> np.ndarray:
    return (t >= a - 1e-9) & (t < b - 1e-9)


def describe(run: Any, facts: dict[str, Any], cal: dict[str, Any], norm: Any) -> dict[str, Any]:
    """One faulty run's detection, effect in σ, normalisation scale and CUSUM peak."""
    f = facts["fault"]
    (e,) = run.metrics["diagnosis"]
    t, nv = run.t, run.residual.shape[1]
    t0 = float(f["onset_s"])
    pre, post = _window(t, t0 - 0.1, t0), _window(t, t0 + 0.05, t0 + 0.2)
    first = _window(t, t0, t0 + op.DEADLINE + 1e-3)
    scale = np.asarray(cal["noise"]["scale"], dtype=float)
    h = np.asarray(cal["detector"]["threshold"], dtype=float)
    res = run.residual  # what the detectors read: normalised, in N·m at rest
    effect = np.abs(res[post].mean(axis=0) - res[pre].mean(axis=0)) / scale[:nv]
    j = (int(np.argmax(effect)) if f["type"] == "collision" else int(f["joint"]) - 1) or 0
    channel, eff = j, float(effect[j])
    if f["type"] == "sensor_bias":
        c = run.consistency
        spike = np.abs(c[first] - np.median(c[pre], axis=0)).max(axis=0) / scale[nv:]
        channel, eff = nv + j, float(spike[j])
    s = 1.0
    if norm is not None:
        ms = MotionScale(norm, nv, dt=float(t[1] - t[0]), kdt=cal["kdt"], batch=1)
        v = np.nan_to_num(run.v_meas)
        svals = np.stack([ms.update(v[k : k + 1])[0].copy() for k in range(len(t))])
        s = float(svals[post, j].mean())
    stat = run.observed["cusum_residual"] if channel < nv else run.observed["cusum_consistency"]
    peak = float(np.nanmax(stat[first, channel % nv]) / h[channel])
    delay = e["delay"]
    return {
        "type": f["type"],
        "joint": None if f["type"] == "collision" else j + 1,
        "size": float(f["size_level"] if f["size_level"] is not None else f["size"]),
        "onset": t0,
        "detected": bool(e["detected"]),
        "delay_ms": None if delay is None else round(1e3 * float(delay), 1),
        "effect_sigma": round(eff, 2),
        "scale_s": round(s, 3),
        "peak_ratio": round(peak, 3),
    }


_MISSED = ("onset", "effect_sigma", "scale_s", "peak_ratio", "delay_ms")


def _span(rows: list[dict[str, Any]], key: str) -> list[float]:
    return [min(r[key] for r in rows), max(r[key] for r in rows)]


def summarise(rows: list[dict[str, Any]]) -> list[dict[str, Any]]:
    """Per type, joint and size: counts within the deadline / at all, delays, effect."""
    groups: dict[tuple[Any, ...], list[dict[str, Any]]] = defaultdict(list)
    for r in rows:
        groups[(r["type"], r["joint"], r["size"])].append(r)
    out = []
    for (kind, joint, size), rs in sorted(groups.items(), key=lambda kv: str(kv[0])):
        d = [r["delay_ms"] for r in rs if r["detected"]]
        within = sum(1 for x in d if x <= 1e3 * op.DEADLINE + 1e-6)
        missed = [r for r in rs if not (r["detected"] and r["delay_ms"] <= 1e3 * op.DEADLINE)]
        out.append(
            {
                "type": kind,
                "joint": joint,
                "size": size,
                "n": len(rs),
                "within": within,
                "at_all": len(d),
                "delay_ms": [min(d), float(np.median(d)), max(d)] if d else None,
                "effect_sigma": [
                    min(r["effect_sigma"] for r in rs),
                    max(r["effect_sigma"] for r in rs),
                ],
                "scale_s": [min(r["scale_s"] for r in rs), max(r["scale_s"] for r in rs)],
                "missed": [
                    {
                        k: r[k]
                        for k in ("onset", "effect_sigma", "scale_s", "peak_ratio", "delay_ms")
                    }
                    for r in missed
                ],
            }
        )
    return out


def main(argv: list[str] | None = None) -> None:
    """Parse the options, fit once, run every family's faults and print the JSON."""
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--robot", default="arm2dof", choices=["arm2dof", "ur5"])
    p.add_argument("--diagnosis", type=Path, default=None, help="TOML with a [diagnosis] table")
    p.add_argument("--families", nargs="+", default=["region", "slow", "fast", "line", "lap"])
    p.add_argument("--sizes", choices=["target", "grid"], default="target")
    p.add_argument("--onsets", type=int, default=5, help="onsets in the campaign's range")
    p.add_argument("--fault-free", type=int, default=4, help="fault-free runs per family (σ)")
    p.add_argument("--seed", type=int, default=None)
    args = p.parse_args(argv)
    diag = read_toml(args.diagnosis).get("diagnosis") if args.diagnosis else None
    spec = op.operation_spec(args.robot, 1.0, args.seed, False, args.families, diag)
    hours = args.fault_free * float(spec.duration or 10.0) / 3600.0
    spec = op.operation_spec(args.robot, hours, args.seed, False, args.families, diag)
    families = {n: dataclasses.replace(f, faults=None) for n, f in (spec.families or {}).items()}
    spec = dataclasses.replace(spec, faults=_grid(spec, args.sizes, args.onsets), families=families)
    report: dict[str, Any] = {
        "benchmark": "detection_limits",
        "commit": op._commit(),
        "command": " ".join(["python", *sys.argv]),
        "sizes": args.sizes,
        "onsets": args.onsets,
        "families": {},
    }
    with tempfile.TemporaryDirectory() as tmp:
        fits = op.fitted(make_plan(spec), Path(tmp))
        runs = list(fits.plan.runs)
        fit0 = fits.fitted[runs[0].run_id]
        if fit0.calibration is None:
            raise SystemExit(f"{spec.source}: runs no diagnosis")
        cal = dict(fit0.calibration.to_dict()["detectors"]["cusum"])
        diag0 = runs[0].scenario.diagnosis
        cal["kdt"] = float(diag0.momentum_gain) * float(runs[0].scenario.dt)
        norm = (
            (fit0.normalisation or diag0.normalisation)
            if diag0.normalisation.kind is NormalisationKind.MOTION
            else None
        )
        h = np.asarray(cal["detector"]["threshold"], dtype=float)
        k = float(cal["detector"]["shift"]) / 2.0
        scale = np.asarray(cal["noise"]["scale"], dtype=float)
        n_dead = op.DEADLINE / float(runs[0].scenario.dt)
        mu_min = k + h / n_dead  # a shift of mu σ crosses h within the deadline
        report["cusum"] = {
            "shift_sigma": float(cal["detector"]["shift"]),
            "threshold": [round(float(x), 2) for x in h],
            "scale": [round(float(x), 4) for x in scale],
            "mu_min_sigma": [round(float(m), 2) for m in mu_min],
            "mu_min_at_rest": [round(float(m), 4) for m in mu_min * scale],
        }
        by_fam: dict[str, list[Any]] = defaultdict(list)
        free: dict[str, list[np.ndarray]] = defaultdict(list)
        for i in range(0, len(runs), op.CHUNK):
            part = runs[i : i + op.CHUNK]
            batch = fdi.simulate(
                [r.scenario for r in part], fitted=[fits.fitted[r.run_id] for r in part]
            )
            for planned, run in zip(part, batch, strict=True):
                fam = planned.facts["family"]
                if planned.facts["fault"] is None:
                    free[fam].append(run.residual[run.t >= 1.0])
                else:
                    by_fam[fam].append(describe(run, planned.facts, cal, norm))
        for fam in args.families:
            nv = len(scale) // 2
            sig = np.concatenate(free[fam]).std(axis=0) / scale[:nv] if free[fam] else None
            report["families"][fam] = {
                "sigma_ratio": None if sig is None else [round(float(x), 3) for x in sig],
                "faults": summarise(by_fam[fam]),
            }
    print(json.dumps(report, indent=1))


if __name__ == "__main__":
    main()
